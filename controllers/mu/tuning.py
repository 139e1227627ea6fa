"""Fixed-order μ tuning of a reduced controller: a local D–K in the space of order-n controllers.

Hankel-norm reduction alone can cost a lot of μ (on the UPFC's Kvdc, order 5 raised μ̄ from 0.99 to 1.5). Starting
from the reduced controller, this module minimises max_ω σ̄(D(ω)·F_l(P, K_r)(jω)·D(ω)⁻¹) — an upper bound of
μ̄ at every grid frequency for *any* positive D(ω) — over the poles and residues of K_r (modal form: real poles
−e^θ, complex pairs s² + 2ζω s + ω² with ω, ζ = e^θ, free residues; poles at s = 0 and the feed-through are held
at the starting controller's values), with D(ω) the pointwise optimal scales of the full-order controller first
and of the current K_r after each round. A smooth soft-max replaces the max; a closed loop that is not stable is
rejected by a penalty. The result is only a candidate: the caller re-runs the full μ-analysis on it.
"""
from __future__ import annotations

import time

import numpy as np
from scipy.optimize import minimize

from .analysis import MuAnalysis, mu_analysis
from .lti import Lti, freqresp, lft_lower, tf
from .norms import sigma_max
from .structure import BlockStructure


def _modal(K: Lti, zero_tol: float = 1e-9):
    """Real poles, complex pairs and residues of a SISO K (distinct poles assumed)."""
    lam, V = np.linalg.eig(K.A)
    b = np.linalg.solve(V, K.B[:, 0])
    c = K.C[0] @ V
    res = c * b
    real, pairs, fixed = [], [], []
    used = np.zeros(lam.size, bool)
    for i, l in enumerate(lam):
        if used[i]:
            continue
        used[i] = True
        if abs(l.imag) <= 1e-9 * max(1.0, abs(l)):
            (fixed if abs(l) <= zero_tol else real).append((l.real, res[i].real))
        else:
            j = int(np.argmin(np.abs(lam - l.conjugate()) + used * 1e300))
            used[j] = True
            # r/(s − l) + r̄/(s − l̄) = (2Re r · s − 2Re(r l̄)) / (s² − 2Re l · s + |l|²)
            pairs.append((l, 2 * res[i].real, -2 * (res[i] * l.conjugate()).real))
    return real, pairs, fixed


class _ModalController:
    def __init__(self, K: Lti):
        self.real, self.pairs, self.fixed = _modal(K)
        self.D = float(K.D[0, 0])

    def pack(self) -> np.ndarray:
        x = []
        for p, r in self.real:
            x += [np.log(max(-p, 1e-12)), r]
        for l, a, b in self.pairs:
            wn = abs(l)
            z = -l.real / wn
            x += [np.log(wn), np.log(max(z, 1e-6)), a, b]
        return np.array(x)

    def response(self, x, s):
        k = np.full(s.shape, self.D, dtype=complex)
        i = 0
        for _ in self.real:
            p, r = -np.exp(x[i]), x[i + 1]
            k += r / (s - p)
            i += 2
        for _ in self.pairs:
            wn, z, a, b = np.exp(x[i]), np.exp(x[i + 1]), x[i + 2], x[i + 3]
            k += (a * s + b) / (s * s + 2 * z * wn * s + wn * wn)
            i += 4
        for p, r in self.fixed:
            k += r / (s - p)
        return k

    def system(self, x) -> Lti:
        """Block-diagonal modal realisation (one state per real pole, two per pair)."""
        n = len(self.real) + 2 * len(self.pairs) + len(self.fixed)
        A = np.zeros((n, n))
        B = np.zeros((n, 1))
        C = np.zeros((1, n))
        i = j = 0
        for _ in self.real:
            A[j, j], B[j, 0], C[0, j] = -np.exp(x[i]), 1.0, x[i + 1]
            i += 2
            j += 1
        for _ in self.pairs:
            wn, z, a, b = np.exp(x[i]), np.exp(x[i + 1]), x[i + 2], x[i + 3]
            # (a s + b)/(s² + 2ζω s + ω²) in controllable form
            A[j:j + 2, j:j + 2] = [[0.0, 1.0], [-wn * wn, -2 * z * wn]]
            B[j + 1, 0] = 1.0
            C[0, j:j + 2] = [b, a]
            i += 4
            j += 2
        for p, r in self.fixed:
            A[j, j], B[j, 0], C[0, j] = p, 1.0, r
            j += 1
        return Lti(A, B, C, [[self.D]])


def tune_fixed_order(P: Lti, K0: Lti, blocks: BlockStructure, omega, dscales=None, rounds: int = 3,
                     maxiter: int = 100, time_limit: float = 120.0, stab_margin: float = 1e-9):
    """Locally improve a SISO controller ``K0`` for μ on the generalized plant ``P``.

    ``dscales`` (nw, nblocks): starting D(ω) on ``omega`` (e.g. the full controller's). The work is bounded by
    ``rounds`` × 2 L-BFGS runs of at most ``maxiter`` iterations, so the result does not depend on the machine's
    speed; ``time_limit`` (s) is only a safety stop. Returns (controller, its μ analysis on ``omega``); ``K0``
    itself if nothing better is found.
    """
    t0 = time.perf_counter()
    w = np.asarray(omega, dtype=float)
    mc = _ModalController(K0)
    x = mc.pack()
    K_start = mc.system(x)
    Fp = freqresp(P, w)
    nz, nw = P.nout - 1, P.nin - 1
    P11, P12, P21, P22 = Fp[:, :nz, :nw], Fp[:, :nz, nw:], Fp[:, nz:, :nw], Fp[:, nz, nw]
    P1221 = P12 @ P21
    s = 1j * w

    A, B2, C2, D22 = P.A, P.B[:, nw:], P.C[nz:], float(P.D[nz, nw])
    Dk = mc.D
    den = 1.0 - D22 * Dk      # scalar loop: R = R̃ = 1 − D22·Dk
    if abs(den) < 1e-12:
        return K0, None
    A11 = A + B2 @ C2 * (Dk / den)

    def stable(xx):
        K = mc.system(xx)
        Acl = np.block([[A11, B2 @ K.C / den], [K.B @ C2 / den, K.A + K.B @ K.C * (D22 / den)]])
        lam = np.linalg.eigvals(Acl)
        return bool(np.all(np.isfinite(lam)) and np.max(lam.real) < -stab_margin)

    def softpeak(xx, d, p):
        k = mc.response(xx, s)
        g = k / (1.0 - P22 * k)
        F = P11 + g[:, None, None] * P1221
        dd = blocks.expand(d)
        sv = sigma_max(dd[:, :, None] * F / dd[:, None, :])
        ls = np.log(sv)
        m = ls.max()
        return m + np.log(np.sum(np.exp(p * (ls - m)))) / p

    def analyse(xx) -> MuAnalysis:
        return mu_analysis(lft_lower(P, mc.system(xx), 1, 1), blocks, omega=w, lower=False, refine=0)

    if not stable(x):
        return K0, None
    best_x, best = x, analyse(x)
    d = best.dscales if dscales is None else dscales
    for _ in range(rounds):
        for p in (30.0, 300.0):
            if time.perf_counter() - t0 > time_limit:
                break

            def f(xx):
                return softpeak(xx, d, p) if stable(xx) else 1e6

            f0 = f(x)
            r = minimize(f, x, method="L-BFGS-B", options={"maxiter": maxiter})
            if r.fun < f0:
                x = r.x
        if not stable(x):
            break
        ana = analyse(x)
        if ana.peak_upper < best.peak_upper * (1 - 1e-4):
            best_x, best = x, ana
            d = ana.dscales
        else:
            break
        if time.perf_counter() - t0 > time_limit:
            break
    K = mc.system(best_x)
    return K, best
