"""A second FMI engine: libcosim replays the SSP file of every set with the native FMUs to its stop time and equals
our master's Jacobi run (libcosim's own coupling) to 1e-9 pu."""
import numpy as np
import pytest

from controllers.definitions import available_sets
from fmus.ssp import DEFAULT_SCENARIO, SspScenario, write_ssp
from fmus_for_tests.native import native_dir

pytest.importorskip("libcosimpy")

STOP = 3.0
#: Both engines run the same Jacobi scheme on the same binaries; they differ only in how the communication points
#: are formed (libcosim: integer nanoseconds), a few ulp of t. The published set is unstable under Jacobi at 1 ms
#: (growth ~1.0025 per step, it reaches NaN near t = 9 s in both engines and with both FMU kinds), so a
#: difference of 1e-14 grows by e^7.5 ~ 2e3 over 3 s: ~1e-11, inside the issue's 1e-9 pu.
ENGINE_TOL = 1e-9
OUTPUTS = ("Pe2", "Vdc", "dw")


@pytest.mark.parametrize("set_name", available_sets())
def test_libcosim_replays_native_ssp_like_our_jacobi(tmp_path, set_name):
    from cosim.master import cosimulate
    from fmus.validation import run_libcosim

    scenario = SspScenario(parameters=DEFAULT_SCENARIO.parameters, stop_time=STOP, step_size=1e-3, name="pe2-step")
    ssp = write_ssp(tmp_path / f"{set_name}.ssp", set_name, native_dir(), scenario)
    times, series = run_libcosim(ssp, seconds=STOP, outputs=OUTPUTS)
    assert len(times) == int(round(STOP / 1e-3)) and abs(times[-1] - STOP) < 1e-12
    ours = cosimulate(ssp, algorithm="jacobi", record=[f"plant.{n}" for n in OUTPUTS])
    assert ours.error is None
    for name in OUTPUTS:
        mine = ours.series[f"plant.{name}"][1:]  # libcosim samples after each step, ours from t0
        assert np.max(np.abs(series[name] - mine)) <= ENGINE_TOL, name
