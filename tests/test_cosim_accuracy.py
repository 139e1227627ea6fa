"""Accuracy against the monolithic reference (the same closed loop without FMUs, cosim.monolithic).

The ``pi`` set's 0.1 pu Pe2 reference step at t = 1 s, linear and nonlinear plant FMU. Every algorithm holds
inputs over a macro step, so the error is first order in the step. The iterative algorithm (no coupling lag)
stays within 1 % of the step (1e-3 pu) at every sample at 1 ms. Gauss-Seidel and Jacobi lag the algebraic loop
through the feed-throughs (Pe2 depends on mB algebraically, the PI controller has a proportional term) by one
step: after the reference step their Pe2 rings for a few samples (ratio about -0.41 per step, the loop's
algebraic gain) and then stays within the 1 % as well; their time-integrated error is first order like the
iterative one. docs/master.md has the table over macro steps (benchmarks/accuracy_table.py).
"""
import numpy as np
import pytest

from cosim.master import Master

EVENT, STEP_SIZE = 1.0, 0.1
RINGING_STEPS = 12  # after this many macro steps the lagged algebraic loop has rung down below 1e-5 pu


@pytest.fixture(scope="module")
def pi_master(built_fmus):
    with Master(built_fmus / "pi.ssp", record=["plant.Pe2", "plant.Vdc", "plant.dw"]) as master:
        yield master


def _reference(master, model, stop, step):
    from controllers.definitions import controller_set
    from cosim import monolithic

    params = {f"{c}.{k}": v for c, d in master.system.start_values.items() for k, v in d.items()}
    params["plant.linear"] = model == "linear"
    return monolithic.simulate(controller_set("pi"), params, stop=stop, step=step, model=model).signals


def _errors(master, model, algorithm, step, stop, ref=None):
    ref = _reference(master, model, stop, step) if ref is None else ref
    s = master.run(stop=stop, step=step, algorithm=algorithm, parameters={"plant.linear": model == "linear"}).series
    return s.time, {v: np.abs(s[v] - ref[v]) for v in ("plant.Pe2", "plant.Vdc", "plant.dw")}, ref


@pytest.mark.parametrize("model", ["linear", "nonlinear"])
def test_iterative_within_one_percent_of_the_step_at_1ms(pi_master, model):
    t, e, ref = _errors(pi_master, model, "iterative", 1e-3, 4.0)
    assert e["plant.Pe2"].max() <= 0.01 * STEP_SIZE
    for v in ("plant.Vdc", "plant.dw"):
        excursion = np.max(np.abs(ref[v] - ref[v][0]))
        assert excursion > 0 and e[v].max() <= 0.01 * excursion, v


@pytest.mark.parametrize("model", ["linear", "nonlinear"])
def test_gauss_seidel_within_one_percent_of_the_step_at_1ms_after_the_ringing(pi_master, model):
    t, e, ref = _errors(pi_master, model, "gauss-seidel", 1e-3, 4.0)
    after = (t < EVENT) | (t > EVENT + RINGING_STEPS * 1e-3)
    assert e["plant.Pe2"][after].max() <= 0.01 * STEP_SIZE
    assert e["plant.Pe2"][t > EVENT + RINGING_STEPS * 1e-3].max() <= 1e-4  # and ten times better than that
    # the ringing is the lagged algebraic loop: the first sample misses the whole algebraic jump of Pe2
    jump = ref["plant.Pe2"][np.searchsorted(t, EVENT)] - ref["plant.Pe2"][0]
    assert e["plant.Pe2"][np.searchsorted(t, EVENT)] == pytest.approx(abs(jump), rel=1e-3)
    assert e["plant.Pe2"].sum() * 1e-3 <= 1e-4  # time-integrated: 0.1 % of the step over one second


def test_error_falls_at_first_order_for_every_algorithm(pi_master):
    stop = 3.0
    for algorithm in ("jacobi", "gauss-seidel", "iterative"):
        l1 = []
        for h in (0.004, 0.002, 0.001):
            t, e, _ = _errors(pi_master, "linear", algorithm, h, stop)
            l1.append(e["plant.Pe2"].sum() * h)
        for coarse, fine in zip(l1, l1[1:]):
            assert 1.8 < coarse / fine < 2.2, (algorithm, l1)
