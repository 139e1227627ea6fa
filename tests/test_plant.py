"""The plant library against the paper's printed values, a direct nodal solve, numerical Jacobians and solve_ivp."""
from __future__ import annotations

import json
import math
import subprocess
import sys

import control as ct
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from plant import (LOADINGS, LinearPlantModel, PlantModel, PlantParams, PlantStepper, Scenario, UserInputError,
                   electromechanical_mode, linearise, operating_point)
from plant.network import NetworkCoefficients, solve_network, solve_network_nodal
from plant.model import source_phasors

DEFAULT = PlantParams()
CONVENTIONS = {
    "default": DEFAULT,
    "drop": PlantParams(series="drop"),
    # Wang's single line carries all the power through the UPFC: with Vb held at its nominal value (A9 default)
    # the heavy loadings have no steady state (test below), so this convention floats Vb instead.
    "single-line": PlantParams(topology="single", off_nominal="fix-mE"),
    "bus-e": PlantParams(topology="bus-e"),
    "rotor-angles": PlantParams(angle_reference="rotor"),
    "sending-end": PlantParams(pe2_location="sending"),
}
# the damping controller of the paper (Fig. 6), spec §6
KD = ct.tf([536.0145, 536.0145 * 3.656, 0.0], np.polymul([1, 0.1], [1, 4.5]))


def test_nominal_point_reproduces_printed_values():
    op = operating_point(DEFAULT, load="nominal")
    assert round(op.Vtd, 3) == 0.396 and round(op.Vtq, 3) == 0.953
    assert round(op.Id, 4) == 0.4317 and round(op.Iq, 4) == 0.6601
    assert abs(math.degrees(op.delta) - 51.61) < 0.25
    assert abs(math.degrees(op.deltaE) - 26.9) < 0.3
    assert op.residual < 1e-10  # plant.operating_point.RESIDUAL_TOL, the solver's own acceptance bound
    # the steady state is a steady state of the nonlinear model too
    model = PlantModel(DEFAULT, op)
    # (the root is found to xtol 1e-13 on O(1) unknowns; the derivatives' largest slope is omega0 = 377 1/s on
    # delta's equation, so |f| <= ~377 * 1e-13 = 4e-11)
    assert max(abs(v) for v in model.derivatives(op.x0, op.u0, op.Pm)) < 1e-10
    out = model.outputs(op.x0, op.u0)
    # Pe, Qe and Vt are imposed by the solve: O(1) sensitivities times xtol 1e-13, plus rounding
    assert out.Pe == pytest.approx(0.80, abs=1e-12) and out.Qe == pytest.approx(0.15, abs=1e-12)
    assert out.Vt == pytest.approx(1.032, abs=1e-12)
    # A5: the printed point needs Vb of about 1.09, not 1
    assert 1.08 < op.Vb < 1.10


@pytest.mark.parametrize("load", list(LOADINGS))
def test_every_loading_is_a_steady_state(load):
    op = operating_point(DEFAULT, load=load)
    model = PlantModel(DEFAULT, op)
    assert max(abs(v) for v in model.derivatives(op.x0, op.u0, op.Pm)) < 1e-10  # as above: 377 1/s x xtol 1e-13
    # A9: Vb, mB, deltaB stay at their nominal values
    nominal = operating_point(DEFAULT, load="nominal")
    assert (op.Vb, op.mB, op.deltaB) == (nominal.Vb, nominal.mB, nominal.deltaB)


@pytest.mark.parametrize("name", list(CONVENTIONS))
def test_reduced_network_equals_nodal_solve(name):
    p = CONVENTIONS[name]
    c = NetworkCoefficients(p)
    rng = np.random.default_rng(7)
    for _ in range(20):
        delta, Eqp, Vdc, mE, dE, mB, dB = rng.uniform([0, 0.8, 1.8, 0.5, -1, 0, -2], [1.5, 1.3, 2.2, 1.2, 1, .3, 2])
        src = source_phasors(p, 1.09, delta, Vdc, mE, dE, mB, dB)
        a = solve_network(p, c, Eqp, *src)
        b = solve_network_nodal(p, Eqp, *src)
        for qa, qb in zip(a, b):
            # two solves of a well-conditioned 2-4 unknown network (reactances 0.1-1 pu: cond < 1e2) on O(1)
            # phasors: a few hundred eps apart
            assert abs(qa - qb) < 1e-12


def test_inlined_rhs_equals_the_network_solve():
    """PlantModel.derivatives inlines the network solve for speed; it must equal the plain composition."""
    op = operating_point(DEFAULT)
    model = PlantModel(DEFAULT, op)
    rng = np.random.default_rng(3)
    for faulted in (False, True):
        for _ in range(10):
            x = tuple(np.array(op.x0) + rng.normal(0, 0.05, 5))
            u = tuple(np.array(op.u0) + rng.normal(0, 0.05, 4))
            out = model.outputs(x, u, faulted)
            ref = ((DEFAULT.omega0 * x[1]), (op.Pm + 0.1 - out.Pe) / DEFAULT.M, (x[3] - out.Eq) / DEFAULT.Tdo,
                   (-x[3] + DEFAULT.KA * (op.Vref - out.Vt)) / DEFAULT.TA,
                   DEFAULT.dc_scale * model.dc_power(x, u, faulted) / (DEFAULT.Cdc * x[4]))
            # the same arithmetic in another order: a few eps of the largest term (omega0 * dw ~ 20)
            assert np.allclose(model.derivatives(x, u, op.Pm + 0.1, faulted), ref, rtol=1e-13, atol=1e-13)


def _numerical_jacobians(p, op, h=1e-6):
    model = PlantModel(p, op)
    x0, u0 = np.array(op.x0), np.array(op.u0)
    f = lambda x, u: np.array(model.derivatives(tuple(x), tuple(u), op.Pm))  # noqa: E731
    g = lambda x, u: np.array([model.outputs(tuple(x), tuple(u)).Pe2, x[4]])  # noqa: E731
    cd = lambda fun, z0, k: (fun(z0 + h * np.eye(len(z0))[k]) - fun(z0 - h * np.eye(len(z0))[k])) / (2 * h)  # noqa
    A = np.column_stack([cd(lambda x: f(x, u0), x0, k) for k in range(5)])
    B = np.column_stack([cd(lambda u: f(x0, u), u0, k) for k in range(4)])
    C = np.column_stack([cd(lambda x: g(x, u0), x0, k) for k in range(5)])
    D = np.column_stack([cd(lambda u: g(x0, u), u0, k) for k in range(4)])
    return A, B, C, D


@pytest.mark.parametrize("load", list(LOADINGS))
@pytest.mark.parametrize("name", ["default", "drop", "single-line", "bus-e"])
def test_closed_form_linearisation_equals_central_differences(name, load):
    p = CONVENTIONS[name]
    op = operating_point(p, load=load)
    lin = linearise(p, op)
    # central differences at h = 1e-6: truncation h^2 |f(3)| / 6 ~ 1e-12; rounding eps |f terms| / h, with terms
    # up to omega0 * 1 = 377, ~1e-7: the bound is the rounding's, with a margin of 10
    for closed, numeric in zip((lin.A, lin.B, lin.C, lin.D), _numerical_jacobians(p, op)):
        assert np.max(np.abs(closed - numeric)) < 1e-6


def test_k_constants_enter_the_state_matrix_as_in_seed_eq_14():
    op = operating_point(DEFAULT)
    lin = linearise(DEFAULT, op)
    K, p = lin.K, DEFAULT
    tight = dict(rel=4 * np.finfo(float).eps)  # the same constants, at most one division apart
    assert lin.A[1, 0] == pytest.approx(-K["K1"] / p.M, **tight)
    assert lin.A[2, 2] == pytest.approx(-K["K3"] / p.Tdo, **tight)
    assert lin.A[4, 4] == pytest.approx(-K["K9"], **tight) and lin.B[4, 1] == pytest.approx(K["Kcde"], **tight)
    assert K["Kpb"] < 0 and K["Kcde"] < 0                     # the signs spec §6 relies on
    assert lin.D[0, 2] == pytest.approx(-0.76, abs=0.005)     # dPe2/dmB, spec §6: half a unit of its 2nd digit


def test_small_pm_step_nonlinear_matches_linear():
    """0.001 pu Pm step: solve_ivp on the nonlinear model vs the linear model, over 3 s."""
    op = operating_point(DEFAULT)
    model = PlantModel(DEFAULT, op)
    lin = linearise(DEFAULT, op)
    dP = 0.001
    t = np.linspace(0, 3, 601)
    nl = solve_ivp(lambda _t, x: model.derivatives(tuple(x), op.u0, op.Pm + dP), (0, 3), op.x0, t_eval=t,
                   method="DOP853", rtol=1e-12, atol=1e-13)
    sys_ = ct.ss(lin.A, lin.E[:, None], np.vstack([[1, 0, 0, 0, 0], lin.C[0]]), 0)
    lr = ct.forced_response(sys_, t, dP * np.ones_like(t))
    d_delta_nl = nl.y[0] - op.delta
    d_pe2_nl = np.array([model.outputs(tuple(x), op.u0).Pe2 for x in nl.y.T]) - op.Pe2
    for nonlinear, linear in ((d_delta_nl, lr.outputs[0]), (d_pe2_nl, lr.outputs[1])):
        # the linearisation's error is second order: relative ~ the excursion (|d delta| ~ 1e-3 rad for 1e-3 pu)
        # times O(1) curvature of sin/cos terms; both solvers are at rtol <= 1e-10 here. 5e-3 = five times that
        peak = np.max(np.abs(linear))
        assert np.max(np.abs(nonlinear - linear)) < 0.005 * peak


@pytest.mark.parametrize("load", list(LOADINGS))
def test_open_loop_electromechanical_mode(load):
    mode = linearise(DEFAULT, operating_point(DEFAULT, load=load)).electromechanical_mode()
    assert 1.2 < mode["frequency_hz"] < 1.35
    assert 0 < mode["damping_ratio"] < 0.01


def _close_damping(lin, sign):
    """ΔmB = sign·Kd(s)·Δω around the linear plant; returns the closed-loop A."""
    G = ct.ss(lin.A, lin.B[:, [2]], np.array([[0, 1.0, 0, 0, 0]]), 0)
    return ct.feedback(G, sign * ct.ss(KD), sign=+1).A


@pytest.mark.parametrize("load", list(LOADINGS))
def test_damping_controller_gives_design_damping_and_wrong_sign_is_unstable(load):
    lin = linearise(DEFAULT, operating_point(DEFAULT, load=load))
    A_cl = _close_damping(lin, -1.0)            # spec §6: ΔmB = -Kd(s)·Δω
    assert np.max(np.linalg.eigvals(A_cl).real) < 0
    assert 0.45 < electromechanical_mode(A_cl)["damping_ratio"] < 0.55
    A_wrong = _close_damping(lin, +1.0)
    assert np.max(np.linalg.eigvals(A_wrong).real) > 3.0   # an eigenvalue near +3.8


def test_linear_plant_model_matches_linearisation():
    op = operating_point(DEFAULT)
    lm = LinearPlantModel(DEFAULT, op)
    lin = lm.lin
    dx = np.array([0.01, 1e-3, -0.02, 0.05, 0.01])
    du = np.array([0.01, -0.02, 0.03, 0.01])
    f = lm.derivatives(tuple(op.x0 + dx), tuple(op.u0 + du), op.Pm + 0.01)
    # the same matrix products, in another order: rounding of terms <= 377 * 0.01 (1e-15 absolute x a few)
    assert np.allclose(f, lin.A @ dx + lin.B @ du + lin.E * 0.01, rtol=1e-13, atol=1e-15)
    out = lm.outputs(tuple(op.x0 + dx), tuple(op.u0 + du))
    assert out.Pe2 == pytest.approx(op.Pe2 + lin.C[0] @ dx + lin.D[0] @ du, abs=1e-14)  # O(1) terms: ~10 eps
    with pytest.raises(UserInputError, match="no fault model"):
        lm.derivatives(op.x0, op.u0, op.Pm, faulted=True)


def test_rk4_stepper_against_solve_ivp_through_pm_step_and_fault():
    op = operating_point(DEFAULT)
    model = PlantModel(DEFAULT, op)
    sc = Scenario(pm_step_time=0.1005, pm_step_size=0.05, fault_start=0.2003, fault_duration=0.012)
    stepper = PlantStepper(model, sc, substeps=1)
    h, T = 1e-3, 1.0
    xs = [stepper.advance(h, op.u0) for _ in range(round(T / h))]
    pieces = [0.0, 0.1005, 0.2003, 0.2123, T]
    x = np.array(op.x0)
    for a, b in zip(pieces[:-1], pieces[1:]):
        mid = 0.5 * (a + b)
        sol = solve_ivp(lambda _t, y: model.derivatives(tuple(y), op.u0, sc.Pm(mid, op.Pm), sc.faulted(mid)),
                        (a, b), x, method="DOP853", rtol=1e-12, atol=1e-12)
        x = sol.y[:, -1]
    # RK4 at h = 1 ms, pieces split at the events: global error ~ T |lam|^5 h^4 / 120 relative to the state's
    # scale, with the fastest plant rate |lam| = 19.3 1/s: ~3e-8 (the faulted piece is 12 ms long); DOP853 at
    # rtol 1e-12. rtol 1e-6 / atol 1e-9 leave a factor 30 for the faulted dynamics' faster transient
    assert np.allclose(xs[-1], x, rtol=1e-6, atol=1e-9)


def test_stepper_state_round_trip_is_bit_identical():
    op = operating_point(DEFAULT)
    stepper = PlantStepper(PlantModel(DEFAULT, op), Scenario(pm_step_size=0.1, pm_step_time=0.01), substeps=2)
    for _ in range(5):
        stepper.advance(0.004, op.u0)
    saved = stepper.get_state()
    first = [stepper.advance(0.004, op.u0) for _ in range(5)]
    stepper.set_state(saved)
    assert [stepper.advance(0.004, op.u0) for _ in range(5)] == first


@pytest.mark.parametrize("bad, match", [
    (dict(x_tl=-1.0), "x_tl=-1.0"), (dict(x_E=0.0), "x_E=0.0"), (dict(topology="ring"), "topology='ring'"),
    (dict(xq=float("nan")), "xq=nan"),
])
def test_bad_parameters_are_named(bad, match):
    with pytest.raises(UserInputError, match=match):
        PlantParams(**bad)


def test_single_line_with_fixed_vb_cannot_carry_the_heavy_loading():
    with pytest.raises(UserInputError, match="no steady state"):
        operating_point(PlantParams(topology="single"), load="heavy")


def test_loading_without_steady_state_is_a_user_error():
    with pytest.raises(UserInputError, match=r"P=3\.0.*no steady state"):
        operating_point(DEFAULT, P=3.0)


def _cli(*args):
    return subprocess.run([sys.executable, "-m", "cosim.cli", "plant", *args], capture_output=True, text=True)


@pytest.mark.parametrize("args, match", [
    (("--P", "3"), "P=3.0"), (("--x-tl", "-0.5"), "x_tl=-0.5"), (("--load", "medium"), "unknown loading 'medium'"),
])
def test_cli_bad_input_is_one_line(args, match):
    r = _cli(*args)
    assert r.returncode != 0
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and match in lines[0] and "Traceback" not in r.stderr


def test_cli_json_has_exactly_the_interface_keys():
    r = _cli("--json", "--load", "heavy")
    assert r.returncode == 0, r.stderr
    d = json.loads(r.stdout)
    assert set(d) == {"operating_point", "K", "A", "B", "C", "D", "eigenvalues", "electromechanical_mode"}
    assert set(d["operating_point"]) == {"delta_deg", "Id", "Iq", "Vtd", "Vtq", "Eqp", "Efd", "Vb", "mE",
                                         "deltaE_deg", "mB", "deltaB_deg", "Pe2", "Vdc"}
    assert set(d["K"]) == ({f"K{i}" for i in range(1, 10)} | {"Kpd", "Kpe", "Kpde", "Kpb", "Kpdb", "Kqd", "Kqe",
                           "Kqde", "Kqb", "Kqdb", "Kvd", "Kve", "Kvde", "Kvb", "Kvdb", "Kce", "Kcde", "Kcb", "Kcdb"})
    assert np.array(d["A"]).shape == (5, 5) and np.array(d["B"]).shape == (5, 4)
    assert set(d["C"]) == set(d["D"]) == {"Pe2", "Vdc"}
    assert set(d["electromechanical_mode"]) == {"frequency_hz", "damping_ratio"}
    assert len(d["eigenvalues"]) == 5


@pytest.mark.parametrize("far", [{"P": 1e308}, {"Vt": 1e-9}, {"P": 3.0, "Q": 0.2}])
def test_no_steady_state_names_where_the_branch_really_ends(far):
    """F16: the message named the first loading that failed as the branch's end (P=1e307 for P=1e308; for
    Vt=1e-9 a P, Q equal to the requested ones). The error carries the last loading solved, which has a steady
    state, and the next one on the way, which has none."""
    with pytest.raises(UserInputError) as info:
        operating_point(PlantParams(), load="nominal", **far)
    err = info.value
    assert len(str(err).splitlines()) == 1
    solved = operating_point(PlantParams(), P=err.last_solved.P, Q=err.last_solved.Q, Vt=err.last_solved.Vt)
    assert solved.loading == err.last_solved != err.loading
    with pytest.raises(UserInputError):
        operating_point(PlantParams(), P=err.first_failed.P, Q=err.first_failed.Q, Vt=err.first_failed.Vt)
