"""The default coupling (Gauss-Seidel at 1 ms, cosim.master.DEFAULT_ALGORITHM) is stable for every controller set
at every loading on the nonlinear plant, for the study's 0.1 pu Pe2 reference step; Jacobi at the same step is not
(the published set diverges: its inputs lag a step through the fast, high-gain Kvdc loop). The default's
nine runs on the Pe2 step are in test_study.py; the iterative coupling's (slow) are here."""
import pytest

from controllers.definitions import available_sets
from cosim.master import DEFAULT_ALGORITHM, DEFAULT_STEP, Master
from cosim.study.metrics import stability
from cosim.study.scenarios import LOAD_CODES

SIGNALS = ("plant.dPe2", "plant.dVdc", "plant.dw")


def test_default_algorithm_is_gauss_seidel_at_1_ms():
    """Its stability for every set at every loading on the Pe2 step is asserted, with the disturbance's effect, in
    test_study.py::test_every_case_runs_for_every_set (the same nine runs; not repeated here)."""
    from cosim.study import runner

    assert (DEFAULT_ALGORITHM, DEFAULT_STEP) == ("gauss-seidel", 1e-3) == (runner.DEFAULT_ALGORITHM, 1e-3)


def test_jacobi_at_1ms_diverges_with_the_published_set(built_fmus):
    with Master(built_fmus / "published.ssp", record=list(SIGNALS)) as master:
        # the step is given: published.ssp's own default step is 0.5 ms, where Jacobi is stable (fmus/ssp.py)
        result = master.run(stop=16.0, step=1e-3, algorithm="jacobi", raise_errors=False)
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
