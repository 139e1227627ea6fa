"""Bad input to the master (issue 5, acceptance 4): one-line error naming the file, component, variable and time;
exit code 2; what was computed before a mid-run failure is written.

Each case twice: through the library the command calls (:func:`cosim.study.runner.run_ssp`), whose
:class:`~cosim.master.errors.CosimError` carries the facts as attributes (file, component, variable, FMI function,
status, time), and through the CLI (``upfc-cosim run --ssp FILE``, in-process through ``cosim.cli.main`` for the
refusals before any step, in a subprocess for the failures during a run): exit 2 and ONE stderr line naming the
file. The small systems use the first-order lag test FMU (tests/fmus_for_tests/cosim_test_lag.py), which can fail
in ``do_step`` or output NaN from a set time.
"""
import os
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest

from cosim.study.accuracy import trajectory_error
from cosim.study.runner import run_ssp
from cosim.cli import main
from cosim.master.errors import CosimError
from cosim.master.observers import read_csv
from fmus_for_tests.support import LOOP, LOOP_CONNECTIONS, build_lag_fmu, loop_reference, ssd_text, write_ssp

ROOT = Path(__file__).resolve().parents[1]
LAG = "CosimTestLag.fmu"


@pytest.fixture(scope="module")
def lag_fmu(tmp_path_factory):
    return Path(build_lag_fmu(tmp_path_factory.mktemp("lag")))


@pytest.fixture
def loop_ssp(lag_fmu, tmp_path):
    """Factory: the two-lag loop as an .ssp, with changes; returns its path."""

    def make(name, connections=LOOP_CONNECTIONS, parameters=None, **kwargs):
        params = {k: dict(v) for k, v in LOOP.items()}
        for inst, values in (parameters or {}).items():
            params[inst].update(values)
        ssd = ssd_text({"a": LAG, "b": LAG}, connections, params, stop=1.0, step=1e-3, **kwargs)
        return write_ssp(tmp_path / f"{name}.ssp", ssd, {LAG: lag_fmu})

    return make


def _cli(capsys, *argv):
    code = main(["run", *map(str, argv)])
    return code, capsys.readouterr().err.strip().splitlines()


def _assert_one_line_error(code, lines, offending):
    """Exit 2 and one stderr line, the command's error, naming the offending file or value."""
    assert code == 2
    assert len(lines) == 1 and lines[0].startswith("upfc-cosim run: error: "), lines
    assert offending in lines[0], (offending, lines[0])


def _refusal(ssp, **run) -> CosimError:
    """The library's error for ``ssp`` (what ``run --ssp`` reports): its file is always the SSP file."""
    with pytest.raises(CosimError) as info:
        run_ssp(ssp, **run)
    assert info.value.file == str(ssp)
    return info.value


def _facts(error: CosimError) -> tuple:
    return error.component, error.variable, error.fmi_function, error.status, error.time


def test_a_good_file_runs(capsys, loop_ssp, tmp_path):
    """The baseline the refusals below differ from: the loop runs and matches its closed-form reference."""
    code, _ = _cli(capsys, "--ssp", loop_ssp("ok"), "--out", tmp_path / "out")
    assert code == 0
    res = read_csv(tmp_path / "out" / "results.csv")
    assert res.time[-1] == 1.0 and len(res.time) == 1001  # integer-ns clock: exactly 1e9 / 1e9
    exact = loop_reference(res.time)
    error = trajectory_error(res.time, res["a.y"], exact["a.y"], 1.0, 1e-3, events=[LOOP["a"]["step_time"]])
    assert error.max_settled < 2e-3, error


# ---- refused before the run ----------------------------------------------------------------------------------
def test_malformed_ssp_files(capsys, tmp_path):
    not_zip = tmp_path / "not-a-zip.ssp"
    not_zip.write_text("hello")
    broken = tmp_path / "broken-xml.ssp"
    with zipfile.ZipFile(broken, "w") as zf:
        zf.writestr("SystemStructure.ssd", "<ssd:SystemStructureDescription")
    no_ssd = tmp_path / "no-ssd.ssp"
    with zipfile.ZipFile(no_ssd, "w") as zf:
        zf.writestr("readme.txt", "nothing")
    for path, what in ((not_zip, "not an SSP archive"), (broken, "malformed SystemStructure.ssd"),
                       (no_ssd, "no SystemStructure.ssd"), (tmp_path / "missing.ssp", "not found")):
        error = _refusal(path)
        assert _facts(error) == (None, None, None, None, None) and what in str(error)   # which check refused it
        code, lines = _cli(capsys, "--ssp", path, "--out", tmp_path / "out")
        _assert_one_line_error(code, lines, str(path))
    assert not (tmp_path / "out" / "results.csv").exists()


def test_connection_to_a_variable_that_does_not_exist(capsys, loop_ssp, tmp_path):
    ssp = loop_ssp("no-variable", connections=[("a", "y", "b", "nope"), ("b", "y", "a", "u")])
    assert _facts(_refusal(ssp)) == ("b", "nope", None, None, None)
    code, lines = _cli(capsys, "--ssp", ssp, "--out", tmp_path / "out")
    _assert_one_line_error(code, lines, str(ssp))


def test_input_left_unconnected(capsys, loop_ssp, tmp_path):
    ssp = loop_ssp("unconnected", connections=[("b", "y", "a", "u")])
    error = _refusal(ssp)
    assert _facts(error) == ("b", "u", None, None, None) and "neither connected nor given a value" in str(error)
    code, lines = _cli(capsys, "--ssp", ssp, "--out", tmp_path / "out")
    _assert_one_line_error(code, lines, str(ssp))


@pytest.mark.parametrize("change, where, check", [   # (component, variable) of the error, which check refused it
    (dict(connectors={"a": [("y", "output", "Integer")]}), ("a", "y"), "declared Integer but the FMU's variable is Real"),
    (dict(parameters={"a": {"T": 1}}), ("a", "T"), "bound as Integer but the FMU declares it Real"),
    (dict(connections=[("a", "u", "b", "u"), ("b", "y", "a", "u")]), ("a", "u"), "must start at an output"),
    (dict(connections=[("a", "y", "b", "T"), ("b", "y", "a", "u")]), ("b", "T"), "must end at an input"),
    (dict(connectors={"b": [("u", "output", "Real")]}), ("b", "u"), "declared output but the FMU's variable has "
                                                                    "causality input"),
], ids=["connector-type", "binding-type", "starts-at-input", "ends-at-parameter", "connector-kind"])
def test_type_or_causality_mismatch(capsys, loop_ssp, tmp_path, change, where, check):
    ssp = loop_ssp("mismatch", **change)
    error = _refusal(ssp)
    assert _facts(error) == (*where, None, None, None) and check in str(error)
    code, lines = _cli(capsys, "--ssp", ssp, "--out", tmp_path / "out")
    _assert_one_line_error(code, lines, str(ssp))


def test_stop_time_not_a_multiple_of_the_step(capsys, loop_ssp, tmp_path):
    ssp = loop_ssp("ok")
    error = _refusal(ssp, stop=0.5005)
    assert _facts(error) == (None, None, None, None, None) and "not a whole number of steps" in str(error)
    code, lines = _cli(capsys, "--ssp", ssp, "--stop", "0.5005", "--out", tmp_path / "out")
    _assert_one_line_error(code, lines, str(ssp))
    assert not (tmp_path / "out" / "results.csv").exists()     # refused before the first sample: nothing written
    # and on the study's own cases (the SSP file is written by the command): the offending option and value
    code, lines = _cli(capsys, "--set", "pi", "--stop", "2.0005", "--fmu-dir", tmp_path / "fmus", "--out",
                      tmp_path / "case")
    _assert_one_line_error(code, lines, "--stop 2.0005")
    assert not (tmp_path / "case").exists() and not (tmp_path / "fmus").exists()   # before any work


def test_impossible_plant_parameter(capsys, built_fmus, tmp_path):
    """The plant FMU refuses a loading code it does not know: its outputs are NaN from initialisation."""
    from fmus.ssp import DEFAULT_SCENARIO, SspScenario
    from fmus.ssp import write_ssp as write_set_ssp

    params = {k: dict(v) for k, v in DEFAULT_SCENARIO.parameters.items()}
    params["plant"]["load"] = 7
    ssp = write_set_ssp(tmp_path / "load7.ssp", "pi", built_fmus, SspScenario(parameters=params, stop_time=1.0))
    error = _refusal(ssp)
    component, variable, function, status, t = _facts(error)
    assert (component, function, status, t) == ("plant", None, None, 0.0) and variable   # an output, at t0
    assert "nan" in str(error)   # what the FMU returned (no attribute holds the value)
    code, lines = _cli(capsys, "--ssp", ssp, "--out", tmp_path / "out")
    _assert_one_line_error(code, lines, str(ssp))


# ---- failures during the run (subprocess: exit code, stderr, files) ------------------------------------------
def _subprocess(*argv, cwd):
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    return subprocess.run([sys.executable, "-m", "cosim.cli", "run", *map(str, argv)], cwd=cwd, env=env,
                          capture_output=True, text=True, timeout=300)


def _one_line(proc, offending, *named):
    """Exit 2, no traceback, and the command's one error line, naming ``offending`` and the paths ``named``."""
    assert proc.returncode == 2, proc.stderr
    assert "Traceback" not in proc.stderr
    errors = [line for line in proc.stderr.splitlines() if line.startswith("upfc-cosim run: error: ")]
    assert len(errors) == 1 and proc.stderr.strip().splitlines()[-1] == errors[0], proc.stderr[-2000:]
    for w in (offending, *named):
        assert w in errors[0], (w, errors[0])
    return errors[0]


@pytest.mark.parametrize("kind, inst, time, facts", [    # facts: variable, FMI function, status, time
    ("fail_time", "a", 0.5, (None, "fmi2DoStep", "fatal", 0.5)),
    ("nan_time", "b", 0.3, ("y", None, None, 0.3)),
])
def test_fmu_that_fails_or_returns_nan_mid_run(loop_ssp, tmp_path, kind, inst, time, facts):
    ssp = loop_ssp(kind, parameters={inst: {kind: time}})
    error = _refusal(ssp)
    assert _facts(error) == (inst, *facts)
    assert error.partial is not None and len(error.partial.time)     # what was recorded up to the failure
    out = tmp_path / "out"
    proc = _subprocess("--ssp", ssp, "--out", out, cwd=tmp_path)
    _one_line(proc, str(ssp), str(out / "results.csv"))   # where the results up to the failure are
    res = read_csv(out / "results.csv")
    assert np.array_equal(res.time, error.partial.time)      # the command wrote what the library recorded
    # everything up to the failure, and right: the samples equal those of a run that does not fail
    last = time if kind == "fail_time" else time - 1e-3
    # integer-ns clock, times written by repr: t_k = k * 1e6 ns / 1e9 to one rounding of the quotient
    assert res.time[-1] == pytest.approx(last, rel=2 * np.finfo(float).eps) and len(res.time) == round(last / 1e-3) + 1
    assert np.all(np.isfinite(res.values))
    good = _subprocess("--ssp", loop_ssp("good"), "--out", tmp_path / "good", cwd=tmp_path)
    assert good.returncode == 0, good.stderr
    full = read_csv(tmp_path / "good" / "results.csv")
    assert np.array_equal(res["a.y"], full["a.y"][:len(res.time)])


def test_plant_that_diverges_mid_run(built_fmus, tmp_path):
    """The study's own failure: Jacobi at 1 ms lets the published set diverge under a Pm step at heavy loading
    until the plant FMU discards a step; the command says where and keeps the record up to there."""
    out = tmp_path / "out"
    proc = _subprocess("--scenario", "pm-step", "--load", "heavy", "--set", "published", "--algorithm", "jacobi",
                       "--stop", "6", "--fmu-dir", built_fmus, "--out", out, "--no-plot", cwd=tmp_path)
    _one_line(proc, str(out / "published.ssp"), "set published")
    # the facts, from the file the command wrote (it replays the run): the plant discarded a step mid-run
    error = _refusal(out / "published.ssp", algorithm="jacobi", step=1e-3, stop=6.0)
    component, variable, function, status, t = _facts(error)
    assert (component, variable, function, status) == ("plant", None, "fmi2DoStep", "discard") and 3.0 < t < 6.0
    # the record, not the message's number: every 1 ms point up to the failure (integer-ns clock: t_k = k / 1000
    # to one rounding), ending after the 1 s step and before the 6 s stop
    res = read_csv(out / "results.csv")
    n = len(res.time)
    assert np.max(np.abs(res.time - np.arange(n) * 1e-3)) <= 16 * np.finfo(float).eps * 6.0
    assert 3.0 < res.time[-1] < 6.0
    assert np.all(np.isfinite(res["plant.Pe2"]))
    assert np.max(np.abs(res["plant.dw"])) > 1e-2      # the record shows the growth that led to the failure
    assert (out / "published.ssp").exists() and (out / "summary.json").exists()
