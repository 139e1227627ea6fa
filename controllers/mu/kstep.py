"""The verified K-step: an H∞ controller for a generalized plant, with every call guarded and every result checked.

Procedure (what slycot alone does not guarantee, measured on slycot 0.7.1):

1. Pre-check the standard assumptions and refuse, with a clear :class:`RankDeficientError`, a problem that
   violates them — slycot would hang or answer wrongly without an error instead:
   D12 full column rank and D21 full row rank (σ_min ≥ ``RANK_RTOL``·max(1, ‖D‖)); no invariant zero of
   (A, B2, C1, D12) or (A, B1, C2, D21) on the jω axis (|Re z| ≤ ``AXIS_RTOL``·max(1, |z|)); (A, B2)
   stabilisable and (C2, A) detectable. No regularisation is ever added silently: a caller that needs one adds
   it to its weights, where it is visible.
2. D22 is removed by a loop shift (design for D22 = 0, then K = K0(I + D22·K0)⁻¹: the same closed loop).
3. Bisect γ with sb10fd (fixed γ) in the guard's worker process under a time limit, from a finite upper γ
   (a verified controller's norm, or a γ raised until sb10fd succeeds). A γ counts as achieved only if its
   controller stabilises the closed loop and the recomputed ‖F_l(P, K)‖∞ ≤ γ(1 + ``VERIFY_RTOL``): sb10fd
   can return, without error, a controller below the optimum whose loop is unstable, and its success is not
   monotone in γ. The best verified controller is returned with its *recomputed* norm.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.linalg as la

from .errors import GuardTimeout, NumericalFailure, RankDeficientError, SynthesisError
from .guard import guarded
from .lti import Lti, lft_lower
from .norms import hinf_norm

RANK_RTOL = 1e-7
AXIS_RTOL = 1e-9
VERIFY_RTOL = 1e-6
STAB_TOL = 1e-12


@dataclass
class KStepResult:
    K: Lti
    gamma: float                  # recomputed ‖F_l(P, K)‖∞ of the returned controller
    closed_loop: Lti
    tried: list = field(default_factory=list)   # (γ, outcome) for every sb10fd call

    @property
    def order(self) -> int:
        return self.K.n


def _parts(P: Lti, nmeas: int, ncon: int):
    nz, nw = P.nout - nmeas, P.nin - ncon
    if nz < ncon or nw < nmeas or nz < 0 or nw < 0:
        raise RankDeficientError(
            f"H∞ problem has {nz} performance outputs for {ncon} controls and {nw} exogenous inputs for "
            f"{nmeas} measurements: D12 cannot have full column rank or D21 full row rank")
    return (P.B[:, :nw], P.B[:, nw:], P.C[:nz], P.C[nz:],
            P.D[:nz, :nw], P.D[:nz, nw:], P.D[nz:, :nw], P.D[nz:, nw:])


def invariant_zeros(A, B, C, D) -> np.ndarray:
    """Finite invariant zeros of (A, B, C, D) (slycot ab08nd, any shape)."""
    import slycot

    n, m, p = A.shape[0], B.shape[1], C.shape[0]
    if n == 0:
        return np.zeros(0, complex)
    out = slycot.ab08nd(n, m, p, A, B, C, D)
    nu, Af, Bf = out[0], out[-2], out[-1]
    if nu == 0:
        return np.zeros(0, complex)
    return la.eigvals(Af[:nu, :nu], Bf[:nu, :nu])


def _require_full_rank(name: str, D: np.ndarray, rank: int, scale: float, remedy: str) -> None:
    """Raise :class:`RankDeficientError` unless ``D`` has ``rank`` singular values above RANK_RTOL * scale."""
    sv = np.linalg.svd(D, compute_uv=False)
    if sv.size < rank or sv[-1] < RANK_RTOL * scale:
        raise RankDeficientError(
            f"{name} ({D.shape[0]}x{D.shape[1]}) is rank-deficient: smallest singular value "
            f"{(sv[-1] if sv.size else 0):.3g} < {RANK_RTOL:g}·{scale:.3g}. {remedy}")


def check_assumptions(P: Lti, nmeas: int, ncon: int) -> None:
    """Raise :class:`RankDeficientError` naming the violated H∞ assumption."""
    B1, B2, C1, C2, D11, D12, D21, D22 = _parts(P, nmeas, ncon)
    scale = max(1.0, float(np.linalg.norm(P.D, 2)))
    _require_full_rank("D12", D12, ncon, scale, "Every control input needs a direct path to a performance output "
                                                "(a proper, non-strictly-proper control weight).")
    _require_full_rank("D21", D21, nmeas, scale, "Every measurement needs direct noise (a non-zero noise weight).")
    for name, zs in (("(A, B2, C1, D12)", invariant_zeros(P.A, B2, C1, D12)),
                     ("(A, B1, C2, D21)", invariant_zeros(P.A, B1, C2, D21))):
        on_axis = zs[np.abs(zs.real) <= AXIS_RTOL * np.maximum(1.0, np.abs(zs))]
        if on_axis.size:
            raise RankDeficientError(
                f"{name} has invariant zero(s) on the jω axis at {np.round(on_axis, 12)}: the H∞ problem is "
                "singular (typically a weight with a pole at s = 0; move it to s = −ε).")
    lam = la.eigvals(P.A) if P.n else np.zeros(0)
    n = P.n
    for l in lam[lam.real >= -AXIS_RTOL * np.maximum(1.0, np.abs(lam))]:
        if np.linalg.matrix_rank(np.hstack([P.A - l * np.eye(n), B2]), tol=1e-9 * max(1, abs(l))) < n:
            raise RankDeficientError(f"(A, B2) is not stabilisable: mode {l:.4g} cannot be moved by the controls")
        if np.linalg.matrix_rank(np.vstack([P.A - l * np.eye(n), C2]), tol=1e-9 * max(1, abs(l))) < n:
            raise RankDeficientError(f"(C2, A) is not detectable: mode {l:.4g} is invisible to the measurements")


def loop_shift(K0: Lti, D22: np.ndarray) -> Lti:
    """K = K0(I + D22·K0)⁻¹: the controller for a plant with feed-through D22 from one designed for D22 = 0."""
    if not np.any(D22):
        return K0
    R = np.eye(K0.nout) + K0.D @ D22
    RiC, RiD = np.linalg.solve(R, K0.C), np.linalg.solve(R, K0.D)
    return Lti(K0.A - K0.B @ D22 @ RiC, K0.B @ (np.eye(K0.nin) - D22 @ RiD), RiC, RiD)


def _candidate(P0: Lti, P: Lti, nmeas: int, ncon: int, gamma: float, timeout: float):
    """sb10fd at γ, then verify; returns (K, closed loop, achieved norm) or a failure reason string."""
    try:
        Ak, Bk, Ck, Dk, _ = guarded("sb10fd", P0.A, P0.B, P0.C, P0.D, ncon, nmeas, gamma, timeout=timeout)
    except GuardTimeout:
        return "timeout"
    except NumericalFailure as exc:
        return f"sb10fd failed ({str(exc).split(':')[-1].strip()[:60]})"
    K0 = Lti(Ak, Bk, Ck, Dk)
    if not np.all(np.isfinite(Ak)) or not np.all(np.isfinite(Dk)):
        return "non-finite controller"
    K = loop_shift(K0, P.D[-nmeas:, -ncon:])
    try:
        cl = lft_lower(P, K, nmeas, ncon)
    except np.linalg.LinAlgError:
        return "ill-posed loop"
    lam = cl.poles()
    if lam.size and np.max(lam.real) >= -STAB_TOL * max(1.0, float(np.max(np.abs(lam)))):
        return "closed loop unstable"
    g, _ = hinf_norm(cl, timeout=timeout)
    if not np.isfinite(g) or g > gamma * (1 + VERIFY_RTOL) + 1e-12:
        return f"achieved {g:.6g} > gamma"
    return K, cl, g


def hinf_synthesis(P: Lti, nmeas: int, ncon: int, gamma_max: float | None = None, rtol: float = 1e-3,
                   gamma_min: float = 0.0, timeout: float = 10.0, max_calls: int = 60,
                   check: bool = True, backoff: float = 0.0, incumbent: Lti | None = None) -> KStepResult:
    """Verified (near-)optimal H∞ controller for ``P`` (inputs [w, u], outputs [z, y]).

    ``gamma_max``: a γ known to be achievable (e.g. the norm a previous controller reaches on this plant); if not
    given, γ starts at 1 and grows ×10 until a verified controller appears (at most 1e8). The bisection stops when
    the verified upper γ is within ``rtol`` (relative) of the largest failed γ. Raises :class:`SynthesisError`
    if no controller can be verified.
    """
    if check:
        check_assumptions(P, nmeas, ncon)
    P0 = Lti(P.A, P.B, P.C, np.vstack([P.D[:-nmeas], np.hstack([P.D[-nmeas:, :-ncon], np.zeros((nmeas, ncon))])]))
    tried = []
    best = None
    calls = 0

    def attempt(g):
        nonlocal calls
        calls += 1
        r = _candidate(P0, P, nmeas, ncon, g, timeout)
        tried.append((g, r if isinstance(r, str) else f"ok {r[2]:.6g}"))
        return r

    hi = gamma_max if gamma_max is not None and np.isfinite(gamma_max) else None
    if hi is None:
        g = 1.0
        while g <= 1e8 and calls < max_calls:
            r = attempt(g)
            if not isinstance(r, str):
                best, hi = r, r[2]
                break
            g *= 10.0
        if best is None:
            raise SynthesisError(f"no verified H∞ controller up to γ = 1e8 ({tried[-1][1] if tried else 'no call'})")
        lo = max(gamma_min, hi / 10.0 if g > 1.0 else gamma_min)
    else:
        r = attempt(hi * (1 + 1e-9))
        if not isinstance(r, str):
            best, hi = r, min(hi, r[2])
        elif incumbent is not None:
            cl = lft_lower(P, incumbent, nmeas, ncon)
            g, _ = hinf_norm(cl, timeout=timeout)
            if not np.isfinite(g):
                raise SynthesisError("the incumbent controller does not stabilise the plant")
            best, hi = (incumbent, cl, g), g
            tried.append((g, "incumbent"))
        else:
            # the given γ is not reproduced by sb10fd: search upwards
            g = hi
            while best is None and calls < max_calls and g < 1e8:
                g *= 1.5
                r = attempt(g)
                if not isinstance(r, str):
                    best, hi = r, r[2]
            if best is None:
                raise SynthesisError(f"no verified H∞ controller near γ = {gamma_max:.6g} ({tried[-1][1]})")
        lo = gamma_min
    lo = max(lo, 0.0)
    while calls < max_calls and hi - lo > rtol * hi:
        mid = np.sqrt(lo * hi) if lo > 0 else 0.5 * hi
        mid = max(mid, lo + 0.25 * (hi - lo)) if lo > 0 else mid
        r = attempt(mid)
        if isinstance(r, str):
            lo = mid
        else:
            best = r
            hi = min(mid, r[2])
    if backoff > 0:
        # a slightly suboptimal γ gives a better-conditioned controller (the optimum's central controller has
        # states heading to infinity); keep it only if it verifies
        r = attempt(hi * (1 + backoff))
        if not isinstance(r, str):
            best = r
    K, cl, g = best
    return KStepResult(K=K, gamma=g, closed_loop=cl, tried=tried)
