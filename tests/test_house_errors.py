"""Issue 13, defect 8: a failed run's error carries its facts as attributes (file, component, variable, FMI
function, status, time) and what was recorded up to the failure, so programs read them, not the message."""
import math

import pytest

from cosim.master import Master
from cosim.master.errors import CosimError
from cosim.study.runner import RunFailed, run_ssp
from fmus_for_tests.support import LOOP, LOOP_CONNECTIONS, lag_fmu, loop_ssp, ssd_text, write_ssp  # noqa: F401


@pytest.mark.parametrize("algorithm", ["jacobi", "gauss-seidel"])
def test_failed_step_names_its_facts(loop_ssp, algorithm):
    with Master(loop_ssp, record=["a.y", "b.y"]) as master:
        with pytest.raises(CosimError) as info:
            master.run(stop=1.0, step=0.01, algorithm=algorithm, parameters={"b.fail_time": 0.5})
    exc = info.value
    assert (exc.file, exc.component, exc.variable) == (str(loop_ssp), "b", None)
    assert (exc.fmi_function, exc.status) == ("fmi2DoStep", "fatal")  # pythonfmu maps an exception to fatal
    assert exc.time == pytest.approx(0.5, abs=1e-12)
    series = exc.partial.series
    assert not series.complete and series.time[-1] == pytest.approx(0.5) and len(series) == 51


def test_nan_output_names_the_variable_through_the_study_runner(lag_fmu, tmp_path):
    parameters = {"a": dict(LOOP["a"]), "b": dict(LOOP["b"], nan_time=0.3)}
    ssd = ssd_text({"a": "lag.fmu", "b": "lag.fmu"}, LOOP_CONNECTIONS, parameters=parameters, stop=1.0, step=0.01)
    ssp = write_ssp(tmp_path / "nan.ssp", ssd, {"lag.fmu": lag_fmu})
    with pytest.raises(RunFailed) as info:
        run_ssp(ssp, "jacobi")
    exc = info.value
    assert (exc.file, exc.component, exc.variable, exc.fmi_function) == (str(ssp), "b", "y", None)
    assert exc.time == pytest.approx(0.3, abs=1e-12)
    assert math.isfinite(exc.partial.signals["b.y"][-1]) and exc.partial.time[-1] == pytest.approx(0.29)
