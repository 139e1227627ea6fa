"""Run-time errors: one line, the file, the component, the variable (where there is one) and the time as the
CosimError's attributes, with everything recorded up to the failure kept (in memory and in the streamed CSV file)."""
import numpy as np
import pytest

from cosim.master.errors import CosimError
from cosim.master.execution import Execution
from cosim.master import Master
from cosim.master.observers import CsvWriter, TimeSeriesRecorder, read_csv
from cosim.master.algorithms import make_algorithm
from cosim.master.ssp import read_system
from fmus_for_tests.support import lag_fmu, loop_ssp  # noqa: F401


def _run(ssp, tmp_path, **kw):
    """A fresh execution per run: a failed pythonfmu instance must not be reused."""
    rec = TimeSeriesRecorder(["a.y", "b.y"])
    csv = CsvWriter(tmp_path / "results.csv", ["a.y", "b.y"])
    with Execution(read_system(ssp)) as ex:
        with pytest.raises(CosimError) as info:
            ex.run(make_algorithm(kw.pop("algorithm", "gauss-seidel")), observers=[rec, csv], **kw)
    error = info.value
    assert "\n" not in str(error) and error.file == str(ssp)
    return error, rec.series(), read_csv(tmp_path / "results.csv")


@pytest.mark.parametrize("algorithm", ["jacobi", "gauss-seidel", "iterative"])
def test_fmu_failing_mid_run(loop_ssp, tmp_path, algorithm):
    error, series, csv = _run(loop_ssp, tmp_path, step=0.01, stop=1.0, parameters={"b.fail_time": 0.5},
                              algorithm=algorithm)
    assert (error.component, error.variable, error.fmi_function) == ("b", None, "fmi2DoStep")
    assert error.status == "fatal" and error.time == 0.5     # pythonfmu: an exception in do_step is fatal
    assert "deliberate failure at t = 0.5" in str(error)  # the FMU's own logged reason (no attribute holds it)
    # the clock counts integer ns, t = 500000000 / 1e9: exactly the double 0.5
    assert not series.complete and series.time[-1] == 0.5 and len(series) == 51
    assert np.array_equal(csv.time, series.time) and np.array_equal(csv.values, series.values)


@pytest.mark.parametrize("algorithm", ["jacobi", "gauss-seidel", "iterative"])
def test_fmu_returning_nan_mid_run(loop_ssp, tmp_path, algorithm):
    error, series, csv = _run(loop_ssp, tmp_path, step=0.01, stop=1.0, parameters={"b.nan_time": 0.5},
                              algorithm=algorithm)
    assert (error.component, error.variable, error.fmi_function, error.time) == ("b", "y", None, 0.5)
    assert "returned nan" in str(error)    # what it returned (no attribute holds the value)
    assert series.time[-1] == 0.49 and np.all(np.isfinite(series.values))  # 490000000 / 1e9, correctly rounded
    assert len(csv) == len(series) == 50


# (settings, (component, variable) the error names, which check refused them: no attribute says that)
@pytest.mark.parametrize("kw, where, check", [
    (dict(step=0.003, stop=1.0), (None, None), "not a whole number of steps of 0.003 s"),
    (dict(step=1e-10, stop=1.0), (None, None), "not a whole number of nanoseconds"),
    (dict(step=0.01, stop=0.0), (None, None), "must be after the start time"),
    (dict(step=0.01, stop=1.0, steps={"b": 0.015}), ("b", None), "not a whole multiple of the base step"),
    (dict(step=0.01, stop=1.0, steps={"b": 0.03}), ("b", None), "does not divide the run"),
    (dict(step=0.01, stop=1.0, steps={"c": 0.02}), ("c", None), "unknown components"),
    (dict(step=0.01, stop=1.0, parameters={"a.nope": 1.0}), ("a", "nope"), "has no variable"),
    (dict(step=0.01, stop=1.0, parameters={"a.y": 1.0}), ("a", "y"), "cannot be given a value"),
    (dict(step=0.01, stop=1.0, parameters={"a.mode": 0.5}), ("a", "mode"), "expects an Integer"),
])
def test_bad_run_settings_fail_before_anything_runs(loop_ssp, kw, where, check):
    with Execution(read_system(loop_ssp)) as ex:
        rec = TimeSeriesRecorder(["a.y"])
        with pytest.raises(CosimError) as info:
            ex.run(make_algorithm("jacobi"), observers=[rec], **kw)
        error = info.value
        assert error.file == str(loop_ssp) and (error.component, error.variable) == where
        assert (error.fmi_function, error.status, error.time) == (None, None, None)   # no FMU was called
        assert check in str(error) and "\n" not in str(error)
        assert len(rec.series()) == 0
        ex.run(make_algorithm("jacobi"), step=0.01, stop=0.1)  # the execution is still usable


def test_an_instance_that_failed_fatally_is_not_reused(loop_ssp):
    with Execution(read_system(loop_ssp)) as ex:
        with pytest.raises(CosimError):
            ex.run(make_algorithm("jacobi"), step=0.01, stop=1.0, parameters={"b.fail_time": 0.2})
        with pytest.raises(CosimError) as info:
            ex.run(make_algorithm("jacobi"), step=0.01, stop=1.0)
        error = info.value
        assert (error.file, error.component, error.fmi_function, error.status) == (str(loop_ssp), "b", "fmi2Reset",
                                                                                   "fatal")


def test_master_returns_partial_results(loop_ssp):
    with Master(loop_ssp) as master:
        result = master.run(stop=1.0, step=0.01, parameters={"a.nan_time": 0.25}, raise_errors=False)
    assert not result.complete and "variable 'y': the FMU returned nan at t = 0.25 s" in result.error
    assert result.series.time[-1] == 0.24  # integer-ns clock: the correctly rounded 0.24
    assert set(result.series.columns) == {"a.y", "b.y"}
