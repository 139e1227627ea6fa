"""Model reduction (controllers/mu/reduction.py) against Glover's theorems and closed forms."""
import numpy as np
import pytest

from controllers.mu.lti import Lti, append, freqresp, parallel, scale_io, tf
from controllers.mu.norms import hinf_norm
from controllers.mu.reduction import (additive_split, balanced_realisation, balanced_truncation,
                                      hankel_norm_approx, hankel_singular_values, reduce_controller)


def _random_stable(n, m, p, seed):
    rng = np.random.default_rng(seed)
    A = rng.standard_normal((n, n))
    A -= (np.max(np.linalg.eigvals(A).real) + 0.3) * np.eye(n)
    return Lti(A, rng.standard_normal((n, m)), rng.standard_normal((p, n)), rng.standard_normal((p, m)))


def _error(G, Gr):
    return parallel(G, scale_io(Gr, out_gain=-np.ones(G.nout)))


def _distinct(s, rtol=1e-8):
    out = []
    for v in s:
        if not out or abs(out[-1] - v) > rtol * s[0]:
            out.append(v)
    return np.array(out)


def test_hankel_singular_values_of_a_first_order_system():
    # G = b c/(s + a): one Hankel singular value |b c|/(2a)
    G = Lti([[-2.0]], [[3.0]], [[0.5]], [[0.0]])
    assert hankel_singular_values(G) == pytest.approx([0.375], rel=1e-12)  # 1x1 Lyapunov equations: a few eps


def test_balanced_realisation_has_equal_diagonal_gramians():
    import scipy.linalg as la

    G = _random_stable(6, 2, 2, 3)
    Gb, s = balanced_realisation(G)
    P = la.solve_continuous_lyapunov(Gb.A, -Gb.B @ Gb.B.T)
    Q = la.solve_continuous_lyapunov(Gb.A.T, -Gb.C.T @ Gb.C)
    # Lyapunov solves of a 6-state system: error ~ eps ||A|| / sep(A, -A^T) x s[0]; the balancing transform's
    # condition (sqrt(s[0]/s[-1]) ~ 1e2-1e3) squares in the gramians: ~1e-10 s[0], 1e-9 allows a factor 10
    assert np.allclose(P, np.diag(s), atol=1e-9 * s[0])
    assert np.allclose(Q, np.diag(s), atol=1e-9 * s[0])
    w = np.logspace(-2, 2, 20)
    # a similarity transform of condition <= 1e3: the responses agree to ~1e3 x eps x cond(jwI - A)
    assert np.allclose(freqresp(Gb, w), freqresp(G, w), rtol=1e-9, atol=1e-12)


@pytest.mark.parametrize("seed,shape", [(1, (8, 2, 3)), (2, (7, 1, 1)), (5, (6, 3, 2))])
def test_hankel_norm_error_is_sigma_k_plus_1_and_hinf_error_within_glovers_bounds(seed, shape):
    G = _random_stable(*shape, seed)
    s = hankel_singular_values(G)
    for k in range(G.n - 1):
        Gh = hankel_norm_approx(G, k)
        assert Gh.n == k and Gh.is_stable()
        E = _error(G, Gh)
        # Glover: the error's Hankel norm is exactly s[k]; computed from a Lyapunov solve of the (n + k)-state
        # error system, whose small singular values lose ~eps s[0] / s[k] relative (s[0] / s[-1] < 1e8 here)
        assert hankel_singular_values(E)[0] == pytest.approx(s[k], rel=1e-6)
        einf = hinf_norm(E)[0]
        upper = s[k] + _distinct(s[k + 1:]).sum()
        assert s[k] * (1 - 1e-6) <= einf <= upper * (1 + 1e-6)  # the bounds are exact; the norms to ~1e-8


def test_hankel_approximation_with_a_repeated_singular_value():
    # two identical decoupled channels: every Hankel singular value appears twice
    g = _random_stable(3, 1, 1, 11)
    G = append(g, g)
    s = hankel_singular_values(G)
    assert np.allclose(s[0::2], s[1::2], rtol=1e-9)  # a repeated eigenvalue of P Q: perturbed by ~eps cond
    Gh = hankel_norm_approx(G, 2)             # drops the repeated pair σ3 = σ4
    E = _error(G, Gh)
    assert Gh.n == 2
    assert hankel_singular_values(E)[0] == pytest.approx(s[2], rel=1e-6)  # as above
    assert hinf_norm(E)[0] <= (s[2] + _distinct(s[4:]).sum()) * (1 + 1e-6)


def test_balanced_truncation_error_bounds():
    G = _random_stable(8, 2, 2, 4)
    s = hankel_singular_values(G)
    for k in range(1, G.n):
        Gb = balanced_truncation(G, k)
        einf = hinf_norm(_error(G, Gb))[0]
        assert s[k] * (1 - 1e-6) <= einf <= 2 * _distinct(s[k:]).sum() * (1 + 1e-6)  # exact bounds; norms ~1e-8


def test_additive_split_keeps_the_response():
    G = Lti(np.diag([0.0, -1e-5, -2.0, -30.0]), np.ones((4, 1)), [[1.0, 2.0, 3.0, 4.0]], [[0.5]])
    slow, fast = additive_split(G, lambda l: l.real > -1e-3)
    assert slow.n == 2 and fast.n == 2 and np.all(fast.poles().real < -1)
    w = np.logspace(-2, 3, 30)
    # a diagonal A split without transformation: both sides sum the same four terms, c_i / (jw - l_i) (~10 eps,
    # the 1e-5 1/s pole's term is 1e2-1e5 x the others at 0.01 rad/s, so 1e-10 covers its cancellation)
    assert np.allclose(freqresp(parallel(slow, fast), w), freqresp(G, w), rtol=1e-10)


def test_reduce_controller_keeps_integrator_and_feedthrough():
    # K = 2 + 1/s + 5/(s+1) + 0.01/(s+100) + 0.001/(s+1000): reduce to two states
    K = parallel(parallel(parallel(tf([1.0], [1.0, 0.0]), tf([5.0], [1.0, 1.0])), tf([0.01], [1.0, 100.0])),
                 tf([2.0, 2000.001], [1.0, 1000.0]))
    for method in ("hankel", "balanced"):
        Kr = reduce_controller(K, 2, method=method)
        assert Kr.n == 2
        assert np.min(np.abs(Kr.poles())) < 1e-12          # the integrator is kept exactly (eig of a 0 pole: ~eps)
        assert Kr.D[0, 0] == pytest.approx(K.D[0, 0], rel=1e-12)  # the feedthrough is carried over, not refitted
        w = np.logspace(-2, 1, 10)
        # dropped modes 0.01/(s+100) and 0.001/(s+1000): at most 1e-4 + 1e-6 absolute below 10 rad/s, against
        # |K| >= 2 — but the order-2 Hankel/balanced step also trims the 5/(s+1) mode's realisation: Glover's
        # bound 2 sum(s[2:]) relative to |K| >= 2 is < 2e-2
        assert np.allclose(freqresp(Kr, w), freqresp(K, w), rtol=2e-2)
