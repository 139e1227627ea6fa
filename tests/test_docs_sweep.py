"""docs/sweep.md's "Library use" example runs as a script, as a user saves and runs it: the local Dask cluster's
worker processes import the script again, so without its ``__main__`` guard each would start a sweep of its own."""
from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

from cosim.sweep import read_results

DOC = Path(__file__).resolve().parents[1] / "docs" / "sweep.md"
GRID = "grid_points(10, 10)"


def _example() -> str:
    text = DOC.read_text()
    section = text[text.index("## Library use"):]
    return re.search(r"```python\n(.*?)```", section, re.S).group(1)


def _two_cores() -> None:
    """At most two cores for the script, so its local cluster (one worker per core) has at most two workers."""
    os.sched_setaffinity(0, sorted(os.sched_getaffinity(0))[:2])


def test_the_library_example_runs_as_a_script_on_a_local_cluster(tmp_path):
    code = _example()
    assert code.count(GRID) == 1 and 'if __name__ == "__main__":' in code
    script = tmp_path / "example.py"
    script.write_text(code.replace(GRID, "grid_points(2, 1)"))    # the same script on 2 points, seconds not minutes
    tmpdir = tmp_path / "tmpdir"
    tmpdir.mkdir()
    env = dict(os.environ, TMPDIR=str(tmpdir), XDG_CACHE_HOME=str(tmp_path / "xdg"))
    proc = subprocess.run([sys.executable, script.name], cwd=tmp_path, env=env, capture_output=True, text=True,
                          timeout=300, preexec_fn=_two_cores)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "Traceback" not in proc.stderr, proc.stderr[-3000:]
    assert proc.stdout.split() == ["4", "0", "0", "4"], proc.stdout   # computed, skipped, failed, rows: 2 x 2 sets
    meta, rows = read_results(tmp_path / "sweep.parquet")
    assert meta["settings"]["engine"] == "monolithic" and len(rows) == 4
    assert all(r["status"] == "ok" and r["worker"] for r in rows)
    assert len({r["worker"] for r in rows}) <= 2 and os.listdir(tmpdir) == []
