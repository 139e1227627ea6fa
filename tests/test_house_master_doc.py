"""docs/master.md's example runs as it stands on FMUs that are not the study's (two first-order lags), after the
page's own command made its ``loop.ssp``, and its numbers are right: first order in the step against the loop's
closed-form solution."""
from __future__ import annotations

import contextlib
import io
import os
import re
import shlex
import subprocess
import sys
from pathlib import Path

import numpy as np

from cosim.master.observers import read_csv
from fmus_for_tests.support import loop_reference

ROOT = Path(__file__).resolve().parents[1]
DOC = ROOT / "docs" / "master.md"


def _block(language: str) -> str:
    text = DOC.read_text()
    section = text[text.index("## Using the master on your own FMUs"):]
    return re.search(rf"```{language}\n(.*?)```", section, re.S).group(1)


def _example() -> str:
    return _block("python")


def _make_loop_ssp(folder: Path) -> None:
    """The page's command, run in ``folder`` as a user runs it at the clone's root: its ``VAR=path`` prefixes
    are relative to the clone, ``python`` is this interpreter."""
    (line,) = [ln for ln in _block("sh").splitlines() if ln.strip()]
    words = shlex.split(line, comments=True)
    env = dict(os.environ)
    while "=" in words[0]:
        name, _, value = words.pop(0).partition("=")
        env[name] = str(ROOT / value)
    assert words[0] == "python"
    proc = subprocess.run([sys.executable, *words[1:]], cwd=folder, env=env, capture_output=True, text=True,
                          timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]


def test_the_example_is_short():
    assert len(_example().strip().splitlines()) <= 20


def test_the_example_runs_and_its_numbers_are_right(tmp_path, monkeypatch):
    _make_loop_ssp(tmp_path)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["loop.ssp"]    # the lag FMU's build folder is gone
    monkeypatch.chdir(tmp_path)
    namespace, out = {}, io.StringIO()
    with contextlib.redirect_stdout(out):
        exec(compile(_example(), str(DOC), "exec"), namespace)
    failed = namespace["failed"]
    assert (failed.component, failed.fmi_function, failed.status) == ("b", "fmi2DoStep", "fatal")
    assert abs(failed.time - 0.5) < 1e-12 and abs(failed.partial.series.time[-1] - 0.5) < 1e-12
    first, finer = namespace["first"], namespace["finer"]
    csv = read_csv(tmp_path / "loop.csv")
    assert np.array_equal(csv.time, first.series.time) and np.array_equal(csv["a.y"], first.series["a.y"])
    # Gauss-Seidel holds each input over a step: first order, so halving h halves the mean error against the
    # exact continuous loop, up to an O(h) correction (measured 1.97 at h = 10 ms -> 5 ms; a second-order or a
    # broken coupling gives about 4 or about 1)
    errors = [np.mean(np.abs(r.series["a.y"] - loop_reference(r.series.time)["a.y"])) for r in (first, finer)]
    assert 1.8 < errors[0] / errors[1] < 2.2
