"""The default coupling (Gauss-Seidel at 1 ms, cosim.master.DEFAULT_ALGORITHM) is stable for every controller set
at every loading on the nonlinear plant, for the study's 0.1 pu Pe2 reference step; Jacobi at the same step is not
(the published set diverges: its inputs lag a step through the fast, high-gain Kvdc loop)."""
import numpy as np
import pytest

from controllers.definitions import available_sets
from cosim.master import DEFAULT_ALGORITHM, DEFAULT_STEP, Master
from cosim.study.metrics import stability
from cosim.study.scenarios import LOAD_CODES

SIGNALS = ("plant.dPe2", "plant.dVdc", "plant.dw")


@pytest.mark.parametrize("set_name", available_sets())
def test_default_algorithm_is_stable_at_every_loading(built_fmus, set_name):
    assert (DEFAULT_ALGORITHM, DEFAULT_STEP) == ("gauss-seidel", 1e-3)
    with Master(built_fmus / f"{set_name}.ssp", record=list(SIGNALS)) as master:
        for load, code in LOAD_CODES.items():
            result = master.run(stop=16.0, parameters={"plant.load": code}, raise_errors=False)
            s = result.series
            assert result.complete, (load, result.error)
            verdict = stability(s.time, {v.split(".")[1]: s[v] for v in SIGNALS}, 1.0)
            assert verdict.stable, (set_name, load, verdict)
            assert np.max(np.abs(s["plant.dw"])) < 1e-2


def test_jacobi_at_1ms_diverges_with_the_published_set(built_fmus):
    with Master(built_fmus / "published.ssp", record=list(SIGNALS)) as master:
        result = master.run(stop=16.0, algorithm="jacobi", raise_errors=False)
    assert not result.complete and "component 'plant'" in result.error
    assert result.series.time[-1] < 16.0


@pytest.mark.slow
@pytest.mark.parametrize("set_name", available_sets())
def test_iterative_algorithm_is_stable_at_every_loading(built_fmus, set_name):
    with Master(built_fmus / f"{set_name}.ssp", record=list(SIGNALS)) as master:
        for load, code in LOAD_CODES.items():
            result = master.run(stop=16.0, algorithm="iterative", parameters={"plant.load": code},
                                raise_errors=False)
            s = result.series
            assert result.complete, (load, result.error)
            assert stability(s.time, {v.split(".")[1]: s[v] for v in SIGNALS}, 1.0).stable, (set_name, load)
