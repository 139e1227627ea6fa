"""Issue 14, 'the rest of the project uses them': ``build`` writes both kinds into OUT/native and OUT/python,
``run``/``validate`` take ``--kind`` and default to native where it was built, and the two kinds give the same
closed loop through the installed command."""
from __future__ import annotations

import csv
import json
import os
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest

from fmus.kinds import kind_of, resolve
from plant.errors import UserInputError

UPFC = str(Path(sys.executable).with_name("upfc-cosim"))
#: the closed loops of the two kinds agree to 1e-9 pu (issue 14); both integrate the same RK4 sub-steps and the same
#: exact ZOH discretisation, so they differ only by libm / summation-order rounding, ~1e-13 over 16 000 steps
KINDS_AGREE_PU = 1e-9


def _cli(*args, env=None, cwd=None) -> subprocess.CompletedProcess:
    return subprocess.run([UPFC, *map(str, args)], capture_output=True, text=True, env=env, cwd=cwd, timeout=600)


def _csv(path: Path) -> tuple[list[str], np.ndarray]:
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    return rows[0], np.array(rows[1:], dtype=float)


@pytest.fixture(scope="module")
def layout(tmp_path_factory, built_fmus) -> Path:
    """A build folder as ``upfc-cosim build --set pi --kind native --kind native-fmi3`` writes it, beside the
    session's Python FMUs."""
    root = tmp_path_factory.mktemp("layout")
    done = _cli("build", "--out", root, "--set", "pi", "--kind", "native", "--kind", "native-fmi3", "--quiet")
    assert done.returncode == 0, done.stderr
    (root / "python").symlink_to(built_fmus, target_is_directory=True)
    return root


def test_build_writes_the_native_kind_in_its_own_folder(layout):
    folder = layout / "native"
    assert kind_of(folder) == "native" and kind_of(layout / "python") == "python"
    assert not (layout / "upfc_plant.fmu").exists()          # nothing of either kind at the root
    with zipfile.ZipFile(folder / "upfc_plant.fmu") as zf:
        names = zf.namelist()
    assert any(n.startswith("binaries/linux64/") and n.endswith(".so") for n in names)
    assert any(n.startswith("sources/") for n in names) and not any(n.startswith("resources/") for n in names)
    assert (folder / "pi.ssp").is_file()


def test_run_defaults_to_native_and_equals_the_python_kind(layout, tmp_path):
    outs = {}
    for kind in (None, "python"):
        out = tmp_path / f"run-{kind}"
        args = ["run", "--set", "pi", "--stop", "4", "--fmu-dir", layout, "--out", out, "--no-plot"]
        done = _cli(*args, *(["--kind", kind] if kind else []))
        assert done.returncode == 0, done.stderr
        outs[kind] = out
    # the run's own SSP archive carries the FMUs it ran: the default run's plant is the C one
    with zipfile.ZipFile(next(outs[None].glob("*.ssp"))) as ssp, ssp.open("resources/upfc_plant.fmu") as fmu:
        with zipfile.ZipFile(fmu) as plant:
            assert not any(n.startswith("resources/") for n in plant.namelist())
    assert json.loads((outs[None] / "summary.json").read_text())["fmu_kind"] == "native"
    assert json.loads((outs["python"] / "summary.json").read_text())["fmu_kind"] == "python"
    head_n, native = _csv(outs[None] / "results.csv")
    head_p, python = _csv(outs["python"] / "results.csv")
    assert head_n == head_p and native.shape == python.shape and native.shape[0] == 4001
    np.testing.assert_allclose(native, python, rtol=0, atol=KINDS_AGREE_PU)
    assert np.ptp(native[:, head_n.index("plant.Pe2")]) > 0.05   # the 0.1 pu step acted in both


def test_a_folder_of_one_kind_refuses_the_other_kind_in_one_line(layout, tmp_path):
    done = _cli("run", "--set", "pi", "--fmu-dir", layout / "native", "--kind", "python", "--out", tmp_path / "r")
    assert done.returncode == 2 and len(done.stderr.strip().splitlines()) == 1, done.stderr
    assert str(layout / "native") in done.stderr and not (tmp_path / "r").exists()


def test_validate_reports_each_native_fmus_platform_and_glibc(layout):
    done = _cli("validate", layout, "--kind", "native", "--no-libcosim", "--json")
    assert done.returncode == 0, done.stderr
    report = json.loads(done.stdout)
    fmus = {name: f for name, f in report["files"].items() if name.endswith(".fmu")}
    assert len(fmus) == 4          # plant, damping, pi's kpe2 and kvdc
    for name, entry in fmus.items():
        (check,) = [c for c in entry["checks"] if c["what"] == "binaries"]
        assert check["ok"] and check["data"]["platforms"] == ["linux64"] and check["data"]["sources"], name
        major, minor = map(int, check["data"]["glibc"]["linux64"].split("."))
        assert (major, minor) >= (2, 2), name


def test_build_writes_the_fmi3_kind_beside_native_and_validate_checks_it(layout):
    folder = layout / "native-fmi3"
    assert kind_of(folder) == "native-fmi3"
    assert sorted(p.name for p in folder.glob("*.fmu")) == sorted(p.name for p in (layout / "native").glob("*.fmu"))
    with zipfile.ZipFile(folder / "upfc_plant.fmu") as zf:
        names = zf.namelist()
        assert zf.read("modelDescription.xml").count(b'fmiVersion="3.0"') == 1
    assert "binaries/x86_64-linux/upfc_plant.so" in names and "sources/buildDescription.xml" in names
    done = _cli("validate", layout, "--kind", "native-fmi3", "--json")
    assert done.returncode == 0, done.stderr
    report = json.loads(done.stdout)
    checks = {(name, c["what"]): c for name, f in report["files"].items() for c in f["checks"]}
    assert checks[("pi.ssp", "ssp-schema")]["ok"]              # SSP 1.0 holding FMI 3.0 FMUs
    assert checks[("pi.ssp", "libcosim")]["skipped"] and "FMI 2.0" in checks[("pi.ssp", "libcosim")]["detail"]
    for name in ("upfc_plant.fmu", "upfc_pi_kpe2.fmu"):
        assert checks[(name, "fmi")]["ok"] and checks[(name, "cross-check")]["ok"], name
        assert checks[(name, "binaries")]["data"]["platforms"] == ["x86_64-linux"], name


def test_resolve_picks_native_where_it_was_built(tmp_path):
    def built(folder: Path, kind: str | None) -> Path:
        folder.mkdir(parents=True)
        (folder / "build-manifest.json").write_text(json.dumps({} if kind is None else {"kind": kind}))
        return folder

    both = tmp_path / "both"
    built(both / "native", "native")
    built(both / "python", "python")
    assert resolve(both) == (both / "native", "native")
    assert resolve(both, "python") == (both / "python", "python")
    only_python = tmp_path / "only"
    built(only_python / "python", "python")
    assert resolve(only_python) == (only_python / "python", "python")
    old = built(tmp_path / "old", None)          # a build from before native FMUs: its manifest has no kind
    assert resolve(old) == (old, "python")
    with pytest.raises(UserInputError):
        resolve(old, "native")
    with pytest.raises(UserInputError):
        resolve(both, "java")


def test_build_without_a_c_compiler_builds_the_python_kind_and_says_so(tmp_path):
    env = {"PATH": str(Path(sys.executable).parent), "HOME": str(tmp_path), "TMPDIR": str(tmp_path),
           "UPFC_COSIM_CACHE": str(tmp_path / "cache")}
    if any((Path(sys.executable).parent / cc).exists() for cc in ("cc", "gcc", "clang")):
        pytest.skip("the venv's bin folder holds a C compiler")
    for kind in ("native", "native-fmi3"):
        refused = _cli("build", "--out", tmp_path / "n", "--kind", kind, env=env)
        assert refused.returncode == 2 and len(refused.stderr.strip().splitlines()) == 1, refused.stderr
        assert kind in refused.stderr and not (tmp_path / "n").exists()
    done = _cli("build", "--out", tmp_path / "b", "--set", "pi", "--quiet", env=env)
    assert done.returncode == 0, done.stderr
    assert len(done.stderr.strip().splitlines()) == 1 and "C compiler" in done.stderr
    assert kind_of(tmp_path / "b" / "python") == "python" and not (tmp_path / "b" / "native").exists()
    assert os.listdir(tmp_path / "b") == ["python"]
