"""The matrix exponential in NumPy alone: scaling and squaring with diagonal Padé approximants.

Higham, "The scaling and squaring method for the matrix exponential revisited", SIAM J. Matrix Anal. Appl. 26
(2005) 1179-1193, with the choice of degree and scaling of Al-Mohy and Higham, "A new scaling and squaring
algorithm for the matrix exponential", SIAM J. Matrix Anal. Appl. 31 (2009) 970-989 (Algorithm 5.1):

* ``θ_m`` (Higham 2005, Table 2.3) is the largest norm for which the degree-``m`` Padé approximant ``r_m`` has a
  relative backward error below the unit roundoff ``u = 2**-53``;
* the norm tested against ``θ_m`` is not ``‖A‖₁`` but ``max(‖A^p‖₁^(1/p), ‖A^(p+1)‖₁^(1/(p+1)))``, which is
  valid for the same bound and much smaller for non-normal matrices (2009, Theorem 4.2);
* ``r_m(A)`` for m in 3, 5, 7, 9 when that norm is below ``θ_m``, else ``r_13(A / 2**s)**(2**s)``;
* ``ℓ(A, m)`` (2009, eq. 5.1) adds scalings, or rules a low degree out, where the rounding of the Padé
  evaluation would exceed ``u``: without it, a stiff non-normal matrix like the ZOH matrix of a pole at
  -10000 rad/s over 0.1 s is *overscaled* and loses two to three digits in ``Bd`` through the squarings.

* for an upper triangular ``A`` (the ZOH matrix of a first-order section, for one) the diagonal and first
  superdiagonal are recomputed from their closed forms after each squaring (2009, Code Fragment 2.1), so a decay
  ``e^(-1000)`` and its integral ``(1 - e^(-1000)) / 1000`` come out exact to rounding however many squarings.

The computed ``X`` is ``e^(A + ΔA)`` with ``‖ΔA‖ ≲ u ‖A‖`` for the Padé step, so its relative forward error is
about ``u · κ_exp(A)``, where ``κ_exp(A) = ‖L(A)‖ ‖A‖ / ‖e^A‖`` is the relative condition number of the
exponential (``κ_exp = ‖A‖₂`` for a normal ``A``). The norms here are exact (the matrices are small), not
estimated as in the paper.

Why here and not ``scipy.linalg.expm``: the controller FMUs must import NumPy only. A SciPy loaded into a non-Python
FMI host (fmuCheck, a C master) aborts it at exit (see ``fmus.runtime.native_host``).
"""
from __future__ import annotations

from math import factorial as _factorial

import numpy as np

#: θ_m of Higham (2005), Table 2.3: the largest norm for which the degree-m Padé approximant is accurate to u.
THETA = {3: 1.495585217958292e-2, 5: 2.539398330063230e-1, 7: 9.504178996162932e-1, 9: 2.097847961257068e0,
         13: 5.371920351148152e0}

#: Coefficients b_0 … b_m of the numerator p_m(x) = Σ b_k x^k of the [m/m] Padé approximant to e^x
#: (the denominator is p_m(-x)); integers, exact in binary64 up to m = 13.
PADE = {
    3: (120.0, 60.0, 12.0, 1.0),
    5: (30240.0, 15120.0, 3360.0, 420.0, 30.0, 1.0),
    7: (17297280.0, 8648640.0, 1995840.0, 277200.0, 25200.0, 1512.0, 56.0, 1.0),
    9: (17643225600.0, 8821612800.0, 2075673600.0, 302702400.0, 30270240.0, 2162160.0, 110880.0, 3960.0,
        90.0, 1.0),
    13: (64764752532480000.0, 32382376266240000.0, 7771770303897600.0, 1187353796428800.0, 129060195264000.0,
         10559470521600.0, 670442572800.0, 33522128640.0, 1323241920.0, 40840800.0, 960960.0, 16380.0, 182.0,
         1.0),
}


def _pade_low(A: np.ndarray, m: int) -> tuple[np.ndarray, np.ndarray]:
    """U (odd part) and V (even part) of p_m(A) = V + U for m in 3, 5, 7, 9."""
    b = PADE[m]
    eye = np.eye(A.shape[0])
    A2 = A @ A
    power = eye
    u_sum = b[1] * eye
    v_sum = b[0] * eye
    for k in range(2, m + 1, 2):
        power = power @ A2
        u_sum = u_sum + b[k + 1] * power
        v_sum = v_sum + b[k] * power
    return A @ u_sum, v_sum


def _pade13(A: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """U and V of p_13(A), evaluated with six matrix products (Higham 2005, eq. 2.11)."""
    b = PADE[13]
    eye = np.eye(A.shape[0])
    A2 = A @ A
    A4 = A2 @ A2
    A6 = A4 @ A2
    U = A @ (A6 @ (b[13] * A6 + b[11] * A4 + b[9] * A2) + b[7] * A6 + b[5] * A4 + b[3] * A2 + b[1] * eye)
    V = A6 @ (b[12] * A6 + b[10] * A4 + b[8] * A2) + b[6] * A6 + b[4] * A4 + b[2] * A2 + b[0] * eye
    return U, V


#: 1 / |c_(2m+1)| = (2m)! (2m+1)! / (m!)^2: the leading coefficient of the backward-error series of r_m.
_INV_LEADING = {m: _factorial(2 * m) * _factorial(2 * m + 1) / _factorial(m) ** 2 for m in PADE}

_U = 2.0 ** -53


def _norm1(A: np.ndarray) -> float:
    return float(np.abs(A).sum(axis=0).max())


def _ell(A: np.ndarray, m: int) -> int:
    """ℓ(A, m) of Al-Mohy and Higham (2009, eq. 5.1): extra scalings that keep the rounding of r_m below u."""
    abs_a = np.abs(A)
    power, k, p = np.eye(A.shape[0]), 2 * m + 1, abs_a  # |A|^(2m+1) by binary powering
    while k:
        if k & 1:
            power = power @ p
        k >>= 1
        if k:
            p = p @ p
    norm = _norm1(A)
    alpha = _norm1(power) / (norm * _INV_LEADING[m]) if norm > 0.0 else 0.0
    if alpha <= 0.0:
        return 0
    if not np.isfinite(alpha):
        return 1 << 30  # rules the degree out (m < 13); for m = 13 the caller caps the scaling
    return max(int(np.ceil(np.log2(alpha / _U) / (2 * m))), 0)


def expm(A) -> np.ndarray:
    """``e^A`` of a real square matrix ``A`` (any units: ``A`` is usually a state matrix times a step, 1/s · s).

    Raises ValueError for a non-square or non-finite ``A``.
    """
    A = np.asarray(A, dtype=float)
    if A.ndim != 2 or A.shape[0] != A.shape[1]:
        raise ValueError(f"expm: expected a square matrix, got shape {A.shape}")
    if A.shape[0] == 0:
        return np.zeros((0, 0))
    if not np.all(np.isfinite(A)):
        raise ValueError("expm: the matrix has non-finite entries")
    A2 = A @ A
    A4 = A2 @ A2
    A6 = A4 @ A2
    d4, d6 = _norm1(A4) ** 0.25, _norm1(A6) ** (1.0 / 6.0)
    eta = max(d4, d6)
    for m in (3, 5):
        if eta <= THETA[m] and _ell(A, m) == 0:
            U, V = _pade_low(A, m)
            return np.linalg.solve(V - U, V + U)
    A8 = A4 @ A4
    d8 = _norm1(A8) ** 0.125
    eta3 = max(d6, d8)
    for m in (7, 9):
        if eta3 <= THETA[m] and _ell(A, m) == 0:
            U, V = _pade_low(A, m)
            return np.linalg.solve(V - U, V + U)
    d10 = _norm1(A4 @ A6) ** 0.1
    eta5 = min(eta3, max(d8, d10))
    s = max(int(np.ceil(np.log2(eta5 / THETA[13]))), 0) if eta5 > 0.0 else 0
    s += min(_ell(A / 2.0 ** s, 13), 1023)
    U, V = _pade13(A / 2.0 ** s)
    X = np.linalg.solve(V - U, V + U)
    triangular = A.shape[0] > 1 and not np.any(np.tril(A, -1))
    if triangular:
        _exact_bidiagonal(X, A / 2.0 ** s)
    for i in range(s - 1, -1, -1):
        X = X @ X
        if triangular:
            _exact_bidiagonal(X, A / 2.0 ** i)
    return X


def _exact_bidiagonal(X: np.ndarray, T: np.ndarray) -> None:
    """Overwrite the diagonal and first superdiagonal of ``X ≈ e^T`` (T upper triangular) with their closed forms:
    ``e^t_jj`` and ``t_j,j+1 (e^a - e^c) / (a - c)`` with ``a, c = t_jj, t_j+1,j+1`` (the 2 × 2 exponential)."""
    d = np.diag(T)
    X[np.diag_indices_from(X)] = np.exp(d)
    a, c, b = d[:-1], d[1:], np.diag(T, 1)
    half = 0.5 * (a - c)
    close = np.abs(half) < 0.5  # e^a - e^c cancels: b e^((a+c)/2) sinh(half)/half, sinh accurate near 0
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        far_value = b * (np.exp(a) - np.exp(c)) / (a - c)
        sinhc = np.where(half == 0.0, 1.0, np.sinh(half) / np.where(half == 0.0, 1.0, half))
        close_value = b * np.exp(0.5 * (a + c)) * sinhc
    idx = np.arange(len(b))
    X[idx, idx + 1] = np.where(close, close_value, far_value)
