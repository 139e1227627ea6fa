"""Atomic writes of the CSV files: the observers' results files (write_csv, the streaming CsvWriter) and the FMU
builder's cross-check files are written under a temporary name in the same folder and renamed into place, so the
file's name holds its old content or the new complete one, never a half-written file."""
from __future__ import annotations

import numpy as np
import pytest

from cosim.master.algorithms import make_algorithm
from cosim.master.errors import CosimError, Interrupted
from cosim.master.execution import Execution
from cosim.master.interrupts import Interrupt
from cosim.master.observers import CsvWriter, Observer, TimeSeries, TimeSeriesRecorder, read_csv, write_csv
from cosim.master.ssp import read_system
from fmus_for_tests.support import lag_fmu, loop_ssp  # noqa: F401

OLD = "time,a.y\n0.0,42.0\n"


class Unprintable:
    """A value that fails to be written (the writer dies mid-file, after the rows before it)."""

    def __float__(self):
        raise ValueError("cannot be written")

    __str__ = __repr__ = __float__


def _others(folder, keep):
    return sorted(p.name for p in folder.iterdir() if p.name not in keep)


def test_write_csv_that_fails_mid_file_leaves_the_old_file(tmp_path):
    path = tmp_path / "results.csv"
    path.write_text(OLD)
    values = np.array([[1.0], [2.0], [Unprintable()], [4.0]], dtype=object)
    with pytest.raises((TypeError, ValueError)):
        write_csv(TimeSeries(np.arange(4.0), ("a.y",), values), path)
    assert path.read_text() == OLD and _others(tmp_path, {"results.csv"}) == []
    good = TimeSeries(np.arange(3.0), ("a.y",), np.array([[1.0], [2.0], [3.0]]))
    write_csv(good, path)
    back = read_csv(path)
    assert np.array_equal(back.time, good.time) and np.array_equal(back.values, good.values)
    assert _others(tmp_path, {"results.csv"}) == []


class Probe(Observer):
    """At step ``at``: what the CSV file's name holds, and (optionally) a stop request as Ctrl-C would make."""

    def __init__(self, path, at, interrupt=None):
        self.path, self.at, self.interrupt, self.seen = path, at, interrupt, None

    def step_complete(self, n):
        if n == self.at:
            self.seen = self.path.read_text() if self.path.exists() else None
            if self.interrupt is not None:
                self.interrupt.request()


@pytest.fixture
def execution(loop_ssp):
    with Execution(read_system(loop_ssp)) as ex:
        yield ex


def test_csv_writer_renames_the_file_into_place_when_the_run_ends(execution, tmp_path):
    path = tmp_path / "results.csv"
    path.write_text(OLD)
    rec, csv, probe = TimeSeriesRecorder(["a.y", "b.y"]), CsvWriter(path, ["a.y", "b.y"]), Probe(path, 50)
    execution.run(make_algorithm("jacobi"), step=0.01, stop=1.0, observers=[rec, csv, probe])
    assert probe.seen == OLD                         # mid-run, the name still held the old file
    back, s = read_csv(path), rec.series()
    assert np.array_equal(back.time, s.time) and np.array_equal(back.values, s.values)
    assert _others(tmp_path, {"results.csv"}) == []


def test_a_failed_run_puts_its_rows_up_to_the_failure_in_place(execution, tmp_path):
    path = tmp_path / "results.csv"
    path.write_text(OLD)
    rec, csv = TimeSeriesRecorder(["a.y", "b.y"]), CsvWriter(path, ["a.y", "b.y"])
    with pytest.raises(CosimError) as info:
        execution.run(make_algorithm("jacobi"), step=0.01, stop=1.0, parameters={"b.fail_time": 0.5},
                      observers=[rec, csv])
    back, s = read_csv(path), rec.series()
    assert info.value.time == 0.5 and back.time[-1] == 0.5
    assert np.array_equal(back.time, s.time) and np.array_equal(back.values, s.values)
    assert _others(tmp_path, {"results.csv"}) == []


def test_a_stopped_run_leaves_the_old_file(loop_ssp, tmp_path):
    path = tmp_path / "results.csv"
    path.write_text(OLD)
    interrupt = Interrupt(raises=False)
    with Execution(read_system(loop_ssp), interrupt=interrupt) as ex:
        with pytest.raises(Interrupted) as info:
            ex.run(make_algorithm("jacobi"), step=0.01, stop=1.0,
                   observers=[CsvWriter(path, ["a.y", "b.y"]), Probe(path, 30, interrupt)])
    assert info.value.time == 0.3                    # the step it was asked at: 30 x 10 ms (integer-ns clock)
    assert path.read_text() == OLD and _others(tmp_path, {"results.csv"}) == []


def _structured(**columns):
    dtype = [(name, object if any(isinstance(v, Unprintable) for v in values) else float)
             for name, values in columns.items()]
    return np.array(list(zip(*columns.values())), dtype=dtype)


def test_cross_check_files_are_written_whole_or_not_at_all(tmp_path):
    from fmpy.util import read_csv as fmpy_read_csv

    from fmus.crosscheck import write_cross_check

    names = ["m_in.csv", "m_ref.csv", "m_ref.opt"]
    for name in names:
        (tmp_path / name).write_text("old\n")
    inputs = _structured(time=[0.0, 1.0], u=[0.0, 0.5])
    broken = _structured(time=[0.0, 0.5, 1.0], y=[1.0, Unprintable(), 3.0])
    with pytest.raises((TypeError, ValueError)):
        write_cross_check(tmp_path, "m", inputs, broken)
    assert (tmp_path / "m_ref.csv").read_text() == "old\n"     # the failed file: its old content, not a part
    assert _others(tmp_path, set(names)) == []                  # no temporary left
    reference = _structured(time=[0.0, 0.5, 1.0], y=[1.0, 2.0, 3.0])
    paths = write_cross_check(tmp_path, "m", inputs, reference)
    assert [p.name for p in paths] == names and _others(tmp_path, set(names)) == []
    for path, data in zip(paths, (inputs, reference)):
        back = fmpy_read_csv(str(path))
        assert back.dtype.names == data.dtype.names
        assert all(np.array_equal(back[n], data[n]) for n in data.dtype.names)
    assert (tmp_path / "m_ref.opt").read_text().startswith("StartTime,")
