"""The verified K-step, the guard and the D-scale fits."""
import time

import numpy as np
import pytest

from controllers.mu import textbook as tb
from controllers.mu.dfit import fit_magnitude, response_magnitude, scaling_systems
from controllers.mu.errors import GuardTimeout, RankDeficientError
from controllers.mu.guard import guarded
from controllers.mu.kstep import check_assumptions, hinf_synthesis, loop_shift
from controllers.mu.lti import Lti, freqresp, lft_lower, static, tf, zpk
from controllers.mu.norms import hinf_norm


def test_guard_abandons_a_call_that_overruns_and_recovers():
    guarded("sleep", 0.0, timeout=5.0)   # the worker is up (its first call allows 10 s more for its imports)
    t = time.perf_counter()
    with pytest.raises(GuardTimeout):
        guarded("sleep", 30.0, timeout=0.5)
    assert time.perf_counter() - t < 5.0
    assert guarded("sleep", 0.0, timeout=5.0) == 0.0      # a fresh worker serves the next call


def test_rank_deficient_d12_raises_a_clear_error_instead_of_hanging():
    P = tb.generalized_plant()
    D = P.D.copy()
    D[:4, 4:] = 0.0                                     # no direct path from u to z (wI(∞) removed)
    bad = Lti(P.A, P.B, P.C, D)
    t = time.perf_counter()
    with pytest.raises(RankDeficientError, match="D12"):
        hinf_synthesis(bad, tb.NMEAS, tb.NCON)
    assert time.perf_counter() - t < 2.0


def test_rank_deficient_d21_and_axis_zero_are_refused():
    P = tb.generalized_plant()
    D = P.D.copy()
    D[4:, :4] = 0.0
    with pytest.raises(RankDeficientError, match="D21"):
        check_assumptions(Lti(P.A, P.B, P.C, D), tb.NMEAS, tb.NCON)
    # a performance weight with its pole exactly at s = 0 puts an invariant zero on the jω axis
    A = P.A.copy()
    idx = np.where(np.isclose(np.diag(A), -1e-6))[0]
    assert idx.size == 2
    A[idx, idx] = 0.0
    with pytest.raises(RankDeficientError, match="axis"):
        check_assumptions(Lti(A, P.B, P.C, P.D), tb.NMEAS, tb.NCON)


def test_tiny_d12_is_treated_as_rank_deficient():
    P = tb.generalized_plant()
    D = P.D.copy()
    D[:4, 4:] *= 1e-9
    with pytest.raises(RankDeficientError):
        hinf_synthesis(Lti(P.A, P.B, P.C, D), tb.NMEAS, tb.NCON)


def test_every_returned_controller_is_verified():
    P = tb.generalized_plant()
    r = hinf_synthesis(P, tb.NMEAS, tb.NCON, gamma_max=5.0)
    cl = lft_lower(P, r.K, tb.NMEAS, tb.NCON)
    assert cl.is_stable()
    # r.gamma is the verified norm: the same hinf_norm (AB13DD at tol 1e-10) of the same closed loop
    assert hinf_norm(cl)[0] == pytest.approx(r.gamma, rel=1e-9)
    # sb10fd below the optimum returned controllers the check rejected (unstable or missing γ)
    rejected = [t for t in r.tried if not t[1].startswith("ok")]
    assert rejected and all(g < r.gamma for g, _ in rejected)


def test_loop_shift_removes_a_plant_feedthrough_exactly():
    K0 = tf([2.0, 1.0], [1.0, 3.0])
    D22 = np.array([[0.4]])
    K = loop_shift(K0, D22)
    for w in (0.1, 1.0, 10.0):
        k0 = K0(1j * w)[0, 0]
        # a first-order system with O(1) entries (cond(jwI - A) <= 30 here): ~100 eps
        assert K(1j * w)[0, 0] == pytest.approx(k0 / (1 + 0.4 * k0), rel=1e-12)


def test_magnitude_fit_recovers_a_rational_scale_and_is_minimum_phase():
    true = zpk([-0.05, -3.0], [-0.5, -20.0], 4.0)          # stable, minimum phase
    w = np.logspace(-3, 3, 80)
    mag = response_magnitude(true, w)
    sys, err, _ = fit_magnitude(w, mag, 2)
    # the fit's least squares stop at xtol/ftol 1e-10 (dfit.py) on exact data of the fitted order: its residual
    # is ~1e-10; 1e-4 (and 1e-3 pointwise) leave the fit's conditioning over 6 decades a factor 1e6
    assert err < 1e-4
    assert np.allclose(response_magnitude(sys, w), mag, rtol=1e-3)
    assert np.all(sys.poles().real < 0)
    assert np.all(np.linalg.eigvals(sys.A - sys.B @ sys.C / sys.D[0, 0]).real < 0)
    D, Dinv = scaling_systems([sys, static([[1.0]])], (1, 1))
    # D and its inverse system evaluated separately: each to ~eps x cond(jwI - A), cond <= 1e4 over 1e-3..1e3 rad/s
    assert np.allclose(freqresp(D, w)[:, 0, 0] * freqresp(Dinv, w)[:, 0, 0], 1.0, rtol=1e-8)
