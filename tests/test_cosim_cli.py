"""The CLI over the master: a co-simulation that fails mid-run exits non-zero with one line and keeps the results
up to the failure; a stop time that is not a whole number of steps is refused before anything runs."""
import numpy as np

from cosim.cli import main
from cosim.master.observers import read_csv


def test_failure_mid_run_exits_2_with_one_line_and_the_partial_results(built_fmus, tmp_path, capsys):
    """Jacobi at 1 ms lets the published set diverge (docs/master.md): exit 2, one line naming the file and the
    component, and results.csv holding every communication point up to the failure. Checked on the CSV and the
    exit code, not on the message's numbers (the failing call may be the step from t_n or the read at t_n+1)."""
    out = tmp_path / "run"
    code = main(["run", "--set", "published", "--algorithm", "jacobi", "--no-plot", "--fmu-dir", str(built_fmus),
                 "--out", str(out)])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2
    line = err[-1]
    assert line.startswith("upfc-cosim run: error:") and "published.ssp" in line and "component 'plant'" in line
    results = read_csv(out / "results.csv")
    n = len(results.time)
    # every 1 ms point from 0 to the last one, none missing: t_k = k * 1 ms (the master's integer-ns clock, so
    # the CSV's repr-written times equal k / 1000 to one rounding, |dt| <= eps * 16 s)
    assert np.max(np.abs(results.time - np.arange(n) * 1e-3)) <= 16 * np.finfo(float).eps * 16.0
    assert 1.0 < results.time[-1] < 16.0                       # it failed after the 1 s step, before the 16 s stop
    pe2 = results["plant.Pe2"]
    assert np.all(np.isfinite(results.values))                 # only complete, finite rows were written
    # and it stopped because it diverged: the last 0.1 s swings far more than the 0.1 s before the 1 s step
    before = np.ptp(pe2[(results.time > 0.9) & (results.time < 1.0)])
    assert np.ptp(pe2[-100:]) > 100 * max(before, 1e-6)


def test_stop_time_not_a_multiple_of_the_step(built_fmus, tmp_path, capsys):
    code = main(["run", "--set", "pi", "--step", "0.003", "--no-plot", "--fmu-dir", str(built_fmus),
                 "--out", str(tmp_path / "x")])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and "0.003" in err[0]
    assert not (tmp_path / "x" / "results.csv").exists()  # refused before anything ran


def test_a_set_whose_process_is_killed_is_one_line_and_exit_2(built_fmus, tmp_path):
    """Two sets run in two worker processes; SIGKILL one of them mid-run: the command still ends with one line."""
    import os
    import signal
    import subprocess
    import sys
    import time
    from pathlib import Path

    import psutil

    root = Path(__file__).resolve().parents[1]
    env = dict(os.environ, PYTHONPATH=str(root))
    proc = subprocess.Popen([sys.executable, "-m", "cosim.cli", "run", "--no-plot", "--set", "pi", "--set",
                             "published", "--fmu-dir", str(built_fmus), "--out", str(tmp_path / "run")],
                            env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 60
    children = []
    while not children and time.monotonic() < deadline and proc.poll() is None:
        children = psutil.Process(proc.pid).children()
        time.sleep(0.05)
    assert children, "the sets did not get worker processes"
    os.kill(children[0].pid, signal.SIGKILL)
    out, err = proc.communicate(timeout=120)
    last = err.strip().splitlines()[-1]
    assert proc.returncode == 2, err[-2000:]
    assert last.startswith("upfc-cosim run: error: set ") and "process ended abnormally" in last
    assert "Traceback" not in err


def test_a_time_beyond_the_int64_nanosecond_clock_is_a_cosim_error_naming_the_file():
    """--stop 1e300 used to end in an OverflowError traceback inside the clock (F8)."""
    import pytest

    from cosim.master.errors import CosimError
    from cosim.master.execution import Clock

    for start, step, stop in ((0.0, 1e-3, 1e300), (0.0, 1e300, 2e300), (-1e12, 1e-3, 1.0)):
        with pytest.raises(CosimError) as info:
            Clock(start, step, stop, "x.ssp")
        assert info.value.file == "x.ssp" and len(str(info.value).splitlines()) == 1


def test_a_run_refused_before_its_first_step_leaves_the_earlier_run_as_it_was(built_fmus, tmp_path, capsys):
    """The plant FMU's binary is damaged (the archive, its modelIdentifier and GUID as built): the set fails while
    loading, before any sample. Nothing of the new run replaces the earlier complete one (F7), and no folder of
    it is left anywhere."""
    import shutil
    import zipfile

    from fmpy import platform, sharedLibraryExtension

    out = tmp_path / "o2"
    args = ["run", "--set", "pi", "--stop", "2", "--out", str(out)]
    assert main([*args, "--fmu-dir", str(built_fmus)]) == 0
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    damaged = tmp_path / "fmus"
    shutil.copytree(built_fmus, damaged)
    plant = damaged / "upfc_plant.fmu"
    with zipfile.ZipFile(built_fmus / "upfc_plant.fmu") as src, zipfile.ZipFile(plant, "w") as dst:
        for item in src.infolist():
            binary = item.filename == f"binaries/{platform}/upfc_plant{sharedLibraryExtension}"
            dst.writestr(item, b"not a shared library" if binary else src.read(item))
    capsys.readouterr()
    assert main([*args, "--fmu-dir", str(damaged)]) == 2
    errors = [line for line in capsys.readouterr().err.splitlines() if line.startswith("upfc-cosim run: error:")]
    assert len(errors) == 1 and "upfc_plant.fmu" in errors[0]
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["fmus", "o2"]
