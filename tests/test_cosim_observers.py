"""Observers: the recorder's decimation, the CSV files, and observing a variable that is not connected."""
import numpy as np
import pytest

from cosim.master.algorithms import make_algorithm
from cosim.master.errors import CosimError
from cosim.master.execution import Execution
from cosim.master.observers import CsvWriter, TimeSeriesRecorder, read_csv, write_csv
from cosim.master.ssp import read_system
from fmus_for_tests.support import lag_fmu, loop_ssp  # noqa: F401


@pytest.fixture(scope="module")
def execution(loop_ssp):
    ex = Execution(read_system(loop_ssp), observe=["a.x", "a.T", "a.mode"])
    yield ex
    ex.close()


def test_decimation_keeps_every_kth_step_and_the_stop_time(execution, tmp_path):
    full, dec = TimeSeriesRecorder(["a.y", "b.y"]), TimeSeriesRecorder(["a.y", "b.y"], decimation=7)
    csv = CsvWriter(tmp_path / "dec.csv", ["a.y", "b.y"], decimation=7)
    execution.run(make_algorithm("gauss-seidel"), step=0.01, stop=1.0, observers=[full, dec, csv])
    f, d = full.series(), dec.series()
    keep = list(range(0, 101, 7)) + [100]
    assert np.array_equal(d.time, f.time[keep]) and np.array_equal(d.values, f.values[keep])  # the same samples
    back = read_csv(tmp_path / "dec.csv")
    assert np.array_equal(back.time, d.time) and np.array_equal(back.values, d.values)  # repr round-trips


def test_write_csv_header_and_exact_values(execution, tmp_path):
    rec = TimeSeriesRecorder(["a.y", "b.y", "a.x"])
    execution.run(make_algorithm("jacobi"), step=0.01, stop=0.5, observers=[rec])
    s = rec.series()
    path = write_csv(s, tmp_path / "r.csv")
    assert path.read_text().splitlines()[0] == "time,a.y,b.y,a.x"
    back = read_csv(path)
    assert back.columns == s.columns and np.array_equal(back.values, s.values)
    d = s.as_dict()
    assert list(d) == ["time", "a.y", "b.y", "a.x"] and np.array_equal(d["time"], s.time)
    assert all(np.array_equal(d[c], s.values[:, k]) for k, c in enumerate(s.columns))


def test_locals_parameters_and_integers_can_be_observed(execution):
    rec = TimeSeriesRecorder(["a.x", "a.T", "a.mode", "a.y"])
    execution.run(make_algorithm("gauss-seidel"), step=0.01, stop=0.3, observers=[rec],
                  parameters={"a.T": 0.4, "a.mode": 3})
    s = rec.series()
    assert np.all(s["a.T"] == 0.4) and np.all(s["a.mode"] == 3)
    assert s["a.x"][0] == 0.2  # x0, bound from the file as the double 0.2 and read back unchanged
    # y_a = x_a + D_a y_b, y_b = x_b + D_b y_a at t0 (loop settled): y_a = 0.2 / (1 - 0.4 * -0.5) = 1/6. The
    # settling sweeps contract by |D_a D_b| = 0.2 per sweep and stop at a change <= initial_tolerance relative
    # to 1 + |y|, so the error is <= 0.2 / 0.8 of that last change: <= 3e-13 for the default 1e-12 tolerance
    assert s["a.y"][0] == pytest.approx(1 / 6, abs=1e-12)


def test_observing_what_is_not_on_the_bus(execution):
    rec = TimeSeriesRecorder(["b.x"])
    with pytest.raises(CosimError, match="b.x is not on the bus; observe it when creating the execution"):
        execution.run(make_algorithm("jacobi"), step=0.01, stop=0.1, observers=[rec])
    with pytest.raises(CosimError, match="component 'a' .* has no variable 'zz'"):
        TimeSeriesRecorder(["a.zz"]).start(execution, None)
    with pytest.raises(CosimError, match="decimation must be a positive integer"):
        TimeSeriesRecorder(["a.y"], decimation=0)
