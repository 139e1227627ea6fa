"""D–K iteration: alternate a verified H∞ K-step on the D-scaled plant with μ-analysis and D-scale fitting.

Iteration i (i = 1 with D = I):
  K-step    K_i = argmin ‖D·F_l(P, K)·D⁻¹‖∞ (verified; see :mod:`.kstep`), warm-started with the γ the previous
            controller reaches on the newly scaled plant — a finite γ known to be achievable.
  analysis  μ̄_i(ω) of the *unscaled* closed loop F_l(P, K_i) on the grid (plus closed-loop pole frequencies,
            refined peaks) and its optimal D(ω).
  D-step    fit each block's D(ω) with stable minimum-phase rational functions (:mod:`.dfit`), weighted by how
            much σ̄(D·M·D⁻¹) rises when that block's D leaves its optimum (the curvature) times (μ̄(ω)/max μ̄)²;
            the order is the lowest from ``min_fit_order`` (or the previous choice − 1) up to ``max_fit_order``
            whose fitted scaling keeps the grid's peak σ̄(D·M·D⁻¹) within ``fit_slack`` of μ̄_i, else the best
            order tried. The previous iteration's fit warm-starts the next.
Every iteration is logged (γ, μ̄, orders, seconds); the controller with the lowest μ̄ is kept; a failed
K-step keeps the previous controller and ends the iteration.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from .analysis import MuAnalysis, mu_analysis, scaled_sigma
from .dfit import curvature_weights, fit_closed_loop, scaling_systems
from .errors import SynthesisError
from .kstep import check_assumptions, hinf_synthesis
from .lti import Lti, append, freqresp, lft_lower, series, static
from .norms import hinf_norm
from .structure import BlockStructure


@dataclass
class DkIterationLog:
    iteration: int
    gamma: float            # verified ‖D·F_l(P,K)·D⁻¹‖∞ of this iteration's K
    mu_upper: float         # peak μ̄ of F_l(P, K)
    mu_lower: float
    peak_omega: float       # rad/s
    controller_order: int
    fit_orders: tuple
    seconds: float
    note: str = ""
    fit_params: list = field(default_factory=list)   # θ of each block's D-fit (see dfit), for the next K-step

    def as_dict(self) -> dict:
        return {"iteration": self.iteration, "gamma": self.gamma, "mu_upper": self.mu_upper,
                "mu_lower": self.mu_lower, "peak_omega_rad_s": self.peak_omega,
                "controller_order": self.controller_order, "fit_orders": list(self.fit_orders),
                "seconds": self.seconds, "note": self.note,
                "fit_params": [np.asarray(t).tolist() for t in self.fit_params]}


@dataclass
class DkResult:
    K: Lti
    mu: MuAnalysis
    log: list[DkIterationLog] = field(default_factory=list)
    best_iteration: int = 0

    @property
    def mu_upper(self) -> float:
        return self.mu.peak_upper


def scale_plant(P: Lti, D: Lti, Dinv: Lti, nmeas: int, ncon: int) -> Lti:
    """diag(D, I)·P·diag(D⁻¹, I): D on the performance/uncertainty outputs, D⁻¹ on the matching inputs."""
    left = append(D, static(np.eye(nmeas)))
    right = append(Dinv, static(np.eye(ncon)))
    return series(right, P, left)


def fit_dscales(ana: MuAnalysis, blocks: BlockStructure, max_order: int, slack: float, M: Lti,
                weight_power: float = 2.0, weight_floor: float = 0.01, refine: bool = False, previous=None,
                min_order: int = 0, weighting: str = "curvature"):
    """Fit the analysis's D(ω) per block (:func:`.dfit.fit_closed_loop`); return (fits, orders, fitted peak σ̄,
    parameter vectors).

    Orders ``min_order`` … ``max_order`` are tried in turn; the first whose fitted peak is within ``slack`` of μ̄
    wins, else the best. Weights (μ̄(ω)/max μ̄)^``weight_power``, floored at ``weight_floor``, favour the frequencies near the peak.
    """
    w = ana.omega
    wt = np.maximum((ana.upper / ana.peak_upper) ** weight_power, weight_floor)
    F = freqresp(M, w)
    if weighting == "curvature":
        cw = curvature_weights(F, blocks, ana.dscales)
        cw = cw / np.maximum(cw.max(axis=0, keepdims=True), 1e-300)
        wt = np.maximum(cw * wt[:, None], weight_floor)
    target = ana.peak_upper * (1 + slack)
    best = None
    for order in range(min(min_order, max_order), max_order + 1):
        starts = previous.get(order) if previous else None
        fits, sig, thetas = fit_closed_loop(w, F, blocks, ana.upper, ana.dscales, order, wt, refine=refine,
                                            starts=starts)
        peak = float(np.max(sig))
        if previous is not None:
            previous[order] = thetas
        if best is None or peak < best[2] * (1 - 1e-4):
            best = (fits, (order,) * (blocks.nblocks - 1), peak, thetas)
        if peak <= target:
            break
    return best


def dk_iteration(P: Lti, nmeas: int, ncon: int, blocks: BlockStructure, omega, max_iter: int = 10,
                 max_fit_order: int = 4, fit_slack: float = 0.01, stall_iters: int = 3, stall_rtol: float = 1e-3,
                 target: float | None = None, kstep_rtol: float = 1e-3, log=None, fit_options=None,
                 kstep_backoff: float = 0.0, min_fit_order: int = 0) -> DkResult:
    """Run D–K iteration on the generalized plant ``P`` (inputs [w, u], outputs [z, y]).

    ``blocks`` partitions z and w (z = M w with w = Δ z). ``omega`` (rad/s) is the base analysis grid.
    Stops after ``max_iter`` iterations, when μ̄ has not improved by ``stall_rtol`` (relative) for
    ``stall_iters`` iterations, or when μ̄ ≤ ``target``. ``log`` (optional) is called with each
    :class:`DkIterationLog`.
    """
    check_assumptions(P, nmeas, ncon)
    if blocks.n != P.nout - nmeas or blocks.n != P.nin - ncon:
        raise ValueError(f"dk_iteration: the blocks cover {blocks.n} channels but P has "
                         f"{P.nout - nmeas} performance outputs and {P.nin - ncon} exogenous inputs")
    omega = np.asarray(omega, dtype=float)
    result = None
    logs = []
    stall = 0
    Ps, K_prev, gamma_max = P, None, None
    orders = ()
    warm = {}     # fit parameters per order from the previous iteration (D changes slowly between iterations)
    for it in range(1, max_iter + 1):
        t0 = time.perf_counter()
        note = ""
        try:
            ks = hinf_synthesis(Ps, nmeas, ncon, gamma_max=gamma_max, rtol=kstep_rtol, check=it == 1,
                                 backoff=kstep_backoff, incumbent=K_prev if gamma_max is not None else None)
        except SynthesisError as exc:
            if result is None:
                raise
            logs.append(DkIterationLog(it, float("nan"), float("nan"), float("nan"), float("nan"),
                                       K_prev.n, orders, time.perf_counter() - t0, f"K-step failed: {exc}"))
            if log:
                log(logs[-1])
            break
        K = ks.K
        cl = lft_lower(P, K, nmeas, ncon)
        grid = np.unique(np.concatenate([omega, _pole_freqs(cl, omega)]))
        ana = mu_analysis(cl, blocks, omega=grid, lower=True)
        improved = result is None or ana.peak_upper < result.mu.peak_upper * (1 - stall_rtol)
        if result is None or ana.peak_upper < result.mu.peak_upper:
            result = DkResult(K=K, mu=ana, log=logs, best_iteration=it)
        stall = 0 if improved else stall + 1
        done = it == max_iter or stall >= stall_iters or (target is not None and ana.peak_upper <= target)
        if not done:
            # orders below the previous choice minus one are rarely enough: start the search there
            fits, orders, _, thetas = fit_dscales(ana, blocks, max_fit_order, fit_slack, cl, previous=warm,
                                          min_order=max(min_fit_order, (orders[0] if orders else 0) - 1),
                                          **(fit_options or {}))
            D, Dinv = scaling_systems(fits, blocks.sizes)
            Ps = scale_plant(P, D, Dinv, nmeas, ncon)
            # the current K on the newly scaled plant: a verified, finite starting γ
            gamma_max, _ = hinf_norm(lft_lower(Ps, K, nmeas, ncon))
            if not np.isfinite(gamma_max):
                gamma_max = None
                note = "scaled loop of the previous K not stable; γ searched from 1"
        logs.append(DkIterationLog(it, ks.gamma, ana.peak_upper, ana.peak_lower, ana.peak_omega, K.n,
                                   orders if not done else (), time.perf_counter() - t0, note,
                                   [] if done else [np.asarray(t) for t in thetas]))
        if log:
            log(logs[-1])
        K_prev = K
        if done:
            break
    result.log = logs
    return result


def _pole_freqs(cl: Lti, omega: np.ndarray) -> np.ndarray:
    p = cl.poles()
    f = np.concatenate([np.abs(p.imag), np.abs(p)])
    return f[(f >= omega.min()) & (f <= omega.max())]
