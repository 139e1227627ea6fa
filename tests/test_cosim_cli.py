"""The CLI over the master: a co-simulation that fails mid-run exits non-zero with one line and keeps the results
up to the failure; a stop time that is not a whole number of steps is refused before anything runs."""
import numpy as np

from cosim.cli import main
from cosim.master.observers import read_csv


def test_failure_mid_run_exits_2_with_one_line_and_the_partial_results(built_fmus, tmp_path, capsys):
    out = tmp_path / "run"
    code = main(["run", "--set", "published", "--algorithm", "jacobi", "--no-plot", "--fmu-dir", str(built_fmus),
                 "--out", str(out)])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2
    line = err[-1]
    assert line.startswith("upfc-cosim run: error:") and "published.ssp" in line
    assert "component 'plant'" in line and "at t = " in line and "results up to the failure" in line
    t_fail = float(line.split("at t = ")[1].split(" s")[0])
    results = read_csv(out / "results.csv")
    assert 1.0 < t_fail < 16.0 and results.time[-1] == t_fail
    assert "plant.Pe2" in results.columns and np.all(np.diff(results.time) > 0)


def test_stop_time_not_a_multiple_of_the_step(built_fmus, tmp_path, capsys):
    code = main(["run", "--set", "pi", "--step", "0.003", "--no-plot", "--fmu-dir", str(built_fmus),
                 "--out", str(tmp_path / "x")])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and "not a whole number of steps of 0.003 s" in err[0]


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
