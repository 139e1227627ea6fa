"""H∞ norm of a stable system, computed twice: slycot's ab13dd (guarded) and a refined frequency sweep.

The larger of the two is returned, so a routine that silently under-reports cannot make a controller look
better than it is.
"""
from __future__ import annotations

import numpy as np
from scipy.optimize import minimize_scalar

from .errors import SynthesisError
from .guard import guarded
from .lti import Lti, freqresp


def sigma_max(F: np.ndarray) -> np.ndarray:
    """Largest singular value of each matrix in a stack (nw, p, m).

    Vectors: the 2-norm; up to 3 columns: the closed-form largest eigenvalue of the Hermitian Gram matrix FᴴF
    (trigonometric solution of its characteristic cubic, ~20× faster than a stacked SVD); else the SVD.
    """
    if F.shape[-1] == 1 or F.shape[-2] == 1:
        return np.sqrt(np.sum(np.abs(F) ** 2, axis=(-2, -1)))
    if F.shape[-1] <= 3:
        G = np.einsum("...ki,...kj->...ij", F.conj(), F)
        return np.sqrt(np.maximum(_lambda_max_hermitian(G), 0.0))
    return np.linalg.svd(F, compute_uv=False)[..., 0]


def _lambda_max_hermitian(H: np.ndarray) -> np.ndarray:
    """Largest eigenvalue of each Hermitian 2×2 or 3×3 matrix in a stack."""
    if H.shape[-1] == 2:
        a, d = H[..., 0, 0].real, H[..., 1, 1].real
        return 0.5 * (a + d) + np.sqrt(0.25 * (a - d) ** 2 + np.abs(H[..., 0, 1]) ** 2)
    h11, h22, h33 = H[..., 0, 0].real, H[..., 1, 1].real, H[..., 2, 2].real
    h12, h13, h23 = H[..., 0, 1], H[..., 0, 2], H[..., 1, 2]
    p1 = np.abs(h12) ** 2 + np.abs(h13) ** 2 + np.abs(h23) ** 2
    q = (h11 + h22 + h33) / 3.0
    b11, b22, b33 = h11 - q, h22 - q, h33 - q
    p2 = b11 ** 2 + b22 ** 2 + b33 ** 2 + 2.0 * p1
    p = np.sqrt(p2 / 6.0)
    # det(H − qI) for a Hermitian matrix
    det = (b11 * b22 * b33 + 2.0 * (h12 * h23 * h13.conj()).real
           - b11 * np.abs(h23) ** 2 - b22 * np.abs(h13) ** 2 - b33 * np.abs(h12) ** 2)
    with np.errstate(invalid="ignore", divide="ignore"):
        r = np.where(p > 0, det / (2.0 * p ** 3), 0.0)
    phi = np.arccos(np.clip(r, -1.0, 1.0)) / 3.0
    return q + 2.0 * p * np.cos(phi)


def sweep_grid(sys: Lti, lo: float = 1e-8, hi: float = 1e6, points: int = 200) -> np.ndarray:
    """Log grid plus the frequencies of the system's poles (|λ| and |Im λ|): peaks sit near lightly damped poles."""
    w = np.logspace(np.log10(lo), np.log10(hi), points)
    p = sys.poles()
    extra = np.concatenate([np.abs(p.imag), np.abs(p)])
    extra = extra[(extra > lo) & (extra < hi)]
    return np.unique(np.concatenate([w, extra, [0.0]]))


def peak_sweep(sys: Lti, omega=None, refine: int = 3) -> tuple[float, float]:
    """max_ω σ̄(G(jω)) on a grid, with the ``refine`` highest local maxima polished by a bounded scalar search."""
    w = sweep_grid(sys) if omega is None else np.asarray(omega, dtype=float)
    s = sigma_max(freqresp(sys, w))
    best, wbest = float(s.max()), float(w[np.argmax(s)])
    order = np.argsort(-s)
    done = 0
    for i in order:
        if done >= refine:
            break
        if 0 < i < w.size - 1 and s[i] >= s[i - 1] and s[i] >= s[i + 1] and w[i - 1] > 0:
            f = lambda lw: -sigma_max(freqresp(sys, [np.exp(lw)]))[0]
            r = minimize_scalar(f, bounds=(np.log(w[i - 1]), np.log(w[i + 1])), method="bounded",
                                options={"xatol": 1e-6})
            if -r.fun > best:
                best, wbest = float(-r.fun), float(np.exp(r.x))
            done += 1
    return best, wbest


def hinf_norm(sys: Lti, timeout: float = 10.0) -> tuple[float, float]:
    """(‖G‖∞, peak frequency in rad/s) of a stable system; ``inf`` if it is unstable.

    slycot's ab13dd gives the norm; a sweep over a coarse log grid plus the poles' frequencies checks it, and if
    the sweep finds more, the sweep's refined peak is returned instead.
    """
    if not sys.is_stable():
        return float("inf"), float("nan")
    if sys.n == 0:
        return float(np.linalg.norm(sys.D, 2)), 0.0
    try:
        g, f = guarded("ab13dd", sys.A, sys.B, sys.C, sys.D, timeout=timeout)
    except SynthesisError:
        g, f = 0.0, float("nan")
    w = sweep_grid(sys, points=60)
    s = sigma_max(freqresp(sys, w))
    if s.max() > g * (1 + 1e-6):
        gs, fs = peak_sweep(sys, sweep_grid(sys))
        if gs > g:
            return gs, fs
    return g, f
