"""The closed loop of every controller set agrees between the native and the Python kind to 1e-9 pu (same master,
same step, same SSP scenario), in the Pe2-reference step, the Pm step and the terminal fault."""
import numpy as np
import pytest

from controllers.definitions import available_sets
from fmus.ssp import SspScenario, write_ssp
from fmus_for_tests.native import native_dir

#: Each FMU pair agrees to ~1e-13 of its signals' excursions (tests/test_native_equivalence.py); the loop is stable
#: at 1 ms with the default coupling, and its sensitivity peak (< 10 for every set) bounds how much feedback can
#: amplify such differences: ~1e-12 pu expected (measured <= 6e-13 over 15 s). 1e-9 pu is the issue's bound.
CLOSED_LOOP_TOL = 1e-9
STOP = 3.0

SCENARIOS = {
    "pe2-step": {"kpe2": {"ref_step_time": 1.0, "ref_step_size": 0.1}},
    "pe2-step-heavy": {"plant": {"load": 1}, "kpe2": {"ref_step_time": 1.0, "ref_step_size": 0.1}},
    "pm-step": {"plant": {"pm_step_time": 1.0, "pm_step_size": 0.1}},
    "pm-step-very-heavy": {"plant": {"load": 2, "pm_step_time": 1.0, "pm_step_size": 0.1}},
    "fault-15ms": {"plant": {"fault_start": 1.0, "fault_duration": 0.015}},
}


def _run(ssp):
    from cosim.master import cosimulate

    result = cosimulate(ssp)
    assert result.error is None and result.series.complete
    return result.series


@pytest.mark.parametrize("scenario", list(SCENARIOS))
@pytest.mark.parametrize("set_name", available_sets())
def test_closed_loop_native_equals_python(tmp_path, built_fmus, set_name, scenario):
    params = {"plant": {"load": 0}, **SCENARIOS[scenario]}
    sc = SspScenario(parameters=params, stop_time=STOP, step_size=1e-3, name=scenario)
    native = _run(write_ssp(tmp_path / "native.ssp", set_name, native_dir(), sc))
    python = _run(write_ssp(tmp_path / "python.ssp", set_name, built_fmus, sc))
    assert native.columns == python.columns and len(native) == len(python) == int(round(STOP / 1e-3)) + 1
    moved = np.ptp(python.values, axis=0)
    # the disturbance reached the loop (the published Kpe2 moves dw by only ~1e-7 after a Pe2 step: spec §6)
    assert moved[native.columns.index("plant.dw")] > 1e-8
    assert np.max(np.abs(native.values - python.values)) <= CLOSED_LOOP_TOL


@pytest.mark.parametrize("scenario", list(SCENARIOS))
@pytest.mark.parametrize("set_name", available_sets())
def test_closed_loop_fmi3_equals_fmi2(tmp_path, set_name, scenario):
    """The FMI 3.0 twins (native-fmi3: the same C model behind fmi3DoStep, FMPy's FMU3Slave in the master) give the
    FMI 2.0 closed loop: the same arithmetic in the same order, so equal to the bit is expected (measured: 0);
    1e-9 pu is the issue's bound."""
    params = {"plant": {"load": 0}, **SCENARIOS[scenario]}
    sc = SspScenario(parameters=params, stop_time=STOP, step_size=1e-3, name=scenario)
    fmi2 = _run(write_ssp(tmp_path / "fmi2.ssp", set_name, native_dir(), sc))
    fmi3 = _run(write_ssp(tmp_path / "fmi3.ssp", set_name, native_dir("3.0"), sc))
    assert fmi3.columns == fmi2.columns and len(fmi3) == len(fmi2) == int(round(STOP / 1e-3)) + 1
    assert np.ptp(fmi2.values, axis=0)[fmi2.columns.index("plant.dw")] > 1e-8     # the disturbance reached the loop
    assert np.max(np.abs(fmi3.values - fmi2.values)) <= CLOSED_LOOP_TOL
