"""Performance indices against hand computations on closed-form responses sampled like a co-simulation (1 ms)."""
import json
import math

import numpy as np
import pytest
from scipy.integrate import quad
from scipy.optimize import brentq

from cosim.study import metrics
from cosim.master.errors import CosimError
from cosim.study.scenarios import get_case

H = 1e-3  # s, the co-simulation's macro step
T0 = 1.0  # s, disturbance instant
T_END = 16.0
A = 0.1  # pu, step size
TAU = 0.4  # s

# Tolerances, from the error of the metrics' rules on a grid of step H (the references are closed forms):
# TRAPEZOID: the trapezoid rule's relative error on an exponential of time constant TAU, (h/2TAU) coth(h/2TAU) - 1
#   = H^2 / (12 TAU^2) = 5.2e-7 (the same Euler-Maclaurin term for s e^(-s/TAU)); four times that.
TRAPEZOID = 2e-6
# CROSSING: a level crossing interpolated linearly between samples is off by <= H^2 |y''| / (8 |y'|), which is
#   H^2 / (8 TAU) = 3e-7 s for an exponential of TAU = 0.4 s (6e-8 s for TAU = 2 s).
CROSSING = 1e-6


@pytest.fixture(scope="module")
def t():
    return np.linspace(0.0, T_END, round(T_END / H) + 1)


def first_order(t, tau=TAU, a=A):
    s = np.clip(t - T0, 0.0, None)
    return a * (1.0 - np.exp(-s / tau))


ZETA, WN = 0.3, 5.0  # second-order: damping ratio, natural frequency (rad/s)
WD = WN * math.sqrt(1 - ZETA**2)


def second_order_error(s):
    """1 - y(s) of y'' + 2 zeta wn y' + wn^2 y = wn^2 (unit step at s = 0)."""
    return np.exp(-ZETA * WN * s) * (np.cos(WD * s) + ZETA / math.sqrt(1 - ZETA**2) * np.sin(WD * s))


def second_order(t, a=A):
    s = np.clip(t - T0, 0.0, None)
    return a * (1.0 - second_order_error(s))


# ---- first-order step response: closed forms -------------------------------------------------------------------


def test_iae_itae_first_order_closed_forms(t):
    e = metrics.pe2_error(t, first_order(t), T0, A)
    assert metrics.iae(t, e, T0) == pytest.approx(TAU * A, rel=TRAPEZOID)
    assert metrics.itae(t, e, T0) == pytest.approx(TAU**2 * A, rel=TRAPEZOID)


def test_integration_rule_is_the_trapezoid(t):
    # The trapezoid sum of a*exp(-s/tau) on a uniform grid is a geometric series: a*h/2*coth(h/(2 tau))
    # (the 15 s tail, exp(-37.5), is far below the tolerance). A Simpson or exact rule would differ by ~5e-7.
    e = metrics.pe2_error(t, first_order(t), T0, A)
    trapezoid_sum = A * H / 2 / math.tanh(H / (2 * TAU))
    # the sum of 15000 terms: rounding grows to ~1e-12 relative (pairwise summation less); 1e-11 still tells the
    # trapezoid (this value) from the exact integral (5e-7 away)
    assert metrics.iae(t, e, T0) == pytest.approx(trapezoid_sum, rel=1e-11)
    assert abs(metrics.iae(t, e, T0) - TAU * A) > 1e-8  # the rule's own error is visible, and small


def test_settling_time_first_order_is_tau_ln50(t):
    assert metrics.settling_time(t, first_order(t), T0, A, 0.02 * A) == pytest.approx(TAU * math.log(50), abs=CROSSING)


def test_first_order_has_no_overshoot(t):
    assert metrics.overshoot_pct(t, first_order(t), T0, A) == 0.0


def test_negative_step_is_mirror_image(t):
    y = -first_order(t)
    e = metrics.pe2_error(t, y, T0, -A)
    assert metrics.iae(t, e, T0) == pytest.approx(TAU * A, rel=TRAPEZOID)
    assert metrics.overshoot_pct(t, y, T0, -A) == 0.0
    assert metrics.overshoot_pct(t, -second_order(t), T0, -A) == pytest.approx(
        100 * math.exp(-ZETA * math.pi / math.sqrt(1 - ZETA**2)), abs=OVERSHOOT
    )


# ---- second-order underdamped response ---------------------------------------------------------------------------

# The peak is sampled: at most H/2 from the true one, so low by <= |y''| (H/2)^2 / 2 = WN^2 0.37 A H^2 / 8, which is
# 1.2e-4 % of A; the bound leaves a factor 8.
OVERSHOOT = 1e-3  # percentage points


def test_overshoot_second_order_closed_form(t):
    expected = 100 * math.exp(-ZETA * math.pi / math.sqrt(1 - ZETA**2))  # 37.23 %
    assert metrics.overshoot_pct(t, second_order(t), T0, A) == pytest.approx(expected, abs=OVERSHOOT)


def test_iae_itae_second_order_against_quadrature(t):
    # Independent reference: adaptive quadrature of the analytic |e| with breaks at its zero crossings.
    span = T_END - T0
    phase = math.atan2(ZETA / math.sqrt(1 - ZETA**2), 1.0)
    zeros = [(math.pi / 2 + phase + k * math.pi) / WD for k in range(40)]
    zeros = [z for z in zeros if z < span]
    iae_ref = A * quad(lambda s: abs(second_order_error(s)), 0, span, points=zeros, limit=400)[0]
    itae_ref = A * quad(lambda s: s * abs(second_order_error(s)), 0, span, points=zeros, limit=400)[0]
    e = metrics.pe2_error(t, second_order(t), T0, A)
    # quad is exact to ~1e-10 here; the metric's trapezoid rule errs by H^2/12 |f'| at each end and at each kink
    # of |e| (its zero crossings, |e'| <= WN A e^(-ZETA WN s)): ~H^2 WN / 12 per kink over an integral of ~0.1 A,
    # a few 1e-7 relative in all
    assert metrics.iae(t, e, T0) == pytest.approx(iae_ref, rel=1e-6)
    assert metrics.itae(t, e, T0) == pytest.approx(itae_ref, rel=1e-6)


def test_settling_time_second_order_against_root_finding(t):
    # Reference: the last crossing of |1 - y| = 2 % by bracketing on a 10 us grid and brentq on the analytic form.
    s = np.arange(0.0, 15.0, 1e-5)
    g = np.abs(second_order_error(s)) - 0.02
    k = np.flatnonzero(g > 0)[-1]
    expected = brentq(lambda x: abs(second_order_error(x)) - 0.02, s[k], s[k + 1], xtol=1e-12)
    assert 1.5 < expected < 4 / (ZETA * WN)  # a lobe crossing, well before the 4/(zeta wn) rule of thumb
    # the crossing interpolated between samples: H^2 |e''| / (8 |e'|) with |e''/e'| <= WN^2 / (ZETA WN) ~ 17 1/s at
    # a lobe, 2e-6 s; brentq's xtol 1e-12
    assert metrics.settling_time(t, second_order(t), T0, A, 0.02 * A) == pytest.approx(expected, abs=1e-5)


# ---- peaks, ITAE of dw, recovery -------------------------------------------------------------------------------


def test_itae_dw_and_peak(t):
    s = np.clip(t - T0, 0.0, None)
    dw = np.where(t >= T0, 2e-4 * np.exp(-s / TAU), 0.0)
    assert metrics.itae(t, dw, T0) == pytest.approx(2e-4 * TAU**2, rel=TRAPEZOID)
    assert metrics.peak_abs(-3 * dw) == pytest.approx(6e-4, rel=4 * np.finfo(float).eps)  # 3 * 2e-4, rounded
    assert math.isnan(metrics.peak_abs(np.array([0.0, np.nan])))


def test_recovery_of_an_exponential_is_its_settling_into_an_absolute_band(t):
    """The fault runs' recovery criterion (|dw| < 1e-4 pu after clearing) is settling_time to 0 with that band."""
    s = np.clip(t - T0, 0.0, None)
    dw = 1e-3 * np.exp(-s / 2.0)
    assert metrics.settling_time(t, dw, T0, 0.0, 1e-4) == pytest.approx(2.0 * math.log(10), abs=CROSSING)
    assert metrics.settling_time(t, dw, T0, 0.0, 1e-9) is None  # still above 1e-9 at the end of the record


def test_settling_inside_band_from_start_is_zero(t):
    assert metrics.settling_time(t, 1e-4 * np.sin(t), T0, 0.0, 0.002) == 0.0


# ---- stability ---------------------------------------------------------------------------------------------------


def oscillation(t, sigma, f=1.26, amp=1e-4):
    s = np.clip(t - T0, 0.0, None)
    return amp * np.exp(sigma * s) * np.sin(2 * np.pi * f * s)


def test_growing_oscillation_is_unstable(t):
    verdict = metrics.stability(t, {"dw": oscillation(t, +0.05)}, T0)
    assert not verdict.stable and "dw" in verdict.reason
    # windows of 3 s each: growth exp(0.05 * 3) = 1.16, within half a period's phase
    assert 1.10 < verdict.growth["dw"] < 1.25


def test_decaying_oscillation_is_stable(t):
    verdict = metrics.stability(t, {"dw": oscillation(t, -0.05)}, T0)
    assert verdict.stable
    assert 0.80 < verdict.growth["dw"] < 0.92


def test_slowly_growing_oscillation_is_unstable(t):
    assert not metrics.stability(t, {"dw": oscillation(t, +0.005, f=0.3)}, T0).stable  # x1.015 per 3 s window


def test_lightly_damped_oscillation_is_stable(t):
    assert metrics.stability(t, {"dw": oscillation(t, -0.005, f=0.3)}, T0).stable


def test_growing_real_mode_is_unstable_decaying_step_is_stable(t):
    s = np.clip(t - T0, 0.0, None)
    assert not metrics.stability(t, {"dVdc": 1e-6 * (np.exp(0.2 * s) - 1)}, T0).stable
    assert metrics.stability(t, {"dPe2": first_order(t) + oscillation(t, -0.3)}, T0).stable


def test_non_finite_is_unstable_and_settled_is_stable(t):
    y = oscillation(t, -0.05)
    y[-10] = np.inf
    assert not metrics.stability(t, {"dw": y}, T0).stable
    settled = metrics.stability(t, {"dw": oscillation(t, -3.0), "dVdc": np.zeros_like(t)}, T0)
    assert settled.stable and settled.growth == {"dw": None, "dVdc": None}


def test_slow_stable_mode_is_not_mistaken_for_growth(t):
    # The PI set at heavy loading has a mode at -0.056 +- 0.267j 1/s: a 23.5 s period, longer than the record.
    # Its tail windows can show a rising envelope; the identified modes show it decays.
    s = np.clip(t - T0, 0.0, None)
    y = 4e-4 * np.exp(-0.056 * s) * np.sin(0.267 * s + 1.8) * (t >= T0) + oscillation(t, -0.9)
    assert metrics.envelope_growth(t, y, T0) > 4  # the tail windows see the slow swing rising
    verdict = metrics.stability(t, {"dVdc": y}, T0)
    assert verdict.stable          # no new peak in the last window: a slow transient swinging back
    lam, _ = metrics.identified_modes(t, y, T0 + 1.0)
    # noise-free exponentials: the fit is exact up to sample rounding (1e-16) times its conditioning, which is worst
    # for this 0.6-period mode beside a 16x faster one (~1e8-1e10), so <= 1e-6; 1e-4 keeps a margin of 100
    assert lam[np.argmin(np.abs(lam - complex(-0.056, 0.267)))] == pytest.approx(complex(-0.056, 0.267), abs=1e-4)


def test_slow_drift_back_after_a_larger_first_excursion_is_stable(t):
    # The mu set's DC voltage after the Pe2 step: a fast dip, then a 29 s recovery whose tail looks flat.
    s = np.clip(t - T0, 0.0, None)
    y = -0.01 * (1 - np.exp(-2.0 * s)) * np.exp(-0.034 * s) * (t >= T0) + 3e-4 * s * np.exp(-0.3 * s)
    assert metrics.stability(t, {"dVdc": y}, T0).stable


def test_slow_growing_mode_is_unstable(t):
    # The printed Kvdc alone at heavy loading: +0.0187 +- 5.69j 1/s, under a decaying transient.
    s = np.clip(t - T0, 0.0, None)
    y = 1e-4 * np.exp(0.0187 * s) * np.sin(5.69 * s) + 5e-4 * np.exp(-0.5 * s)
    verdict = metrics.stability(t, {"dw": y}, T0)
    assert not verdict.stable and "growing mode" in verdict.reason
    # the same exact-data fit (well conditioned: 13 periods in the record): the bounds are 2e-5 and 6e-4 1/s
    assert verdict.growing_modes[0].real == pytest.approx(0.0187, rel=1e-3)
    assert abs(verdict.growing_modes[0].imag) == pytest.approx(5.69, rel=1e-4)


def test_identified_modes_of_a_known_sum(t):
    s = np.clip(t - T0 - 0.5, 0.0, None)
    signals = {"a": 0.3 + 0.1 * np.exp(-0.2 * s) - 0.05 * np.exp(-0.8 * s) * np.cos(3.0 * s),
               "b": 2e-3 * np.exp(-0.2 * s) + 1e-3 * np.exp(-0.8 * s) * np.sin(3.0 * s)}
    for name, y in signals.items():
        lam, amplitude = metrics.identified_modes(t, y, T0 + 0.5)
        big = sorted(lam[amplitude > 1e-9], key=lambda x: (x.real, x.imag))
        # exact data, modes 0.2-0.8 1/s apart with 14.5 s of record: fit error ~ rounding x cond ~ 1e-8
        np.testing.assert_allclose(big, [complex(-0.8, -3.0), complex(-0.8, 3.0), complex(-0.2, 0.0)], atol=1e-6)
        # the modes' parts at the end of the record (t = 16 s, s = 14.5 s): |0.1 e^(-0.2 s)| for the real one
        real = amplitude[np.argmin(np.abs(lam - complex(-0.2, 0)))]
        # the amplitude at s = 14.5 s errs by 14.5 s x the rate's error: 1.5e-7 relative for the ~1e-8 fit error
        # above; rel=1e-5 allows rate errors up to 7e-7 1/s
        assert real == pytest.approx((0.1 if name == "a" else 2e-3) * math.exp(-0.2 * 14.5), rel=1e-5)
    assert metrics.identified_modes(t[:50], t[:50], 0.0) is None


def test_growth_of_a_short_record_is_judged_by_the_envelope():
    t = np.linspace(0.0, 1.0, 60)
    verdict = metrics.stability(t, {"dw": np.exp(3 * t) * np.sin(40 * t)}, 0.1)
    assert not verdict.stable and "too short" in verdict.reason


# ---- summarize -------------------------------------------------------------------------------------------------


def test_summarize_pe2_step(t):
    case = get_case("pe2-step@nominal")
    assert (case.event_time, case.pe2_ref_step) == (T0, A)
    signals = {"plant.dPe2": first_order(t), "plant.dVdc": -0.5 * oscillation(t, -0.4), "plant.dw": oscillation(t, -0.4)}
    summary = metrics.summarize(t, signals, case)
    assert tuple(summary) == metrics.SUMMARY_KEYS
    assert summary["IAE_Pe2"] == pytest.approx(TAU * A, rel=TRAPEZOID)
    assert summary["ITAE_Pe2"] == pytest.approx(TAU**2 * A, rel=TRAPEZOID)
    assert summary["settling_time_Pe2_s"] == pytest.approx(TAU * math.log(50), abs=CROSSING)
    assert summary["overshoot_Pe2_pct"] == 0.0
    assert summary["max_abs_dw"] == np.max(np.abs(oscillation(t, -0.4)))     # the same samples' maximum
    assert summary["max_abs_dVdc"] == summary["max_abs_dw"] / 2             # -0.5 x: exact in binary
    assert summary["stable"] is True
    json.dumps(summary, allow_nan=False)
    assert metrics.summarize(t, {k.split(".")[1]: v for k, v in signals.items()}, "pe2-step") == summary


def test_summarize_disturbance_uses_the_deviation(t):
    case = get_case("pm-step@heavy")
    assert case.pe2_ref_step == 0.0 and case.settling_band == pytest.approx(0.002, rel=4 * np.finfo(float).eps)
    s = np.clip(t - T0, 0.0, None)
    bump = 0.05 * s / TAU * np.exp(-s / TAU)  # returns to 0: integral TAU*0.05, ITAE 2*TAU^2*0.05
    signals = {"dPe2": bump, "dVdc": np.zeros_like(t), "dw": oscillation(t, -0.4)}
    summary = metrics.summarize(t, signals, case)
    assert summary["IAE_Pe2"] == pytest.approx(0.05 * TAU, rel=TRAPEZOID)
    assert summary["ITAE_Pe2"] == pytest.approx(2 * 0.05 * TAU**2, rel=TRAPEZOID)
    assert summary["overshoot_Pe2_pct"] is None
    # 0.05 x e^-x = 0.002 on the falling side: x = 5.77 (solved below), settling = tau x
    x = brentq(lambda x: 0.05 * x * math.exp(-x) - 0.002, 2.0, 20.0)
    assert summary["settling_time_Pe2_s"] == pytest.approx(TAU * x, abs=CROSSING)  # |y''/y'| ~ 1/TAU there too
    # without integral action on Pe2 the deviation stays: never settles to the reference
    signals["dPe2"] = 0.03 * (1 - np.exp(-s / TAU))
    assert metrics.summarize(t, signals, case)["settling_time_Pe2_s"] is None


def test_summarize_diverged_run_is_json_safe(t):
    dw = oscillation(t, +2.0)
    dw[t > 12] = np.nan
    summary = metrics.summarize(t, {"dPe2": first_order(t), "dVdc": dw, "dw": dw}, "pe2-step")
    assert summary["stable"] is False
    assert summary["max_abs_dw"] is None and summary["ITAE_dw"] is None
    json.dumps(summary, allow_nan=False)


def test_summarize_reports_user_errors(t):
    with pytest.raises(CosimError, match="plant.dVdc"):
        metrics.summarize(t, {"dPe2": t, "dw": t}, "pe2-step")
    with pytest.raises(CosimError, match="one length"):
        metrics.summarize(t, {"dPe2": t[:-1], "dVdc": t, "dw": t}, "pe2-step")
    with pytest.raises(CosimError, match="before the disturbance"):
        metrics.iae(t[:500], t[:500], T0)


def test_compare_against_reference(t):
    fine = np.linspace(0, T_END, 4 * (len(t) - 1) + 1)
    ref = {"dPe2": first_order(fine), "dVdc": np.sin(fine), "dw": oscillation(fine, -0.4)}
    run = {"dPe2": first_order(t) + 1e-5, "dVdc": np.sin(t), "dw": oscillation(t, -0.4)}
    acc = metrics.compare(t, run, fine, ref)
    # a constant 1e-5 offset on the reference's own sample points: exact up to rounding of 0.1 + 1e-5 (1e-17)
    assert acc["dPe2"]["max_abs_error"] == pytest.approx(1e-5, rel=1e-6)
    # relative to the reference's peak 0.1 (1 - e^-37.5): 1e-4 to rounding; rel=1e-3 is the peak's definition slack
    assert acc["dPe2"]["relative"] == pytest.approx(1e-4, rel=1e-3)
    assert acc["dVdc"]["max_abs_error"] < 1e-12  # sin at the same times: identical samples, rounding only


def test_summary_document_is_the_interface_json(t):
    case = get_case("fault-15ms@nominal")
    s = np.clip(t - T0, 0.0, None)
    entry = metrics.summarize(t, {"dPe2": 0 * t, "dVdc": 0 * t, "dw": 1e-3 * np.exp(-s) * np.sin(8 * s)}, case)
    doc = metrics.summary_document(case, {"pi": entry, "mu": dict(entry, ITAE_dw=math.nan)}, "gauss-seidel", 1e-3)
    assert doc["scenario"] == "fault" and doc["load"] == "nominal" and doc["case"] == "fault-15ms@nominal"
    assert doc["algorithm"] == "gauss-seidel" and doc["step"] == 1e-3
    assert doc["pi"] == entry and doc["mu"]["ITAE_dw"] is None
    assert json.loads(json.dumps(doc, allow_nan=False)) == doc
    with pytest.raises(CosimError, match="collides"):
        metrics.summary_document(case, {"load": entry}, "jacobi", 1e-3)
    with pytest.raises(CosimError, match="lacks stable"):
        metrics.summary_document(case, {"pi": {k: 0.0 for k in metrics.SUMMARY_KEYS[:-1]}}, "jacobi", 1e-3)
