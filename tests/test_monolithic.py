"""The monolithic reference: stability, tracking, sign conventions and the published-Kpe2 finding."""
from __future__ import annotations

import dataclasses
import itertools

import numpy as np
import pytest

from controllers.definitions import controller_set
from cosim.master.errors import CosimError
from cosim.study.monolithic import closed_loop_eigenvalues, is_stable, simulate
from plant.linear import electromechanical_mode

LOADS = {"nominal": 0, "heavy": 1, "very-heavy": 2}


def pe2_step(size=0.1, load=0, t=1.0):
    return {"plant.load": load, "kpe2.ref_step_time": t, "kpe2.ref_step_size": size}


@pytest.mark.parametrize("load", LOADS.values())
def test_pi_set_stable_with_spec_signs_and_tracks(load):
    s = controller_set("pi")
    assert is_stable(closed_loop_eigenvalues(s, {"plant.load": load}))
    run = simulate(s, pe2_step(0.1, load), stop=6.0, step=1e-3, model="linear")
    i5 = np.searchsorted(run.time, 6.0 - 1e-9)
    assert run.signals["plant.dPe2"][i5] >= 0.07          # 70 % of the step within 5 s of it


def test_pi_set_only_the_spec_signs_are_stable_at_every_loading():
    base = controller_set("pi")
    verdicts = {}
    for signs in itertools.product((1, -1), repeat=3):
        flipped = {k: dataclasses.replace(c, realisation=c.realisation if sg > 0 else -c.realisation)
                   for (k, c), sg in zip(base.items(), signs)}
        verdicts[signs] = all(is_stable(closed_loop_eigenvalues(flipped, {"plant.load": ld})) for ld in LOADS.values())
    assert verdicts == {signs: signs == (1, 1, 1) for signs in verdicts}


@pytest.mark.parametrize("load", LOADS.values())
def test_damping_controller_alone_gives_zeta_half(load):
    from cosim.study.monolithic import _controllers, closed_loop_matrices, plant_setup

    slots = {"damping": controller_set("pi")["damping"]}
    p, op, _ = plant_setup({"plant.load": load})
    Acl, *_ = closed_loop_matrices(p, op, _controllers(slots, {}))
    assert is_stable(np.linalg.eigvals(Acl))
    assert 0.45 < electromechanical_mode(Acl)["damping_ratio"] < 0.55


def test_published_set_is_stable_but_its_kpe2_cannot_track():
    """Finding of the paper (spec §6): the printed Kpe2 is ~1e4 too weak; Pe2 moves < 0.001 pu in 15 s."""
    s = controller_set("published")
    for load in LOADS.values():
        assert is_stable(closed_loop_eigenvalues(s, {"plant.load": load}))
    run = simulate(s, pe2_step(0.1), stop=16.0, step=1e-3, model="linear")
    after = run.time >= 1.0
    assert np.max(np.abs(run.signals["plant.dPe2"][after])) < 1e-3  # spec §6's finding: < 0.001 pu in 15 s
    # and it is the controller, not the plant: the PI set moves Pe2 by the full step
    pi = simulate(controller_set("pi"), pe2_step(0.1), stop=16.0, step=1e-3, model="linear")
    # integral action: at 15 s the slowest mode (-0.064 1/s at nominal) leaves < 0.4 of its 7.7 % overshoot
    assert pi.signals["plant.dPe2"][-1] == pytest.approx(0.1, abs=0.01)


def test_linear_and_nonlinear_references_agree_for_small_step():
    s = controller_set("pi")
    lin = simulate(s, pe2_step(0.01), stop=6.0, step=1e-3, model="linear")
    nl = simulate(s, pe2_step(0.01), stop=6.0, step=1e-3, model="nonlinear")
    for name in ("plant.dPe2", "plant.dVdc", "plant.dw"):
        # second-order in the step: a 0.01 pu step moves delta by ~1e-2 rad, so the nonlinear terms are ~1e-2 of
        # the linear ones at the peak's worst; both Radau at rtol 1e-10
        peak = np.max(np.abs(lin.signals[name]))
        assert np.max(np.abs(nl.signals[name] - lin.signals[name])) < 0.01 * peak, name


def test_nonlinear_reference_at_rest_stays_at_the_operating_point():
    run = simulate(controller_set("pi"), {"plant.load": 1}, stop=2.0, step=1e-2, model="nonlinear")
    # at rest: Radau at rtol 1e-10 on the operating point, whose residual is ~1e-15 (xtol 1e-13 as a bound); the
    # Pe2 output's absolute level ~1 pu makes 1e-10 relative its noise floor, dw's level is 0
    assert np.max(np.abs(run.signals["plant.dPe2"])) < 1e-9 and np.max(np.abs(run.signals["plant.dw"])) < 1e-12


def test_fault_recovers_on_the_nonlinear_reference():
    params = {"plant.load": 0, "plant.fault_start": 1.0, "plant.fault_duration": 0.01}
    run = simulate(controller_set("pi"), params, stop=6.0, step=1e-3, model="nonlinear")
    dw = run.signals["plant.dw"]
    # the fault does disturb the machine: with Pe = 0 and D = 0 during it, dw gains exactly Pm t / M = 1e-3 pu by
    # the clearing (the reference's rtol 1e-10 as the bound; "> 1e-3" held only by a rounding of the last digit)
    assert np.max(np.abs(dw)) == pytest.approx(0.8 * 0.01 / 8.0, rel=1e-9)
    assert np.max(np.abs(dw[run.time > 5.0])) < np.max(np.abs(dw)) / 10


@pytest.mark.parametrize("kwargs, match", [
    (dict(stop=1.0, step=0.3), "not a whole number of steps"),
    (dict(stop=1.0, step=0.01, model="lumped"), "plant model 'lumped'"),
])
def test_bad_run_arguments(kwargs, match):
    with pytest.raises(CosimError, match=match):
        simulate(controller_set("pi"), {}, **kwargs)


def test_fault_on_linear_plant_is_refused():
    with pytest.raises(CosimError, match="nonlinear plant"):
        simulate(controller_set("pi"), {"plant.fault_duration": 0.01}, stop=1.0, step=0.01, model="linear")


@pytest.mark.parametrize("set_name", ["mu", "pi", "published"])
def test_nonlinear_records_all_at_once_equal_the_scalar_loop(set_name):
    """The 1 ms records are evaluated for all samples at once (NumPy); each sample equals the scalar
    ``inputs``/``outputs`` of the right-hand side, the algebraic loop through kpe2 included, to rounding."""
    from cosim.study.monolithic import _NonlinearLoop, _controllers, plant_setup

    params = {**pe2_step(0.1, 1, t=0.05), "damping.ref_step_time": 0.0, "plant.fault_start": 0.1,
              "plant.fault_duration": 0.02}
    p, op, sc = plant_setup(params)
    loop = _NonlinearLoop(p, op, sc, _controllers(controller_set(set_name), params))
    rng = np.random.default_rng(5)
    time = np.linspace(0.0, 0.2, 201)
    X = np.zeros((len(time), loop.N))
    X[:, :5] = np.asarray(op.x0) * (1 + 0.05 * rng.standard_normal((len(time), 5)))
    X[:, 5:] = 0.1 * rng.standard_normal((len(time), loop.N - 5))
    faulted = np.array([sc.faulted(t) for t in time])
    assert faulted.any() and not faulted.all()
    y, u = loop.inputs_array(time, X.T, faulted)
    out = loop.model.outputs_array(X.T[:5], u, faulted)
    for i, t in enumerate(time):
        y_i, u_i = loop.inputs(t, X[i], faulted[i])
        out_i = loop.model.outputs(tuple(X[i, :5]), u_i, faulted[i])
        for s in loop.active:
            assert y[s][i] == pytest.approx(y_i[s], rel=1e-12, abs=1e-14), (s, t)
        for name in out_i._fields:
            assert getattr(out, name)[i] == pytest.approx(getattr(out_i, name), rel=1e-12, abs=1e-14), (name, t)
