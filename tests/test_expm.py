"""controllers.expm (NumPy only) against scipy.linalg.expm and against closed forms.

Tolerances. Both our routine and SciPy's return ``e^(A + ΔA)`` with a relative backward error ``‖ΔA‖/‖A‖`` of
the order of the unit roundoff ``u = 2**-53`` (Higham 2005, Al-Mohy & Higham 2009) plus the rounding of one linear
solve with the well-conditioned Padé denominator (about ``(n + 1) u``). A backward error ``δ`` becomes a relative
forward error of at most ``κ_exp(A) δ``, ``κ_exp = ‖L(A)‖ ‖A‖ / ‖e^A‖`` the relative condition number of the
exponential; from ``L(A, E) = ∫₀¹ e^(A(1-t)) E e^(At) dt``, ``κ_exp ≤ ‖A‖ max_t ‖e^(A(1-t))‖ ‖e^(At)‖ / ‖e^A‖``,
evaluated on 17 points of t (``‖A‖₂`` for a normal ``A``; ``scipy.linalg.expm_cond`` gives the same magnitudes
but costs a second per matrix). Each of the ``s`` squarings (``s = ⌈log2(‖A‖₁/θ13)⌉``)
rounds again and passes the earlier errors on (Higham 2005, §3), so two such results differ by at most about
``2 (n + 1) (s + 1) u κ_exp(A)``: that is the tolerance of every comparison (normwise, 1-norm). SciPy is the
reference for non-normal matrices; for symmetric ones the eigendecomposition ``V e^Λ Vᵀ`` is (it is accurate to
``n u ‖A‖₂``, and SciPy 1.17 was measured 20 times further from it than ours at ‖A‖₁ = 700). Closed forms that
the routine reproduces entry by entry (the triangular case) are held to a few roundings per entry.
"""
import math

import numpy as np
import pytest
from scipy.linalg import expm as scipy_expm

from controllers.definitions import available_sets, controller_set
from controllers.expm import THETA, expm
from controllers.lti_kernel import zoh_discretise

U = 2.0 ** -53


def _rel1(X, R) -> float:
    return float(np.abs(X - R).sum(axis=0).max() / np.abs(R).sum(axis=0).max())


def _kappa(M) -> float:
    """Upper estimate of κ_exp(M) in the 1-norm (module doc)."""
    norms = [np.abs(scipy_expm(M * t)).sum(axis=0).max() for t in np.linspace(0.0, 1.0, 17)]
    return float(np.abs(M).sum(axis=0).max() * max(a * b for a, b in zip(norms, norms[::-1])) / norms[-1])


def _bound(M, kappa=None) -> float:
    """2 (n + 1) (s + 1) u κ_exp(M): the largest difference two backward-stable exponentials can have (module doc)."""
    squarings = max(0, math.ceil(math.log2(max(np.abs(M).sum(axis=0).max(), 1e-300) / THETA[13])))
    kappa = _kappa(M) if kappa is None else kappa
    return 2 * (M.shape[0] + 1) * (squarings + 1) * U * max(1.0, kappa)


def _zoh_matrix(A, B, h):
    A = np.atleast_2d(np.asarray(A, dtype=float))
    n = A.shape[0]
    B = np.asarray(B, dtype=float).reshape(n, -1)
    M = np.zeros((n + B.shape[1],) * 2)
    M[:n, :n], M[:n, n:] = A * h, B * h
    return M


CONTROLLERS = [(s, slot) for s in available_sets() for slot in ("kpe2", "kvdc", "damping")]


@pytest.mark.parametrize("h", [1e-3, 1e-2])
@pytest.mark.parametrize("set_name,slot", CONTROLLERS)
def test_controller_zoh_matrices_match_scipy(set_name, slot, h):
    """The exponentials the controller FMUs actually take (1 ms, their default step, and 10 ms)."""
    A, B, _, _ = controller_set(set_name)[slot].matrices
    M = _zoh_matrix(A, B, h)
    # the bound is 2.3e-14 for published/kpe2 at 1 ms (κ_exp ≈ 10) and below elsewhere; measured differences
    # were at most 3.2e-15 for every controller and step here
    assert _rel1(expm(M), scipy_expm(M)) <= _bound(M)


def test_zoh_discretise_is_the_blocks_of_the_exponential():
    A, B, _, _ = controller_set("published")["kpe2"].matrices
    Ad, Bd = zoh_discretise(A, B, 1e-3)
    M = _zoh_matrix(A, B, 1e-3)
    phi = scipy_expm(M)
    n = Ad.shape[0]
    assert _rel1(Ad, phi[:n, :n]) <= _bound(M) and _rel1(Bd, phi[:n, n:]) <= _bound(M)


def _random(n, norm, seed, normal=False):
    rng = np.random.default_rng(seed)
    A = rng.standard_normal((n, n))
    if normal:
        A = A + A.T
    return A * (norm / np.abs(A).sum(axis=0).max())


@pytest.mark.parametrize("norm", [0.5 * THETA[3], 0.9 * THETA[5], 0.9 * THETA[7], 0.9 * THETA[9],
                                  0.9 * THETA[13], 50.0, 700.0])
@pytest.mark.parametrize("normal", [False, True])
def test_every_degree_and_large_norms_match_scipy(norm, normal):
    """Norms below each θ_m select each Padé degree; 50 and 700 need 4 and 8 squarings."""
    for seed in range(2):
        A = _random(5, norm, seed, normal)
        if normal:
            w, V = np.linalg.eigh(A)
            # the reference rounds about as much again (eigh's backward error n u ‖A‖₂, the two products)
            assert _rel1(expm(A), (V * np.exp(w)) @ V.T) <= 2 * _bound(A, kappa=np.abs(w).max()), seed
        else:
            assert _rel1(expm(A), scipy_expm(A)) <= _bound(A), seed


@pytest.mark.parametrize("omega", [1.0, 30.0, 1000.0])
def test_rotation_generator_closed_form(omega):
    """exp([[0, ω], [-ω, 0]]) = [[cos ω, sin ω], [-sin ω, cos ω]]; normal, so κ_exp = ‖A‖₂ = ω."""
    A = np.array([[0.0, omega], [-omega, 0.0]])
    ref = np.array([[math.cos(omega), math.sin(omega)], [-math.sin(omega), math.cos(omega)]])
    assert _rel1(expm(A), ref) <= 2 * 3 * U * omega


@pytest.mark.parametrize("b", [1e2, 1e4, 1e8])
def test_non_normal_triangular_is_exact_to_rounding(b):
    """exp([[1, b], [0, -1]]) = [[e, b sinh(1)], [0, 1/e]]: Higham's 2005 algorithm overscales this matrix and
    loses digits as b grows (1e-9 relative at b = 1e8, measured); the closed-form superdiagonal keeps every entry
    to a few roundings."""
    A = np.array([[1.0, b], [0.0, -1.0]])
    ref = np.array([[math.e, b * math.sinh(1.0)], [0.0, math.exp(-1.0)]])
    X = expm(A)
    assert X[1, 0] == 0.0
    for i, j in ((0, 0), (0, 1), (1, 1)):
        assert X[i, j] == pytest.approx(ref[i, j], rel=4 * U)


@pytest.mark.parametrize("h", [1e-3, 0.1, 1.0, 10.0])
def test_stiff_zoh_of_a_first_order_section(h):
    """dx/dt = -1e4 (x - u): Ad = e^(-1e4 h), Bd = 1 - e^(-1e4 h), each to a few roundings at any step."""
    X = expm(np.array([[-1e4 * h, 1e4 * h], [0.0, 0.0]]))
    assert X[0, 0] == pytest.approx(math.exp(-1e4 * h), rel=4 * U, abs=1e-300)
    assert X[0, 1] == pytest.approx(-math.expm1(-1e4 * h), rel=4 * U)
    assert X[1, 1] == 1.0 and X[1, 0] == 0.0


def test_jordan_block_closed_form():
    """exp(λ I + N) = e^λ (I + N + N²/2) for a 3 × 3 Jordan block (λ = -20, ‖A‖₁ = 21: squarings needed)."""
    lam = -20.0
    A = np.array([[lam, 1.0, 0.0], [0.0, lam, 1.0], [0.0, 0.0, lam]])
    ref = math.exp(lam) * np.array([[1.0, 1.0, 0.5], [0.0, 1.0, 1.0], [0.0, 0.0, 1.0]])
    X = expm(A)
    assert np.all(np.tril(X, -1) == 0.0)
    # diagonal and superdiagonal from closed forms (few roundings); the corner through 4 or 5 squarings
    assert np.allclose(X, ref, rtol=8 * U * 5, atol=0.0)


def test_nilpotent_and_trivial_cases_are_exact():
    assert np.array_equal(expm(np.zeros((3, 3))), np.eye(3))
    assert np.array_equal(expm(np.array([[0.0, 1e8], [0.0, 0.0]])), np.array([[1.0, 1e8], [0.0, 1.0]]))
    assert expm(np.zeros((0, 0))).shape == (0, 0)
    assert expm([[0.5]])[0, 0] == pytest.approx(math.exp(0.5), rel=2 * U)


@pytest.mark.parametrize("bad", [np.ones((2, 3)), np.array([[np.nan]]), np.array([[0.0, np.inf], [0.0, 0.0]])])
def test_bad_input_is_a_value_error(bad):
    with pytest.raises(ValueError):
        expm(bad)
