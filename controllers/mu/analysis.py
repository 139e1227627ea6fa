"""μ-analysis: the upper bound (slycot ab13md, guarded) and a power-iteration lower bound over frequency.

The grid matters: a lightly damped closed-loop pole can hide a μ peak between grid points (a PI loop read 0.23
on a coarse grid and 1.32 at the refined peak), so :func:`analysis_grid` adds the closed-loop poles'
frequencies to a log grid, and :func:`mu_analysis` polishes the highest local maxima with a bounded scalar search.

Conventions: ``M`` maps the Δ block's outputs to its inputs' counterpart, i.e. the loop is closed by
``w = Δ z`` with ``z = M w``; μ is the reciprocal of the smallest σ̄(Δ) with det(I − MΔ) = 0. The D-scales are
returned per block and normalised so the last block's scale is 1; σ̄(D·M·D⁻¹) ≤ μ̄ at each frequency.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .guard import guarded
from .lti import Lti, freqresp
from .structure import BlockStructure


def mu_upper_stack(F: np.ndarray, blocks: BlockStructure, timeout: float = 30.0):
    """Upper bounds and per-block D-scales (last block = 1) for a stack of matrices (nw, n, n)."""
    F = np.asarray(F, dtype=complex)
    if F.ndim == 2:
        F = F[None]
    if F.shape[1] != blocks.n or F.shape[2] != blocks.n:
        raise ValueError(f"mu: matrices are {F.shape[1]}x{F.shape[2]}, the block structure is {blocks.n}x{blocks.n}")
    mu, d = guarded("ab13md_grid", F, list(blocks.sizes), list(blocks.types), timeout=timeout)
    first = np.cumsum((0,) + blocks.sizes[:-1])
    db = d[:, first]
    db = db / db[:, -1:]
    return mu, db


def mu_upper(M: np.ndarray, blocks: BlockStructure) -> float:
    """Upper bound of μ for one complex matrix."""
    return float(mu_upper_stack(M, blocks)[0][0])


def scaled_sigma(F: np.ndarray, blocks: BlockStructure, d_blocks: np.ndarray) -> np.ndarray:
    """σ̄(D·F·D⁻¹) per frequency for per-block scales ``d_blocks`` (nw, nblocks), real or complex."""
    d = blocks.expand(np.asarray(d_blocks))
    S = d[:, :, None] * F / d[:, None, :]
    return np.linalg.svd(S, compute_uv=False)[:, 0]


def mu_lower(M: np.ndarray, blocks: BlockStructure, iters: int = 40, starts: int = 4, seed: int = 0) -> float:
    """Lower bound of μ for complex full blocks by the power iteration of Packard & Doyle (1993).

    Every iterate defines a structured Q with σ̄(Q) = 1, so ρ(Q·M) is a valid lower bound whatever the
    convergence; the best one found is returned.
    """
    if not blocks.all_complex_full():
        raise ValueError("mu_lower: only complex full blocks are supported")
    M = np.asarray(M, dtype=complex)
    sl = blocks.slices()
    rng = np.random.default_rng(seed)
    U, s, Vh = np.linalg.svd(M)
    inits = [(Vh[0].conj(), U[:, 0])]
    inits += [(rng.standard_normal(M.shape[0]) + 1j * rng.standard_normal(M.shape[0]),
               rng.standard_normal(M.shape[0]) + 1j * rng.standard_normal(M.shape[0])) for _ in range(starts - 1)]
    best = 0.0
    tiny = 1e-300
    for b, w in inits:
        b = b / np.linalg.norm(b)
        w = w / np.linalg.norm(w)
        for _ in range(iters):
            a = M @ b
            na = np.linalg.norm(a)
            if na < tiny:
                break
            a /= na
            z = np.empty_like(a)
            for j in sl:
                z[j] = (np.linalg.norm(w[j]) / max(np.linalg.norm(a[j]), tiny)) * a[j]
            w = M.conj().T @ z
            nw = np.linalg.norm(w)
            if nw < tiny:
                break
            w /= nw
            Q = np.zeros_like(M)
            for j in sl:
                naj, nwj = np.linalg.norm(a[j]), np.linalg.norm(w[j])
                b[j] = (naj / max(nwj, tiny)) * w[j]
                if naj > tiny and nwj > tiny:
                    Q[j, j] = np.outer(w[j], a[j].conj()) / (naj * nwj)
            nb = np.linalg.norm(b)
            if nb < tiny:
                break
            b /= nb
            best = max(best, float(np.max(np.abs(np.linalg.eigvals(Q @ M)))))
    return best


def analysis_grid(closed_loop: Lti | None = None, lo: float = 1e-4, hi: float = 1e4, points: int = 121,
                  extra=()) -> np.ndarray:
    """Log grid from ``lo`` to ``hi`` plus the frequencies (|Im λ| and |λ|) of the closed loop's poles in range."""
    w = [np.logspace(np.log10(lo), np.log10(hi), points), np.asarray(extra, dtype=float)]
    if closed_loop is not None and closed_loop.n:
        p = closed_loop.poles()
        w.append(np.abs(p.imag))
        w.append(np.abs(p))
    w = np.concatenate(w)
    return np.unique(w[(w >= lo) & (w <= hi)])


@dataclass
class MuAnalysis:
    omega: np.ndarray            # rad/s
    upper: np.ndarray            # μ upper bound per frequency
    dscales: np.ndarray          # (nw, nblocks) optimal D per block, last = 1
    lower: np.ndarray | None     # power-iteration lower bound per frequency (if computed)
    peak_upper: float
    peak_omega: float            # rad/s
    peak_lower: float            # lower bound at the peak frequency (nan if not computed)

    def summary(self) -> dict:
        return {"mu_upper": self.peak_upper, "mu_lower": self.peak_lower, "peak_omega_rad_s": self.peak_omega}


def mu_analysis(M: Lti, blocks: BlockStructure, omega=None, lower: bool = True, refine: int = 3,
                unstable_ok: bool = False) -> MuAnalysis:
    """μ of the closed loop ``M`` (stable) over frequency, with the highest peaks refined.

    Raises ``ValueError`` for an unstable ``M`` (μ of an unstable nominal loop means nothing) unless
    ``unstable_ok``.
    """
    if not unstable_ok and not M.is_stable():
        raise ValueError("mu_analysis: the nominal closed loop is unstable (max Re λ = "
                         f"{np.max(M.poles().real):.3g})")
    w = analysis_grid(M) if omega is None else np.asarray(omega, dtype=float)
    F = freqresp(M, w)
    mu, db = mu_upper_stack(F, blocks)
    # refine the highest local maxima: two rounds of a 9-point local grid between the neighbours (one batched
    # ab13md call each)
    order = np.argsort(-mu)
    peaks = [i for i in order if 0 < i < w.size - 1 and mu[i] >= mu[i - 1] and mu[i] >= mu[i + 1] and w[i - 1] > 0]
    extra_w, extra_mu, extra_d = [], [], []
    for i in peaks[:refine]:
        lo, hi = np.log(w[i - 1]), np.log(w[i + 1])
        for _ in range(2):
            lw = np.linspace(lo, hi, 11)[1:-1]
            m1, d1 = mu_upper_stack(freqresp(M, np.exp(lw)), blocks)
            extra_w.extend(np.exp(lw))
            extra_mu.extend(m1)
            extra_d.extend(d1)
            j = int(np.argmax(m1))
            step = lw[1] - lw[0]
            lo, hi = lw[j] - step, lw[j] + step
    if extra_w:
        w = np.concatenate([w, extra_w])
        mu = np.concatenate([mu, extra_mu])
        db = np.vstack([db, np.array(extra_d)])
        idx = np.argsort(w)
        w, mu, db = w[idx], mu[idx], db[idx]
    k = int(np.argmax(mu))
    lo_arr = None
    peak_lower = float("nan")
    if lower and blocks.all_complex_full():
        Fk = freqresp(M, [w[k]])[0]
        peak_lower = mu_lower(Fk, blocks)
    return MuAnalysis(omega=w, upper=mu, dscales=db, lower=lo_arr, peak_upper=float(mu[k]),
                      peak_omega=float(w[k]), peak_lower=peak_lower)


def lower_bound_curve(M: Lti, blocks: BlockStructure, omega) -> np.ndarray:
    """Power-iteration lower bound at each frequency (slower than the upper bound; for plots and tests)."""
    F = freqresp(M, omega)
    return np.array([mu_lower(Fi, blocks) for Fi in F])
