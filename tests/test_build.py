"""The builder: outputs up to date are skipped, stale ones rebuilt; SSP files carry the scenario; the mu set."""
import json
import os
import shutil
import zipfile

import pytest
from fmpy import read_model_description
from fmpy.ssp.ssd import read_ssd

from cosim.cli import main
from fmus import builder
from fmus.ssp import DEFAULT_SCENARIO


def test_second_build_skips_everything(built_fmus, tmp_path):
    out = tmp_path / "copy"
    shutil.copytree(built_fmus, out)
    result = builder.build(out, sets=("published", "pi"))
    assert result.built == [] and len(result.skipped) == 8
    assert builder.is_up_to_date(out, sets=("published", "pi"))


def test_missing_or_stale_fmu_is_rebuilt_alone(built_fmus, tmp_path):
    out = tmp_path / "copy"
    shutil.copytree(built_fmus, out)
    (out / "upfc_pi_kvdc.fmu").unlink()
    manifest = json.loads((out / builder.MANIFEST).read_text())
    manifest["upfc_damping"] = "stale"
    (out / builder.MANIFEST).write_text(json.dumps(manifest))
    assert not builder.is_up_to_date(out, sets=("pi",))
    result = builder.build(out, sets=("published", "pi"))
    assert sorted(result.built) == ["pi.ssp", "published.ssp", "upfc_damping", "upfc_pi_kvdc"]
    assert read_model_description(str(out / "upfc_pi_kvdc.fmu")).modelName == "upfc_pi_kvdc"


@pytest.mark.parametrize("set_name", ["published", "pi"])
def test_ssp_carries_the_scenario_as_parameter_bindings(built_fmus, set_name):
    ssp = built_fmus / f"{set_name}.ssp"
    ssd = read_ssd(str(ssp), validate=True)  # validates against the SSP 1.0 schema
    comps = {c.name: c for c in ssd.system.elements}
    assert set(comps) == {"plant", "kpe2", "kvdc", "damping"}
    assert comps["kpe2"].source == f"resources/upfc_{set_name}_kpe2.fmu"
    values = {}
    for name, comp in comps.items():
        for binding in comp.parameterBindings:
            for pset in binding.parameterValues:
                for p in pset.parameters:
                    values[(name, p.name)] = p.value
    assert float(values[("kpe2", "ref_step_size")]) == DEFAULT_SCENARIO.parameters["kpe2"]["ref_step_size"] == 0.1
    assert float(values[("kpe2", "ref_step_time")]) == 1.0 and int(values[("plant", "load")]) == 0
    conns = {(c.startElement, c.startConnector, c.endElement, c.endConnector) for c in ssd.system.connections}
    assert ("kpe2", "y", "plant", "dmB_kpe2") in conns and ("damping", "y", "plant", "dmB_damping") in conns
    with zipfile.ZipFile(ssp) as zf:
        assert f"resources/upfc_{set_name}_kvdc.fmu" in zf.namelist()


def test_cli_build_and_validate(built_fmus, tmp_path, capsys):
    out = tmp_path / "cli"
    shutil.copytree(built_fmus, out)
    assert main(["build", "--out", str(out), "--set", "pi", "--quiet"]) == 0
    assert "up to date" in capsys.readouterr().out
    assert main(["validate", str(out), "--no-libcosim"]) == 0
    assert "0 checks failed" in capsys.readouterr().out


def test_validate_detects_a_wrong_reference(built_fmus, tmp_path, capsys):
    out = tmp_path / "bad"
    out.mkdir()
    for f in ("upfc_pi_kpe2.fmu", "upfc_pi_kpe2_in.csv", "upfc_pi_kpe2_ref.opt"):
        shutil.copy(built_fmus / f, out / f)
    lines = (built_fmus / "upfc_pi_kpe2_ref.csv").read_text().splitlines()
    header, rows = lines[0], lines[1:]
    t, y, r, e = rows[-1].split(",")
    rows[-1] = ",".join([t, repr(float(y) * (1 + 1e-6)), r, e])  # inside FMPy's band, outside the tight check
    (out / "upfc_pi_kpe2_ref.csv").write_text("\n".join([header, *rows]) + "\n")
    assert main(["validate", str(out), "--no-libcosim"]) == 1
    assert "FAIL cross-check" in capsys.readouterr().err  # failures go to stderr (issue 12)


def test_unknown_and_unavailable_sets_are_user_errors(tmp_path, monkeypatch, capsys):
    from controllers import definitions

    monkeypatch.setattr(definitions, "MU_DESIGN_FILE", tmp_path / "missing.json")
    assert main(["build", "--out", str(tmp_path / "o"), "--set", "mu"]) == 2
    assert "unavailable" in capsys.readouterr().err


def test_mu_set_builds_from_its_design_file(tmp_path, monkeypatch):
    from controllers import definitions
    from fmus.validation import validate_dir

    design = tmp_path / "mu.json"
    design.write_text(json.dumps({
        "kpe2": {"A": [[-2.0, 0.0], [1.0, 0.0]], "B": [[1.0], [0.0]], "C": [[-0.5, -3.0]], "D": [[-0.2]]},
        "kvdc": {"A": [], "B": [], "C": [], "D": [[-0.4]]},  # a static gain: no state at all
    }))
    monkeypatch.setattr(definitions, "MU_DESIGN_FILE", design)
    assert "mu" in definitions.available_sets()
    out = tmp_path / "mu"
    result = builder.build(out, sets=("mu",))
    assert set(result.fmus) == {"upfc_plant", "upfc_damping", "upfc_mu_kpe2", "upfc_mu_kvdc"}
    assert (out / "mu.ssp").is_file()
    report = validate_dir(out, libcosim=False)
    assert report.ok, [c.line() for c in report.checks if not c.ok]


def test_rebuilt_fmu_of_the_same_name_runs_its_own_code_in_one_process(tmp_path, monkeypatch):
    """pythonfmu resolves slave classes through sys.modules: content-addressed module names keep a rebuilt FMU
    (here: a new mu design under the same FMU name) from running its predecessor's code."""
    from fmpy import simulate_fmu

    from controllers import definitions

    results = []
    for gain in (-0.25, -0.75):
        design = tmp_path / f"mu{gain}.json"
        design.write_text(json.dumps({"kpe2": {"A": [], "B": [], "C": [], "D": [[gain]]},
                                      "kvdc": {"A": [], "B": [], "C": [], "D": [[-0.1]]}}))
        monkeypatch.setattr(definitions, "MU_DESIGN_FILE", design)
        out = tmp_path / f"build{gain}"
        builder.build(out, sets=("mu",))
        res = simulate_fmu(str(out / "upfc_mu_kpe2.fmu"), stop_time=0.01, output_interval=1e-3,
                           start_values={"ref_step_time": 0.0, "ref_step_size": 0.1}, output=["y"])
        results.append(res["y"][-1])
    # a few products and sums of O(0.1) numbers per step, over the run's steps: ~1e-14 relative; 1e-12 bound
    assert results == [pytest.approx(-0.025, rel=1e-12), pytest.approx(-0.075, rel=1e-12)]


def _platform_binaries(fmu) -> list[str]:
    from fmpy import platform, sharedLibraryExtension

    with zipfile.ZipFile(fmu) as zf:
        return [n for n in zf.namelist() if n.startswith(f"binaries/{platform}/") and n.endswith(sharedLibraryExtension)]


def test_a_build_after_fmus_ran_in_the_same_process_writes_fmus_with_binaries(built_fmus, tmp_path):
    """The report's flow: FMUs of one set run (pythonfmu's slave code puts the copy of pythonfmu bundled in the
    FMU's resources/ on sys.path and imports it), then the FMUs of another set are built in the same process. The
    builder must use the installed pythonfmu (the bundled copy has no binaries/ to put in an FMU): every FMU it
    writes holds this platform's binary, and it runs. A fresh interpreter, so that nothing imported pythonfmu
    before the FMUs ran."""
    import subprocess
    import sys

    out = tmp_path / "second"
    script = f"""
import sys
from cosim.master.execution import Execution
from cosim.master.ssp import read_system
with Execution(read_system({str(built_fmus / "pi.ssp")!r})) as ex:
    pass
bundled = sys.modules["pythonfmu"].__file__
assert "resources" in bundled, bundled       # the trap is set: the FMU's own copy of pythonfmu is the imported one
from fmus.builder import build
build({str(out)!r}, sets=("published",))
with Execution(read_system({str(out / "published.ssp")!r})) as ex:
    pass
assert sys.modules["pythonfmu"].__file__ == bundled   # the running FMUs' modules are left as they were
"""
    proc = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]
    for name in ("upfc_plant", "upfc_damping", "upfc_published_kpe2", "upfc_published_kvdc"):
        assert _platform_binaries(out / f"{name}.fmu"), name


def test_the_builder_refuses_an_fmu_without_a_binary_for_this_platform(built_fmus, tmp_path):
    """An archive without this platform's binary (what a bundled, binary-less pythonfmu writes) is never recorded
    as built: the check names the file, and the FMU is not kept under its name."""
    from plant.errors import UserInputError

    broken = tmp_path / "upfc_pi_kpe2.fmu"
    with zipfile.ZipFile(built_fmus / "upfc_pi_kpe2.fmu") as src, zipfile.ZipFile(broken, "w") as dst:
        for item in src.infolist():
            if not item.filename.startswith("binaries/"):
                dst.writestr(item, src.read(item))
    with pytest.raises(UserInputError) as info:
        builder.check_built_fmu(broken, "upfc_pi_kpe2")
    assert str(broken) in str(info.value) and len(str(info.value).splitlines()) == 1
    builder.check_built_fmu(built_fmus / "upfc_pi_kpe2.fmu", "upfc_pi_kpe2")   # a good one passes


def test_a_build_of_one_set_keeps_the_other_sets_guids(built_fmus, tmp_path):
    """The manifest's GUIDs are those of every FMU in the folder, not only of the last build's sets: a build of
    one set (what a run of that set does when its FMUs are stale) left the others unrecorded, so each of their
    next runs rebuilt them."""
    from fmus.identity import fmu_identity

    folder = tmp_path / "fmus"
    shutil.copytree(built_fmus, folder)
    builder.build(folder, sets=("published",))
    guids = json.loads((folder / builder.MANIFEST).read_text())["guids"]
    assert set(guids) == {p.stem for p in folder.glob("*.fmu")}
    assert all(fmu_identity(folder / f"{name}.fmu")[1] == guid for name, guid in guids.items())


def test_the_manifest_records_the_guid_of_every_fmu(built_fmus):
    from fmus.identity import fmu_identity

    guids = json.loads((built_fmus / builder.MANIFEST).read_text())["guids"]
    assert guids and all(fmu_identity(built_fmus / f"{name}.fmu") == (name, guid) for name, guid in guids.items())


def _with_foreign_fmu(built_fmus, tmp_path, foreign) -> "Path":
    """A copy of the build with ``foreign`` under upfc_pi_kpe2.fmu; its manifest stamped now, so that the copy is
    up to date by the run's make-style test whatever happened to the sources' times since the session's build
    (else the run rebuilds first, which replaces the foreign FMU, as it should, and nothing is refused)."""
    folder = tmp_path / "fmus"
    shutil.copytree(built_fmus, folder)
    shutil.copy2(foreign, folder / "upfc_pi_kpe2.fmu")
    os.utime(folder / builder.MANIFEST)
    return folder


def test_an_fmu_that_is_not_the_one_built_is_refused_before_running_and_rebuilt_by_build(built_fmus, tmp_path,
                                                                                          capsys):
    """Another FMU copied under an expected name (its modelIdentifier differs from the file name), or an FMU of
    the right name that is not the one the build recorded (another GUID): run refuses it in one line naming the
    file, before any work; build replaces it."""
    from cosim.master.errors import CosimError
    from cosim.study.runner import ensure_fmus
    from cosim.study.setspec import parse_set_spec

    other_build = tmp_path / "other"
    builder.build(other_build, sets=("pi",))
    for foreign in (built_fmus / "upfc_published_kpe2.fmu", other_build / "upfc_pi_kpe2.fmu"):
        folder = _with_foreign_fmu(built_fmus, tmp_path / foreign.parent.name, foreign)
        with pytest.raises(CosimError) as info:
            built = ensure_fmus(folder, parse_set_spec("pi"))
            pytest.fail(f"{foreign} under upfc_pi_kpe2.fmu was not refused (ensure_fmus built: {built}; manifest "
                        f"{(folder / builder.MANIFEST).read_text()[:600]})")
        assert info.value.file == str(folder / "upfc_pi_kpe2.fmu") and len(str(info.value).splitlines()) == 1
        out = tmp_path / foreign.parent.name / "run"
        code = main(["run", "--set", "pi", "--stop", "2", "--no-plot", "--fmu-dir", str(folder), "--out", str(out)])
        err = capsys.readouterr().err
        errors = [line for line in err.splitlines() if line.startswith("upfc-cosim run: error:")]
        assert code == 2 and len(errors) == 1 and "upfc_pi_kpe2.fmu" in errors[0] and "Traceback" not in err
        assert not out.exists()
        result = builder.build(folder, sets=("pi",))
        assert "upfc_pi_kpe2" in result.built
        ensure_fmus(folder, parse_set_spec("pi"))                 # the build's own FMU again: accepted
