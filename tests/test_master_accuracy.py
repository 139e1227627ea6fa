"""Accuracy of the master against the monolithic reference (issue 5, acceptance 1).

The pi set on the plant FMU (linear, then nonlinear) co-simulated with each algorithm is compared with the
monolithic reference (``cosim.study.monolithic``, no FMUs) at the same instants t_n; errors are fractions of the 0.1 pu
Pe2-reference step (``cosim.study.accuracy``). The full table over macro steps is ``benchmarks/accuracy_table.py``.
"""
import numpy as np
import pytest

from cosim.study.accuracy import trajectory_error
from cosim.study.runner import monolithic_run_case
from cosim.study.runner import CosimRunner
from cosim.study.scenarios import cases
from cosim.study.setspec import SetSpec

ALGORITHMS = ("jacobi", "gauss-seidel", "iterative")
PI = SetSpec.uniform("pi")
STOP = 3.0          # s: 2 s after the step at 1 s covers the fast transient and most of the slow one
EVENT = 1.0
STEP_PU = 0.1


def _case(model):
    return cases("pe2-step", "nominal")[0].with_stop_time(STOP).with_model(model)


@pytest.fixture(scope="module")
def runners(built_fmus, tmp_path_factory):
    """One runner per algorithm, its Executions reused across models and steps."""
    out = {a: CosimRunner(built_fmus, a, 1e-3, ssp_dir=tmp_path_factory.mktemp(a)) for a in ALGORITHMS}
    yield out
    for r in out.values():
        r.close()


@pytest.fixture(scope="module")
def reference():
    cache = {}

    def get(model, step):
        if (model, step) not in cache:
            cache[(model, step)] = monolithic_run_case(_case(model), PI, step)
        return cache[(model, step)]

    return get


def _run(runners, algorithm, model, step):
    runner = runners[algorithm]
    runner.step = step
    return runner.run(_case(model), PI)


def _pe2_error(run, ref, step):
    t, sig = ref
    assert np.allclose(run.time, t, atol=1e-12, rtol=0)  # ns clock vs the reference's grid: ~eps * 16 s = 4e-15
    return trajectory_error(t, run.signals["plant.Pe2"], sig["plant.Pe2"], STEP_PU, step, events=[EVENT])


@pytest.mark.parametrize("model", ["linear", "nonlinear"])
@pytest.mark.parametrize("algorithm", ALGORITHMS)
def test_pi_set_within_one_percent_of_the_step_at_1ms(runners, reference, algorithm, model):
    h = 1e-3
    run = _run(runners, algorithm, model, h)
    t, sig = reference(model, h)
    err = _pe2_error(run, (t, sig), h)
    # the loop really moved: Pe2 went up by about the step (the PI loop's slowest mode, -0.06 1/s, leaves up to
    # its 7.7 % overshoot's remainder, < 0.3 of the step, at the end of the record)
    assert sig["plant.Pe2"][-1] - sig["plant.Pe2"][0] == pytest.approx(STEP_PU, abs=0.03)
    assert err.max_settled <= 0.01, err
    # the other plant outputs track too, relative to their own excursion
    for name in ("plant.Vdc", "plant.dw"):
        span = np.ptp(sig[name])
        e = trajectory_error(t, run.signals[name], sig[name], span, h, events=[EVENT])
        assert span > 0 and e.max_settled <= 0.01, (name, e)
    i_e = int(round(EVENT / h))
    jump = sig["plant.Pe2"][i_e] - sig["plant.Pe2"][i_e - 1]   # the controllers' D term through dPe2/dmB
    assert jump / STEP_PU > 0.2
    if algorithm == "iterative":
        # no coupling lag: the jump appears at the event instant, everything within 1 % of the step
        assert err.max <= 0.01, err
        # the iteration converges to the reference's algebraic loop solution; the 1 ms integration of both
        # sides differs by O(h) of the jump's 1 % bound above: 2 % of the jump (itself > 0.2 of the step)
        assert run.signals["plant.Pe2"][i_e] - run.signals["plant.Pe2"][i_e - 1] == pytest.approx(jump, rel=0.02)
    else:
        # zero-order-hold coupling: the recorded Pe2 at t_e still holds the old input, so the whole jump is the
        # error there, whatever the step
        # (over one 1 ms step with no input change Pe2 moves only by the plant's own drift: |dPe2/dt| h ~ 1e-9)
        assert run.signals["plant.Pe2"][i_e] == pytest.approx(run.signals["plant.Pe2"][i_e - 1], abs=1e-9)
        assert err.worst_time == pytest.approx(EVENT, abs=1e-12)  # a grid time: the ns clock's rounding
        # the error there is the jump itself, less the reference's own change over [t_e - h, t_e]: O(h) = 1e-3
        assert err.max == pytest.approx(jump / STEP_PU, rel=1e-3)


@pytest.mark.parametrize("algorithm", ALGORITHMS)
def test_error_is_first_order_in_the_macro_step(runners, reference, algorithm):
    """Halving the macro step halves the mean error (linear plant; the full table is benchmarks/accuracy_table.py)."""
    mean = {}
    for h in (2e-3, 1e-3):
        mean[h] = _pe2_error(_run(runners, algorithm, "linear", h), reference("linear", h), h).mean
    ratio = mean[2e-3] / mean[1e-3]
    assert 1.8 <= ratio <= 2.2, (mean, ratio)
