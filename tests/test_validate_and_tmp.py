"""Issue 12, items 5-7: ``validate`` on corrupted files, nothing left in $TMPDIR, the bounded unzip cache, and SSP
files other tools read (name, units, stop time, a step libcosim can run to the stop time).

Every command runs through the installed ``upfc-cosim`` in a subprocess with ``$TMPDIR`` a fresh empty folder and
``$XDG_CACHE_HOME`` a folder of the test's own (the cache's default place), so "nothing left behind" is a plain ``os.listdir``.
"""
from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
import zipfile
from pathlib import Path
from xml.etree.ElementTree import fromstring

import numpy as np
import pytest

from cosim.master.observers import read_csv
from cosim.sweep.store import read_results
from cosim.study.scenarios import get_case
from fmus.validation import ENGINES_RTOL

UPFC_COSIM = str(Path(sys.executable).parent / "upfc-cosim")
SSD = {"ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
       "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon"}


def _env(tmp_path: Path, **extra) -> tuple[dict, Path]:
    """(environment, its empty $TMPDIR): the cache at its default place under $XDG_CACHE_HOME (tmp_path/xdg)."""
    tmpdir = tmp_path / "tmpdir"
    tmpdir.mkdir()
    env = dict(os.environ, TMPDIR=str(tmpdir), XDG_CACHE_HOME=str(tmp_path / "xdg"), **extra)
    env.pop("UPFC_COSIM_CACHE", None)
    return env, tmpdir


def _cli(args, env, timeout=300) -> subprocess.CompletedProcess:
    return subprocess.run([UPFC_COSIM, *args], env=env, capture_output=True, text=True, timeout=timeout)


# ---- validate on corrupted files ------------------------------------------------------------------------------
CORRUPTED = ("garbage.fmu", "truncated.fmu", "no_model_description.fmu", "garbage.ssp", "truncated.ssp",
             "garbage_fmu_inside.ssp", "zipslip.ssp", "zipslip.fmu")
ZIP_SLIP = "../../evil.txt"
"""The member of zipslip.ssp and zipslip.fmu (otherwise good copies) that would be extracted outside them."""


@pytest.fixture(scope="module", params=["native", pytest.param("python", marks=pytest.mark.slow)])
def validated(request, tmp_path_factory):
    """``upfc-cosim validate --json`` (libcosim included) over one kind's built files plus corrupted ones:
    ``(process, report, its $TMPDIR, the built folder)``. The Python kind's libcosim runs take ~50 s: -m slow."""
    built_fmus = request.getfixturevalue("native_fmus" if request.param == "native" else "built_fmus")
    folder = tmp_path_factory.mktemp("validate")
    for f in built_fmus.iterdir():
        if f.suffix in (".fmu", ".ssp", ".csv", ".opt"):
            shutil.copy(f, folder / f.name)
    rng = np.random.default_rng(12)
    (folder / "garbage.fmu").write_bytes(rng.bytes(4000))
    (folder / "truncated.fmu").write_bytes((built_fmus / "upfc_pi_kpe2.fmu").read_bytes()[:20000])
    with zipfile.ZipFile(folder / "no_model_description.fmu", "w") as zf:
        zf.writestr("binaries/readme.txt", "no modelDescription.xml here")
    (folder / "garbage.ssp").write_bytes(rng.bytes(4000))
    (folder / "truncated.ssp").write_bytes((built_fmus / "pi.ssp").read_bytes()[:30000])
    with zipfile.ZipFile(built_fmus / "pi.ssp") as src, zipfile.ZipFile(folder / "garbage_fmu_inside.ssp", "w") as zf:
        for name in src.namelist():
            zf.writestr(name, rng.bytes(3000) if name.endswith("upfc_plant.fmu") else src.read(name))
    for good, slip in (("pi.ssp", "zipslip.ssp"), ("upfc_pi_kpe2.fmu", "zipslip.fmu")):
        shutil.copy(built_fmus / good, folder / slip)
        with zipfile.ZipFile(folder / slip, "a") as zf:
            zf.writestr(ZIP_SLIP, "outside")
    env, tmpdir = _env(tmp_path_factory.mktemp("validate-env"))
    proc = _cli(["validate", str(folder), "--json"], env)
    return proc, json.loads(proc.stdout), tmpdir, built_fmus


def test_validate_fails_each_corrupted_file_and_still_checks_the_others(validated):
    proc, report, _, built_fmus = validated
    assert proc.returncode == 1 and "Traceback" not in proc.stderr
    files = report["files"]
    for name in CORRUPTED:
        checks = files[name]["checks"]
        assert files[name]["ok"] is False
        assert not checks[0]["ok"] and not checks[0]["skipped"], (name, checks[0])
        assert all(c["skipped"] for c in checks[1:]), name  # nothing needing its contents ran on it
        assert (ZIP_SLIP in checks[0]["detail"]) == name.startswith("zipslip"), (name, checks[0])  # names the member
    good = sorted(f.name for f in built_fmus.iterdir() if f.suffix in (".fmu", ".ssp"))
    assert good and all(files[n]["ok"] and all(c["ok"] for c in files[n]["checks"]) for n in good)
    checked = {c["what"] for n in good if n.endswith(".fmu") for c in files[n]["checks"]}
    assert checked == {"fmi", "binaries", "cross-check"}
    # every failed check is one FAIL line on stderr; stdout holds the JSON alone
    assert report["failed"] == len(CORRUPTED) == sum(line.startswith("FAIL") for line in proc.stderr.splitlines())


def test_validate_runs_every_ssp_file_in_libcosim_to_its_stop_time(validated):
    _, report, _, built_fmus = validated
    stop = get_case("pe2-step@nominal").stop_time
    ssps = sorted(f.name for f in built_fmus.glob("*.ssp"))
    assert "published.ssp" in ssps  # the set nearest Jacobi's step limit
    for ssp in ssps:
        (check,) = [c for c in report["files"][ssp]["checks"] if c["what"] == "libcosim"]
        data = check["data"]
        assert check["ok"], check
        assert data["stop"] == stop and data["reached"] == pytest.approx(stop, abs=1e-9)
        # the two engines run the same FMU code in the same Jacobi order: they differ by rounding only
        assert data["max_rel_diff"] <= ENGINES_RTOL


def test_validate_leaves_tmpdir_empty(validated):
    assert os.listdir(validated[2]) == []


def test_the_libcosim_check_fails_when_the_step_is_too_large_for_jacobi(built_fmus, tmp_path):
    """The published set at 1 ms under libcosim's Jacobi loses the plant state before 16 s (measured 9.08 s): the
    check must say so, which is why its SSP file carries 0.5 ms."""
    from fmus.ssp import DEFAULT_SCENARIO, SspScenario, write_ssp
    from fmus.validation import check_libcosim

    at_1ms = SspScenario(DEFAULT_SCENARIO.parameters, DEFAULT_SCENARIO.stop_time, 1e-3, DEFAULT_SCENARIO.name)
    ok, _, data = check_libcosim(write_ssp(tmp_path / "published.ssp", "published", built_fmus, at_1ms),
                                 compare=False)
    assert not ok and data["step"] == 1e-3 and data["reached"] < data["stop"] - 1.0


# ---- the SSP files ----------------------------------------------------------------------------------------------
def _declared_units(md_xml: bytes) -> dict[str, str | None]:
    """variable -> unit from a modelDescription.xml, read here with ElementTree (the variable's own unit, else its
    declared type's)."""
    md = fromstring(md_xml)
    type_units = {t.get("name"): t.find("Real").get("unit") for t in md.iterfind("TypeDefinitions/SimpleType")
                  if t.find("Real") is not None}
    out = {}
    for v in md.iterfind("ModelVariables/ScalarVariable"):
        real = v.find("Real")
        if real is not None:
            out[v.get("name")] = real.get("unit") or type_units.get(real.get("declaredType"))
    return out


@pytest.mark.parametrize("set_name", ["published", "pi"])
def test_ssp_name_units_and_stop_time(built_fmus, set_name):
    with zipfile.ZipFile(built_fmus / f"{set_name}.ssp") as zf:
        root = fromstring(zf.read("SystemStructure.ssd"))
        assert root.get("name") == f"upfc-{set_name}"
        compared = 0
        for comp in root.iterfind("ssd:System/ssd:Elements/ssd:Component", SSD):
            with zipfile.ZipFile(zf.open(comp.get("source"))) as fmu:
                declared = _declared_units(fmu.read("modelDescription.xml"))
            for conn in comp.iterfind("ssd:Connectors/ssd:Connector", SSD):
                real = conn.find("ssc:Real", SSD)
                if real is not None:
                    assert real.get("unit") == declared[conn.get("name")], (comp.get("name"), conn.get("name"))
                    compared += 1
        assert compared >= 20  # 14 wired/bound inputs and outputs + the Real scenario parameters
        defined = {u.get("name") for u in root.iterfind("ssd:Units/ssc:Unit", SSD)}
        assert {"pu", "rad", "s"} <= defined
        stop = float(root.find("ssd:DefaultExperiment", SSD).get("stopTime"))
    assert stop == get_case("pe2-step@nominal").stop_time


# ---- nothing left in $TMPDIR ----------------------------------------------------------------------------------
def test_tmpdir_is_empty_after_a_two_set_run_that_reaches_the_files_stop_time(built_fmus, tmp_path):
    """Two sets: two forked worker processes (where the atexit cleanup never ran)."""
    env, tmpdir = _env(tmp_path)
    out = tmp_path / "run"
    proc = _cli(["run", "--set", "pi", "--set", "mu", "--no-plot", "--fmu-dir", str(built_fmus), "--out", str(out)]
                if (built_fmus / "mu.ssp").is_file() else
                ["run", "--set", "pi", "--set", "published", "--no-plot", "--fmu-dir", str(built_fmus),
                 "--out", str(out)], env)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert os.listdir(tmpdir) == []
    # run's stop time is the SSP file's: one definition
    with zipfile.ZipFile(built_fmus / "pi.ssp") as zf:
        stop = float(fromstring(zf.read("SystemStructure.ssd")).find("ssd:DefaultExperiment", SSD).get("stopTime"))
    assert read_csv(out / "results-pi.csv").time[-1] == pytest.approx(stop, abs=1e-9)


def test_tmpdir_is_empty_after_a_failed_two_set_run(built_fmus, tmp_path):
    """Jacobi at 4 ms loses the published set's plant state at about 4 s (in its worker process): exit 2 after
    the runs started."""
    env, tmpdir = _env(tmp_path)
    proc = _cli(["run", "--set", "published", "--set", "pi", "--algorithm", "jacobi", "--step", "0.004",
                 "--no-plot", "--fmu-dir", str(built_fmus), "--out", str(tmp_path / "run")], env)
    assert proc.returncode == 2 and (tmp_path / "run" / "results-published.csv").is_file(), proc.stderr[-2000:]
    assert os.listdir(tmpdir) == []


def test_tmpdir_is_empty_after_an_interrupted_two_set_run(built_fmus, tmp_path):
    """SIGINT to the command's process group (what Ctrl-C does) while both worker processes run."""
    import psutil

    env, tmpdir = _env(tmp_path)
    proc = subprocess.Popen([UPFC_COSIM, "run", "--set", "pi", "--set", "published", "--no-plot", "--fmu-dir",
                             str(built_fmus), "--out", str(tmp_path / "run")], env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, start_new_session=True)
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and proc.poll() is None and len(psutil.Process(proc.pid).children()) < 2:
        time.sleep(0.05)
    time.sleep(1.5)  # the workers have read their SSP files and are inside their runs (16 s take about 3 s)
    assert proc.poll() is None, "the run ended before it could be interrupted"
    os.killpg(proc.pid, signal.SIGINT)
    proc.communicate(timeout=60)
    assert os.listdir(tmpdir) == []  # whatever the exit code


@pytest.mark.parametrize("mode", ["serial", "dask"])
def test_tmpdir_is_empty_after_a_finished_sweep(built_fmus, tmp_path, mode):
    """The sweep's workers unpack the shipped SSP files into the unzip cache, and the local Dask cluster's scratch
    folder is removed with it (the interrupted sweeps: tests/test_interrupts.py)."""
    env, tmpdir = _env(tmp_path)
    out = tmp_path / "sweep" / "s.csv"
    proc = _cli(["sweep", "--grid", "2x1", "--set", "pi", "--stop", "2", "--no-maps", "--no-progress", "--fmus",
                 str(built_fmus), "--out", str(out), *(["--serial"] if mode == "serial" else ["--workers", "2"])], env)
    assert proc.returncode == 0, proc.stderr[-2000:]
    _, rows = read_results(out)
    assert len(rows) == 2 and all(r["status"] == "ok" for r in rows)
    assert os.listdir(tmpdir) == []
    # what the workers ran from: the set's SSP archive unpacked in the cache, the same entry as the file's own
    from cosim.master.cache import digest_of

    assert (tmp_path / "xdg" / "upfc-cosim" / "ssp" / f"pi-{digest_of(built_fmus / 'pi.ssp')}").is_dir()


# ---- the unzip cache ------------------------------------------------------------------------------------------
def _add_entries(cache: Path, n: int, size: int, env: dict, first: int = 0) -> None:
    """n archives of distinct content, each unpacked into the cache by its own (short-lived) process, then aged
    by (100 - i) * 10 minutes so their LRU order is their number i."""
    for i in range(first, first + n):
        archive = _archive_dir(cache) / f"a{i}.ssp"
        with zipfile.ZipFile(archive, "w") as zf:
            zf.writestr("data.bin", np.random.default_rng(i).bytes(size))
        code = ("import sys; from pathlib import Path; from cosim.master import cache; from cosim.master.ssp import _unpack; "
                "print(cache.entry('ssp', Path(sys.argv[1]), _unpack))")
        done = subprocess.run([sys.executable, "-c", code, str(archive)], env=env, capture_output=True, text=True)
        assert done.returncode == 0, done.stderr
        entry = Path(done.stdout.strip())
        age = time.time() - 600 * (100 - i)  # older for smaller i, across calls too
        os.utime(entry, (age, age))


def _archive_dir(cache: Path) -> Path:
    folder = cache.parents[1] / "archives"
    folder.mkdir(exist_ok=True)
    return folder


def _entries(cache: Path) -> list[Path]:
    return sorted(p for p in (cache / "ssp").iterdir() if not p.name.startswith("."))


def test_the_cache_keeps_its_entry_bound_evicting_the_least_recently_used(tmp_path):
    cache = tmp_path / "xdg" / "upfc-cosim"
    env, _ = _env(tmp_path, UPFC_COSIM_CACHE_MAX_ENTRIES="3")
    _add_entries(cache, 2, 1000, env)
    killed = cache / "ssp" / ".a9-left-by-a-killed-extraction"  # two hours old: removed by the next trim
    (killed / "partial").mkdir(parents=True)
    os.utime(killed, (time.time() - 7200, time.time() - 7200))
    _add_entries(cache, 4, 1000, env, first=2)
    kept = _entries(cache)
    assert len(kept) == 3
    assert sorted(p.name.split("-")[0] for p in kept) == ["a3", "a4", "a5"]  # the three most recently used
    assert not list(cache.glob(".trash-*")) and not killed.exists()


def test_the_cache_keeps_its_byte_bound_and_clear_empties_it(tmp_path):
    cache = tmp_path / "xdg" / "upfc-cosim"
    size = 400_000
    env, tmpdir = _env(tmp_path, UPFC_COSIM_CACHE_MAX_MB=str(round(2.5 * size / 1e6)))  # 1 MB: room for two
    _add_entries(cache, 5, size, env)
    kept = _entries(cache)
    total = sum(f.stat().st_size for p in kept for f in p.rglob("*") if f.is_file())
    assert len(kept) == 2 and total <= 2.5 * size
    proc = _cli(["cache", "clear"], env)
    assert proc.returncode == 0 and _entries(cache) == []
    assert os.listdir(tmpdir) == []
