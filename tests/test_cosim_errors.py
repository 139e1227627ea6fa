"""Run-time errors: one line naming the file, the component, the variable (where there is one) and the time,
with everything recorded up to the failure kept (in memory and in the streamed CSV file)."""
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
    message = str(info.value)
    assert "\n" not in message and str(ssp) in message
    return message, rec.series(), read_csv(tmp_path / "results.csv")


@pytest.mark.parametrize("algorithm", ["jacobi", "gauss-seidel", "iterative"])
def test_fmu_failing_mid_run(loop_ssp, tmp_path, algorithm):
    message, series, csv = _run(loop_ssp, tmp_path, step=0.01, stop=1.0, parameters={"b.fail_time": 0.5},
                                algorithm=algorithm)
    assert "component 'b' (lag.fmu)" in message and "fmi2DoStep failed" in message
    assert "at t = 0.5 s" in message and "deliberate failure at t = 0.5" in message  # the FMU's own reason
    # the clock counts integer ns, t = 500000000 / 1e9: exactly the double 0.5
    assert not series.complete and series.time[-1] == 0.5 and len(series) == 51
    assert np.array_equal(csv.time, series.time) and np.array_equal(csv.values, series.values)


@pytest.mark.parametrize("algorithm", ["jacobi", "gauss-seidel", "iterative"])
def test_fmu_returning_nan_mid_run(loop_ssp, tmp_path, algorithm):
    message, series, csv = _run(loop_ssp, tmp_path, step=0.01, stop=1.0, parameters={"b.nan_time": 0.5},
                                algorithm=algorithm)
    assert "component 'b' (lag.fmu), variable 'y': the FMU returned nan at t = 0.5 s" in message
    assert series.time[-1] == 0.49 and np.all(np.isfinite(series.values))  # 490000000 / 1e9, correctly rounded
    assert len(csv) == len(series) == 50


@pytest.mark.parametrize("kw, expected", [
    (dict(step=0.003, stop=1.0), "the stop time 1 s is not a whole number of steps of 0.003 s after the start "
                                 "time 0 s (333.333 steps)"),
    (dict(step=1e-10, stop=1.0), "the step 1e-10 s is not a whole number of nanoseconds"),
    (dict(step=0.01, stop=0.0), "the stop time 0 s must be after the start time 0 s"),
    (dict(step=0.01, stop=1.0, steps={"b": 0.015}), "the communication step 0.015 s of 'b' is not a whole "
                                                    "multiple of the base step 0.01 s"),
    (dict(step=0.01, stop=1.0, steps={"b": 0.03}), "the communication step 0.03 s of 'b' does not divide the run"),
    (dict(step=0.01, stop=1.0, steps={"c": 0.02}), "communication steps given for unknown components ['c']"),
    (dict(step=0.01, stop=1.0, parameters={"a.nope": 1.0}), "component 'a' (lag.fmu) has no variable 'nope'"),
    (dict(step=0.01, stop=1.0, parameters={"a.y": 1.0}), "override: a.y: cannot be given a value (causality "
                                                         "output"),
    (dict(step=0.01, stop=1.0, parameters={"a.mode": 0.5}), "override: a.mode: expects an Integer, got 0.5"),
])
def test_bad_run_settings_fail_before_anything_runs(loop_ssp, kw, expected):
    with Execution(read_system(loop_ssp)) as ex:
        rec = TimeSeriesRecorder(["a.y"])
        with pytest.raises(CosimError) as info:
            ex.run(make_algorithm("jacobi"), observers=[rec], **kw)
        assert expected in str(info.value) and "\n" not in str(info.value)
        assert len(rec.series()) == 0
        ex.run(make_algorithm("jacobi"), step=0.01, stop=0.1)  # the execution is still usable


def test_an_instance_that_failed_fatally_is_not_reused(loop_ssp):
    with Execution(read_system(loop_ssp)) as ex:
        with pytest.raises(CosimError):
            ex.run(make_algorithm("jacobi"), step=0.01, stop=1.0, parameters={"b.fail_time": 0.2})
        with pytest.raises(CosimError, match="component 'b' .*fatal error earlier; start a new execution"):
            ex.run(make_algorithm("jacobi"), step=0.01, stop=1.0)


def test_master_returns_partial_results(loop_ssp):
    with Master(loop_ssp) as master:
        result = master.run(stop=1.0, step=0.01, parameters={"a.nan_time": 0.25}, raise_errors=False)
    assert not result.complete and "variable 'y': the FMU returned nan at t = 0.25 s" in result.error
    assert result.series.time[-1] == 0.24  # integer-ns clock: the correctly rounded 0.24
    assert set(result.series.columns) == {"a.y", "b.y"}
