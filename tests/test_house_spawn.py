"""Issue 13, defect 8: ``upfc-cosim run`` with several sets (one process per set) works under the ``spawn``
start method (the default on Windows and macOS), and gives the numbers of the serial run bit for bit."""
from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
SPAWNED = ("import multiprocessing, sys; multiprocessing.set_start_method('spawn'); "
           "from cosim.cli import main; sys.exit(main(sys.argv[1:]))")


def _run(code, fmu_dir, out, *sets):
    argv = ["run", "--no-plot", "--stop", "1.1", "--fmu-dir", str(fmu_dir), "--out", str(out)]
    for s in sets:
        argv += ["--set", s]
    return subprocess.run([sys.executable, "-c", code, *argv], cwd=ROOT, capture_output=True, text=True,
                          timeout=300)


def test_two_sets_under_spawn_equal_the_serial_runs(built_fmus, tmp_path):
    proc = _run(SPAWNED, built_fmus, tmp_path / "both", "pi", "pi,damping=off")
    assert proc.returncode == 0, proc.stderr[-2000:]
    serial = "import sys; from cosim.cli import main; sys.exit(main(sys.argv[1:]))"
    for spec, slug in (("pi", "pi"), ("pi,damping=off", None)):
        alone = _run(serial, built_fmus, tmp_path / spec.replace(",", "_").replace("=", "-"), spec)
        assert alone.returncode == 0, alone.stderr[-2000:]
        mine = sorted((tmp_path / "both").glob("results-*.csv"))
        assert len(mine) == 2
        ref = np.genfromtxt(next((tmp_path / spec.replace(",", "_").replace("=", "-")).glob("results.csv")),
                            delimiter=",", names=True)
        got = [np.genfromtxt(m, delimiter=",", names=True) for m in mine]
        assert any(g.dtype.names == ref.dtype.names and all(np.array_equal(g[n], ref[n]) for n in ref.dtype.names)
                   for g in got)
    assert json.loads((tmp_path / "both" / "summary.json").read_text())["engine"] == "cosim"
