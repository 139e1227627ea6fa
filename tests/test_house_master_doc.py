"""docs/master.md's example runs as it stands on FMUs that are not the study's (two first-order lags), and its
numbers are right: first order in the step against the loop's closed-form solution."""
from __future__ import annotations

import contextlib
import io
import re
from pathlib import Path

import numpy as np

from cosim.master.observers import read_csv
from fmus_for_tests.support import LOOP, LOOP_CONNECTIONS, lag_fmu, loop_reference, ssd_text, write_ssp  # noqa: F401

DOC = Path(__file__).resolve().parents[1] / "docs" / "master.md"


def _example() -> str:
    text = DOC.read_text()
    section = text[text.index("## Using the master on your own FMUs"):]
    return re.search(r"```python\n(.*?)```", section, re.S).group(1)


def test_the_example_is_short():
    assert len(_example().strip().splitlines()) <= 20


def test_the_example_runs_and_its_numbers_are_right(lag_fmu, tmp_path, monkeypatch):
    ssd = ssd_text({"a": "lag.fmu", "b": "lag.fmu"}, LOOP_CONNECTIONS, parameters=LOOP, stop=2.0, step=0.01)
    write_ssp(tmp_path / "loop.ssp", ssd, {"lag.fmu": lag_fmu})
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
