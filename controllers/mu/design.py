"""The decentralised μ design of Kpe2 and Kvdc (spec §7), end to end, and its JSON record.

Per loop (``pe2``: ΔmB → ΔPe2, ``vdc``: ΔδE → ΔVdc), at the design point, with the paper's weights:
1. D–K iteration on the Fig. 10 interconnection with the other loop open — its effect is the disturbance d,
   as the paper's MISO decomposition prescribes (designing Kvdc with Kpe2 closed instead was measured: μ̄ 1.34,
   no better);
2. reduction to the paper's order (3 for Kpe2, 5 for Kvdc): Hankel-norm approximation and balanced truncation
   (slow poles split off, feed-through kept), then — if μ̄ is still ≥ 1 — fixed-order μ tuning from the better of
   the two; if that fails too, the order grows until μ̄ < 1. μ̄ is recomputed after every reduction, and the
   whole loop (both controllers and the damping loop) must be stable at the three loadings and the corners of the
   uncertainty region;
3. the record: state space of every controller as u = K·e with e = reference − measurement (sign inside K;
   ΔPe2, ΔVdc in pu, ΔmB in pu, ΔδE in rad), μ̄ of full and reduced controllers, the D–K log, timings.
"""
from __future__ import annotations

import json
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .analysis import MuAnalysis, analysis_grid, mu_analysis
from .dk import DkResult, dk_iteration
from .errors import SynthesisError
from .lti import Lti, lft_lower
from .reduction import balanced_truncation, hankel_norm_approx, reduce_controller  # noqa: F401
from .tuning import tune_fixed_order
from . import upfc

#: The paper's design point ("for the nominal operating conditions (P = 1pu, Q = 0.2pu, Vt = 1.032pu)"),
#: not Table 2's nominal 0.8/0.15: it lies inside the uncertainty region 0.7 ≤ P ≤ 1.15, 0.1 ≤ Q ≤ 0.3.
DESIGN_POINT = {"P": 1.0, "Q": 0.2, "Vt": 1.032}
#: Orders of the paper's reduced controllers.
PAPER_ORDERS = {"pe2": 3, "vdc": 5}
#: μ̄ the paper reports after the first D–K iteration.
PAPER_MU = {"pe2": 0.935, "vdc": 0.995}
#: Analysis / design grid (rad/s): the Pe2 weight's pole sits at 4e-5 rad/s, so the grid starts at 1e-7.
GRID = np.logspace(-7, 4, 166)
#: D-fit weighting of the UPFC loops: (μ̄/max μ̄)² alone. The curvature weighting that the textbook problem needs
#: reached a lower full-order μ̄ for Kvdc (0.985 against 0.989) but a controller that only reduced to order 7.
FIT_WEIGHTING = "mu"
SLOW_POLE = 1e-9     # poles with Re λ > −SLOW_POLE (integrators) are kept exactly by the reductions


@dataclass
class LoopDesign:
    loop: str
    full: Lti
    mu_full: MuAnalysis
    dk: DkResult
    reduced: Lti
    mu_reduced: MuAnalysis
    reduction: str
    seconds: dict = field(default_factory=dict)
    candidates: list = field(default_factory=list)   # (order, method, μ̄) tried


@dataclass
class Design:
    point: dict
    loops: dict
    checks: dict
    seconds: float

    def to_json(self) -> dict:
        out = {"design_point": self.point, "weights": {k: upfc.PAPER_WEIGHTS[k].as_dict() for k in upfc.LOOPS},
               "convention": "u = K(s) e with e = reference - measurement, the loop's sign inside K; "
                             "kpe2: e = dPe2 error (pu) -> dmB (pu); kvdc: e = dVdc error (pu) -> ddeltaE (rad)",
               "structure": "Delta = blockdiag(DeltaP, Deltau, DeltaC), three 1x1 complex blocks (eq. 34)",
               "grid_rad_s": {"lo": float(GRID[0]), "hi": float(GRID[-1]), "points": int(GRID.size),
                              "plus": "closed-loop pole frequencies and refined peaks"},
               "paper_mu_upper": PAPER_MU, "paper_orders": PAPER_ORDERS, "checks": self.checks,
               "seconds_total": self.seconds}
        for loop, d in self.loops.items():
            K = d.reduced
            out["kpe2" if loop == "pe2" else "kvdc"] = {
                "A": K.A.tolist(), "B": K.B.tolist(), "C": K.C.tolist(), "D": K.D.tolist(),
                "order": K.n, "mu_upper": d.mu_reduced.peak_upper, "mu_lower": d.mu_reduced.peak_lower,
                "peak_omega_rad_s": d.mu_reduced.peak_omega, "reduction": d.reduction,
                "full_order": d.full.n, "mu_upper_full": d.mu_full.peak_upper, "mu_lower_full": d.mu_full.peak_lower,
                "full": {"A": d.full.A.tolist(), "B": d.full.B.tolist(), "C": d.full.C.tolist(),
                         "D": d.full.D.tolist()},
                "iterations": [it.as_dict() for it in d.dk.log], "best_iteration": d.dk.best_iteration,
                "reduction_candidates": [{"order": o, "method": m, "mu_upper": u} for o, m, u in d.candidates],
                "seconds": d.seconds,
            }
        return out


def _linearised(params, point):
    from plant import PlantParams, linearise, operating_point

    p = params or PlantParams()
    return linearise(p, operating_point(p, P=point["P"], Q=point["Q"], Vt=point["Vt"]))


def check_points(params=None) -> list[tuple[str, dict]]:
    """The three loadings and the four corners of the uncertainty region (Vt = 1.032)."""
    from plant.params import UNCERTAINTY_REGION

    pts = [(n, {"load": n}) for n in ("nominal", "heavy", "very-heavy")]
    (p0, p1), (q0, q1) = UNCERTAINTY_REGION["P"], UNCERTAINTY_REGION["Q"]
    pts += [(f"P={P:g},Q={Q:g}", {"P": P, "Q": Q, "Vt": 1.032}) for P in (p0, p1) for Q in (q0, q1)]
    return pts


def set_stability(kpe2: Lti, kvdc: Lti, params=None) -> dict:
    """Stability, slowest pole and electromechanical damping of the whole loop at every check point."""
    from plant import PlantParams, linearise, operating_point

    p = params or PlantParams()
    out = {}
    for name, kw in check_points(p):
        cl = upfc.closed_loop(linearise(p, operating_point(p, **kw)), kpe2, kvdc)
        z, f = upfc.electromechanical_damping(cl)
        out[name] = {"stable": bool(cl.is_stable()), "max_real_pole": float(np.max(cl.poles().real)),
                     "em_damping_ratio": z, "em_frequency_hz": f}
    return out


def robustness_table(kpe2: Lti, kvdc: Lti, params=None) -> dict:
    """μ̄ of each loop (its own design problem: paper's weights, loop plant re-linearised) at every check point,
    with the other loop open (the design assumption) and closed (the decentralised set as it runs)."""
    from plant import PlantParams, linearise, operating_point

    p = params or PlantParams()
    out = {}
    for name, kw in [("design point", dict(DESIGN_POINT))] + check_points(p):
        lin = linearise(p, operating_point(p, **kw))
        row = {}
        for loop, K, other in (("pe2", kpe2, kvdc), ("vdc", kvdc, kpe2)):
            for tag, o in (("other open", None), ("other closed", other)):
                P, *_ = upfc.design_problem(lin, loop, other=o)
                ana = _mu(P, K)
                row[f"{loop}, {tag}"] = ana.peak_upper if ana else float("inf")
        out[name] = row
    return out


def _mu(P: Lti, K: Lti) -> MuAnalysis | None:
    cl = lft_lower(P, K, 1, 1)
    if not cl.is_stable():
        return None
    return mu_analysis(cl, upfc.BLOCKS, omega=np.unique(np.concatenate([GRID, analysis_grid(cl, GRID[0], GRID[-1], 0)])))


def reduce_loop(P: Lti, K: Lti, full: MuAnalysis, target: int, accept, log=print, tune_seconds: float = 120.0):
    """Lowest order ≥ ``target`` whose reduced controller has μ̄ < 1 and passes ``accept(K)`` (the whole-loop
    check). Returns (K_r, its analysis, method, candidates)."""
    candidates = []
    tuning_grid = full.omega
    for order in range(target, K.n + 1):
        best = None
        for method in ("hankel", "balanced"):
            try:
                Kr = reduce_controller(K, order, method=method, slow=SLOW_POLE)
            except SynthesisError:
                continue
            ana = _mu(P, Kr)
            mu = ana.peak_upper if ana else float("inf")
            candidates.append((order, method, mu))
            log(f"    order {order:2d} {method:8s}: mu = {mu:.4f}")
            if ana and (best is None or mu < best[1].peak_upper):
                best = (Kr, ana, method)
            if ana and mu < 1 and accept(Kr):
                return Kr, ana, method, candidates
        if best is not None and tune_seconds > 0:
            Kt, _ = tune_fixed_order(P, best[0], upfc.BLOCKS, tuning_grid, dscales=full.dscales,
                                     time_limit=tune_seconds)
            ana = _mu(P, Kt)
            mu = ana.peak_upper if ana else float("inf")
            method = f"{best[2]}+tuned"
            candidates.append((order, method, mu))
            log(f"    order {order:2d} {method:8s}: mu = {mu:.4f}")
            if ana and mu < 1 and accept(Kt):
                return Kt, ana, method, candidates
    ana = _mu(P, K)
    return K, ana, "none (full order)", candidates


def design_loop(lin, loop: str, max_iter: int = 12, target_order: int | None = None, accept=lambda K: True,
                log=print, tune_seconds: float = 120.0) -> LoopDesign:
    """D–K design and reduction of one loop (other loop open)."""
    t0 = time.perf_counter()
    P, nmeas, ncon, blocks = upfc.design_problem(lin, loop)
    log(f"{loop}: D-K iteration ({P.n} plant states, blocks {list(blocks.sizes)})")
    dk = dk_iteration(P, nmeas, ncon, blocks, GRID, max_iter=max_iter, max_fit_order=4, fit_slack=1e-3,
                      stall_iters=3, fit_options={"weighting": FIT_WEIGHTING}, log=lambda it: log(
                          f"  iter {it.iteration:2d}: gamma {it.gamma:9.4f}  mu {it.mu_upper:8.4f}  "
                          f"(lower {it.mu_lower:.4f}) at {it.peak_omega:.3g} rad/s  K order {it.controller_order:2d}"
                          f"  D-fit orders {list(it.fit_orders)}  {it.seconds:5.2f} s {it.note}"))
    t1 = time.perf_counter()
    full = _mu(P, dk.K)
    target = PAPER_ORDERS[loop] if target_order is None else target_order
    log(f"{loop}: full order {dk.K.n}, mu = {full.peak_upper:.4f}; reducing (target order {target})")
    Kr, ana, method, cands = reduce_loop(P, dk.K, full, target, accept, log, tune_seconds)
    t2 = time.perf_counter()
    log(f"{loop}: reduced to order {Kr.n} by {method}, mu = {ana.peak_upper:.4f}")
    return LoopDesign(loop, dk.K, full, dk, Kr, ana, method, {"dk": t1 - t0, "reduction": t2 - t1}, cands)


def design(params=None, point: dict | None = None, loops=upfc.LOOPS, max_iter: int = 12, log=print,
           tune_seconds: float = 120.0, robustness: bool = False) -> Design:
    """Design both loops at ``point`` (default :data:`DESIGN_POINT`) and check the whole set."""
    t0 = time.perf_counter()
    point = dict(DESIGN_POINT if point is None else point)
    lin = _linearised(params, point)
    done: dict[str, LoopDesign] = {}
    order = [l for l in ("vdc", "pe2") if l in loops]
    for loop in order:
        other = {"pe2": "vdc", "vdc": "pe2"}[loop]

        def accept(K, loop=loop, other=other):
            if other not in done:
                return True       # the whole-loop check runs when both controllers exist
            ks = {loop: K, other: done[other].reduced}
            return all(v["stable"] for v in set_stability(ks["pe2"], ks["vdc"], params).values())

        done[loop] = design_loop(lin, loop, max_iter=max_iter, accept=accept, log=log, tune_seconds=tune_seconds)
    checks = {}
    if "pe2" in done and "vdc" in done:
        checks["stability_reduced"] = set_stability(done["pe2"].reduced, done["vdc"].reduced, params)
        checks["stability_full"] = set_stability(done["pe2"].full, done["vdc"].full, params)
        if robustness:
            checks["mu_table_reduced"] = robustness_table(done["pe2"].reduced, done["vdc"].reduced, params)
    return Design(point, done, checks, time.perf_counter() - t0)


def write(design_: Design, path: Path | str) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(design_.to_json(), indent=1))
    return path


def load(path: Path | str) -> dict:
    """The design JSON with every controller as an :class:`Lti` under ``<slot>_lti`` and ``<slot>_full_lti``."""
    data = json.loads(Path(path).read_text())
    for slot in ("kpe2", "kvdc"):
        if slot in data:
            e = data[slot]
            data[f"{slot}_lti"] = _lti(e)
            if "full" in e:
                data[f"{slot}_full_lti"] = _lti(e["full"])
    return data


def _lti(e) -> Lti:
    A = np.asarray(e["A"], float)
    n = A.shape[0] if A.size else 0
    return Lti(A.reshape(n, n), np.asarray(e["B"], float).reshape(n, 1), np.asarray(e["C"], float).reshape(1, n),
               np.asarray(e["D"], float).reshape(1, 1))
