"""Rational fits of D-scale magnitudes: stable and minimum-phase by construction.

A D-scale d(ω) > 0 from μ-analysis is fitted by

    d(s) ≈ k · Π_i (s² + 2ζ_zi ω_zi s + ω_zi²)/(s² + 2ζ_pi ω_pi s + ω_pi²) · [(s + c)/(s + e)]

with every ω, ζ, c, e parametrised as exp(θ) > 0. A second-order polynomial with positive coefficients is
Hurwitz, so every parameter value gives a stable, minimum-phase fit; a section represents a complex pair
(ζ < 1) or two real roots (ζ ≥ 1). Bounds keep ζ ≥ 0.3 (no resonance that could hide between grid points)
and every corner within a decade of the data. The parameters minimise the weighted least-squares error of log|d(jω)| (magnitude only: for
scalar blocks the phase of d cancels in D·M·D⁻¹). This replaces slycot's sb10yd, whose fits were measured to miss
by up to 43 % at the grid's end.

Default weights (used by the D–K driver): w(ω) = μ(ω)/max μ, floored at 0.05 — a D error where μ is far below
its peak cannot raise the peak.
"""
from __future__ import annotations

import numpy as np
from scipy.optimize import least_squares

from .lti import Lti, append, static, tf


ZETA_MIN, ZETA_MAX = 0.3, 100.0   # section damping: no resonant bumps between grid points; ζ ≫ 1 = split real roots


def _unpack(theta: np.ndarray, order: int):
    """θ = [log k, (log ω_z, log ζ_z, log ω_p, log ζ_p) per section, (log c, log e)] →
    (k, sections as (a1, a0, b1, b0), first-order (c, e) or None)."""
    theta = np.clip(theta, -50.0, 50.0)
    k = np.exp(theta[0])
    ns = order // 2
    p = np.exp(theta[1:1 + 4 * ns]).reshape(ns, 4)
    secs = np.column_stack([2 * p[:, 1] * p[:, 0], p[:, 0] ** 2, 2 * p[:, 3] * p[:, 2], p[:, 2] ** 2])
    first = np.exp(theta[1 + 4 * ns:]) if order % 2 else None   # c, e
    return k, secs, first


def _logmag(theta: np.ndarray, order: int, w: np.ndarray):
    """log|d(jω)| and its Jacobian w.r.t. θ."""
    k, secs, first = _unpack(theta, order)
    w2 = w * w
    val = np.full(w.shape, np.log(k))
    jac = [np.ones_like(w)]
    for a1, a0, b1, b0 in secs:
        nr, nre = a0 - w2, a1 * w
        dr, dre = b0 - w2, b1 * w
        num, den = nr * nr + nre * nre, dr * dr + dre * dre
        val += 0.5 * (np.log(num) - np.log(den))
        j1n, j0n = a1 * a1 * w2 / num, 2 * a0 * nr / num    # ∂(½ log num)/∂log a1, 2·∂(½ log num)/∂log a0
        j1d, j0d = b1 * b1 * w2 / den, 2 * b0 * dr / den
        # a1 = 2ζω, a0 = ω²: ∂/∂log ω = ∂/∂log a1 + 2∂/∂log a0, ∂/∂log ζ = ∂/∂log a1
        jac += [j1n + j0n, j1n, -(j1d + j0d), -j1d]
    if first is not None:
        c, e = first
        val += 0.5 * (np.log(w2 + c * c) - np.log(w2 + e * e))
        jac += [c * c / (w2 + c * c), -e * e / (w2 + e * e)]
    return val, np.column_stack(jac)


def _initial(order: int, w: np.ndarray, logd: np.ndarray, weight: np.ndarray) -> list[np.ndarray]:
    """Starting points: sections with pole and zero at the same log-spaced corners (d ≡ k)."""
    lo, hi = np.log(w[w > 0].min()), np.log(w.max())
    k0 = np.sum(weight * logd) / np.sum(weight)
    starts = []
    ns = order // 2
    for spread in (1.0, 0.6):
        mid, half = 0.5 * (lo + hi), 0.5 * (hi - lo) * spread
        corners = np.linspace(mid - half, mid + half, ns + order % 2 + 2)[1:-1]
        th = [k0]
        for c in corners[:ns]:
            th += [c, np.log(0.7), c, np.log(0.7)]
        if order % 2:
            th += [corners[-1], corners[-1]]
        starts.append(np.array(th))
    return starts


def _bounds(order: int, w: np.ndarray):
    """Corners within a decade of the data (outside it D is unconstrained by any checked frequency), damping in
    [ZETA_MIN, ZETA_MAX]."""
    lo, hi = np.log(w[w > 0].min() / 10.0), np.log(w.max() * 10.0)
    zl, zh = np.log(ZETA_MIN), np.log(ZETA_MAX)
    lb, ub = [-50.0], [50.0]
    for _ in range(order // 2):
        lb += [lo, zl, lo, zl]
        ub += [hi, zh, hi, zh]
    if order % 2:
        lb += [lo, lo]
        ub += [hi, hi]
    return np.array(lb), np.array(ub)


def fit_magnitude(omega, mag, order: int, weight=None, starts=()) -> tuple[Lti, float, np.ndarray]:
    """Fit |d(jω)| ≈ ``mag`` with a stable, minimum-phase SISO system of the given order.

    ``starts``: extra initial parameter vectors (e.g. the previous D–K iteration's fit). Returns (system, weighted
    RMS error of log|d|, parameter vector θ). Frequencies in rad/s.
    """
    w = np.asarray(omega, dtype=float)
    m = np.asarray(mag, dtype=float)
    keep = np.isfinite(m) & (m > 0) & np.isfinite(w) & (w > 0)
    w, m = w[keep], m[keep]
    wt = np.ones_like(w) if weight is None else np.asarray(weight, dtype=float)[keep]
    logd = np.log(m)
    sw = np.sqrt(wt)
    if order == 0:
        k = np.exp(np.sum(wt * logd) / np.sum(wt))
        err = np.sqrt(np.sum(wt * (logd - np.log(k)) ** 2) / np.sum(wt))
        return static([[k]]), float(err), np.array([np.log(k)])
    lb, ub = _bounds(order, w)
    best = None
    for th0 in list(starts) + _initial(order, w, logd, wt)[:2 - min(len(starts), 1)]:
        th0 = np.clip(np.asarray(th0, dtype=float), lb + 1e-9, ub - 1e-9)
        if th0.size != lb.size:
            continue
        res = least_squares(lambda th: sw * (_logmag(th, order, w)[0] - logd),
                            th0, jac=lambda th: sw[:, None] * _logmag(th, order, w)[1], bounds=(lb, ub),
                            method="trf", x_scale="jac", max_nfev=100 * (order + 1), xtol=1e-10, ftol=1e-10)
        if best is None or res.cost < best.cost:
            best = res
    theta = best.x
    err = np.sqrt(np.sum(wt * (_logmag(theta, order, w)[0] - logd) ** 2) / np.sum(wt))
    return _to_system(theta, order), float(err), theta


def fit_system(theta, order: int) -> Lti:
    """The SISO system of a fit's parameter vector θ (see the module docstring for the parametrisation)."""
    return _to_system(np.asarray(theta, dtype=float), order)


def _to_system(theta: np.ndarray, order: int) -> Lti:
    k, secs, first = _unpack(theta, order)
    parts = [static([[k]])]
    for a1, a0, b1, b0 in secs:
        parts.append(tf([1.0, a1, a0], [1.0, b1, b0]))
    if first is not None:
        parts.append(tf([1.0, first[0]], [1.0, first[1]]))
    from .lti import series

    return series(*parts)


def scaling_systems(fits: list[Lti], sizes) -> tuple[Lti, Lti]:
    """D(s) = blockdiag(d_i(s)·I_{size_i}) and D(s)⁻¹ from one SISO fit per block (the last block's is 1).

    Each d_i and 1/d_i is given its own balanced realisation: canonical-form realisations of fits with corners
    spread over decades made the scaled plant's Riccati equations singular (rcond 1e-15 against 1e-5
    balanced, measured on the distillation problem) and sb10fd then returned wrong controllers.
    """
    from .lti import inverse
    from .reduction import balanced_realisation

    blocks, inv_blocks = [], []
    for d, size in zip(fits, sizes):
        di = inverse(d)
        if d.n:
            d = balanced_realisation(d, drop_nonminimal=False)[0]
            di = balanced_realisation(di, drop_nonminimal=False)[0]
        for _ in range(size):
            blocks.append(d)
            inv_blocks.append(di)
    return append(*blocks), append(*inv_blocks)


def response_magnitude(sys: Lti, omega) -> np.ndarray:
    from .lti import freqresp

    return np.abs(freqresp(sys, omega)[:, 0, 0])


def _log_sigma_and_grad(F: np.ndarray, blocks, logd: np.ndarray):
    """log σ̄(D F D⁻¹) per frequency and its derivative w.r.t. log|d_b| (nw, nblocks).

    With (u, σ, v) the top singular triplet of S = D F D⁻¹: ∂σ/∂log d_b = σ·(‖u_b‖² − ‖v_b‖²).
    """
    d = np.exp(blocks.expand(logd))
    S = d[:, :, None] * F / d[:, None, :]
    U, s, Vh = np.linalg.svd(S)
    u, v = np.abs(U[:, :, 0]) ** 2, np.abs(Vh[:, 0, :]) ** 2
    g = np.column_stack([np.sum(u[:, sl] - v[:, sl], axis=1) for sl in blocks.slices()])
    return np.log(s[:, 0]), g


def curvature_weights(F, blocks, dscales, step: float = 0.1) -> np.ndarray:
    """How much σ̄(D·F·D⁻¹) rises when block b's scale moves from its optimum by a factor e^{±step}: the
    second difference, per frequency and block (nw, nblocks − 1). Where it is small, a D-fit error costs little."""
    logd = np.log(dscales)
    base = np.log(np.linalg.svd(_scale(F, blocks, logd), compute_uv=False)[:, 0])
    out = np.empty((F.shape[0], blocks.nblocks - 1))
    for b in range(blocks.nblocks - 1):
        vals = []
        for sgn in (1.0, -1.0):
            ld = logd.copy()
            ld[:, b] += sgn * step
            vals.append(np.log(np.linalg.svd(_scale(F, blocks, ld), compute_uv=False)[:, 0]))
        out[:, b] = np.maximum(vals[0] + vals[1] - 2 * base, 0.0) / step ** 2
    return out


def _scale(F, blocks, logd):
    d = np.exp(blocks.expand(logd))
    return d[:, :, None] * F / d[:, None, :]


def fit_closed_loop(omega, F, blocks, mu, dscales, order: int, weight=None, refine: bool = False,
                    max_nfev: int = 30, starts=None):
    """Fit every block's D-scale (the last block's is 1) for the closed-loop response ``F`` (nw, n, n).

    Start from the log-magnitude fit of each block's optimal D(ω); then (``refine``) adjust all fits jointly to
    minimise Σ_ω w(ω)·[log σ̄(D_fit·F·D_fit⁻¹) − log μ̄(ω)]²: the excess of the scaled σ̄ over μ̄ is what the
    next K-step inherits, and it is insensitive to D where σ̄ does not depend on it (where the optimal D is
    not unique). Returns (fits, fitted σ̄ per frequency, parameter vectors per block).
    """
    w = np.asarray(omega, dtype=float)
    nb = blocks.nblocks - 1
    wt = np.ones((w.size, max(nb, 1))) if weight is None else np.asarray(weight, dtype=float)
    if wt.ndim == 1:
        wt = np.repeat(wt[:, None], max(nb, 1), axis=1)
    thetas = []
    for b in range(nb):
        _, _, th = fit_magnitude(w, dscales[:, b], order, wt[:, b], starts=(starts[b],) if starts else ())
        thetas.append(th)
    wt = wt.mean(axis=1)
    logmu = np.log(mu)
    sw = np.sqrt(wt)
    npar = thetas[0].size if thetas else 0

    def unpack(x):
        return [x[b * npar:(b + 1) * npar] for b in range(nb)]

    def logd_of(x):
        vals, jacs = [], []
        for th in unpack(x):
            v, j = _logmag(th, order, w)
            vals.append(v)
            jacs.append(j)
        vals.append(np.zeros_like(w))
        return np.column_stack(vals), jacs

    def resid(x):
        ld, _ = logd_of(x)
        ls, _ = _log_sigma_and_grad(F, blocks, ld)
        return sw * (ls - logmu)

    def jac(x):
        ld, jacs = logd_of(x)
        _, g = _log_sigma_and_grad(F, blocks, ld)
        return sw[:, None] * np.hstack([g[:, b:b + 1] * jacs[b] for b in range(nb)])

    x0 = np.concatenate(thetas) if thetas else np.zeros(0)
    if refine and nb:
        try:
            res = least_squares(resid, x0, jac=jac, method="trf", x_scale="jac", max_nfev=max_nfev,
                                xtol=1e-8, ftol=1e-8)
            x = np.clip(res.x, -50.0, 50.0)
            if not np.all(np.isfinite(resid(x))) or np.sum(resid(x) ** 2) > np.sum(resid(x0) ** 2):
                x = x0
        except (np.linalg.LinAlgError, ValueError, FloatingPointError):
            x = x0
    else:
        x = x0
    fits = [_to_system(th, order) for th in unpack(x)] + [static([[1.0]])]
    ld, _ = logd_of(x)
    ls, _ = _log_sigma_and_grad(F, blocks, ld)
    return fits, np.exp(ls), unpack(x)
