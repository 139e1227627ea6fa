"""Model reduction: optimal Hankel-norm approximation (Glover 1984) and balanced truncation.

slycot has balanced truncation (ab09ad) but no Hankel-norm approximation; both are written here on one
square-root balanced realisation (Cholesky factors of the Gramians from slycot's sb03od, Hammarling's method).

For a stable G with Hankel singular values σ1 ≥ … ≥ σn and σ_k > σ_{k+1}:
- :func:`hankel_norm_approx` returns a stable G_h of McMillan degree k with ‖G − G_h‖_H = σ_{k+1} (optimal) and,
  with Glover's constant term, σ_{k+1} ≤ ‖G − G_h‖∞ ≤ σ_{k+1} + Σ(distinct σ_j, j > k + r).
- :func:`balanced_truncation` returns G_b with σ_{k+1} ≤ ‖G − G_b‖∞ ≤ 2·Σ(distinct discarded σ).

Controllers are rarely stable enough for that: :func:`reduce_controller` first splits off the poles slower than
``slow`` rad/s (integrators, the near-integrators a D–K controller inherits from the performance weight, any
unstable pole), keeps them exactly, reduces the rest, and by default keeps the full controller's feed-through.
"""
from __future__ import annotations

import numpy as np
import scipy.linalg as la

from .errors import SynthesisError
from .lti import Lti, parallel, static

HSV_RTOL = 1e-12   # states with σ_i < HSV_RTOL·σ_1 are non-minimal and dropped before any reduction
MULT_RTOL = 1e-8   # σ_i within MULT_RTOL (relative) of σ_{k+1} count as repeated


def additive_split(G: Lti, select) -> tuple[Lti, Lti]:
    """G = G1 + G2 with G1 holding the poles where ``select(λ)`` is true; G2 gets the feed-through.

    Ordered real Schur form, then a Sylvester equation decouples the two diagonal blocks.
    """
    if G.n == 0:
        return static(np.zeros_like(G.D)), G
    T, U, k = la.schur(G.A, output="real", sort=lambda re, im: bool(select(complex(re, im))))
    n = G.n
    if k == 0:
        return Lti(np.zeros((0, 0)), np.zeros((0, G.nin)), np.zeros((G.nout, 0)), np.zeros_like(G.D)), G
    if k == n:
        return Lti(G.A, G.B, G.C, np.zeros_like(G.D)), Lti(np.zeros((0, 0)), np.zeros((0, G.nin)),
                                                           np.zeros((G.nout, 0)), G.D)
    T11, T12, T22 = T[:k, :k], T[:k, k:], T[k:, k:]
    X = la.solve_sylvester(T11, -T22, -T12)
    Bt = U.T @ G.B
    Ct = G.C @ U
    B1 = Bt[:k] - X @ Bt[k:]
    B2 = Bt[k:]
    C1 = Ct[:, :k]
    C2 = Ct[:, :k] @ X + Ct[:, k:]
    return Lti(T11, B1, C1, np.zeros_like(G.D)), Lti(T22, B2, C2, G.D)


def stable_antistable(G: Lti) -> tuple[Lti, Lti]:
    """(stable part with the feed-through, antistable part) of a system without jω-axis poles."""
    anti, stable = additive_split(G, lambda l: l.real > 0)
    return stable, anti


def _gramian_factor(A, B, trans: str) -> np.ndarray:
    """Factor L with L·Lᵀ = a Gramian: controllability (A P + P Aᵀ + B Bᵀ = 0) for trans='T' with B (n×m);
    observability (Aᵀ Q + Q A + Cᵀ C = 0) for trans='N' with B = C (p×n). slycot sb03od (Hammarling)."""
    import slycot

    n = A.shape[0]
    if trans == "T":
        if B.shape[1] > n:                     # B·Bᵀ = Rᵀ·R with Bᵀ = Q·R: an n×n factor carries the same Gramian
            B = np.linalg.qr(B.T, mode="r").T
        m = B.shape[1]
        Bp = np.zeros((n, n))
        Bp[:, :m] = B
        U, scale, _ = slycot.sb03od(n, m, A.copy(), np.zeros((n, n)), Bp, "C", trans="T")
        return U / scale                       # P = U·Uᵀ
    if B.shape[0] > n:
        B = np.linalg.qr(B, mode="r")
    p = B.shape[0]
    Cp = np.zeros((n, n))
    Cp[:p] = B
    U, scale, _ = slycot.sb03od(n, p, A.copy(), np.zeros((n, n)), Cp, "C", trans="N")
    return U.T / scale                         # Q = Uᵀ·U = L·Lᵀ with L = Uᵀ


def hankel_singular_values(G: Lti) -> np.ndarray:
    """Hankel singular values of a stable system, descending."""
    return balanced_realisation(G, drop_nonminimal=False)[1]


def balanced_realisation(G: Lti, drop_nonminimal: bool = True) -> tuple[Lti, np.ndarray]:
    """Square-root balanced realisation (Gramians equal and diagonal) and its Hankel singular values.

    With ``drop_nonminimal`` states with σ_i < ``HSV_RTOL``·σ_1 are removed (a minimal realisation).
    """
    if G.n == 0:
        return G, np.zeros(0)
    if not G.is_stable():
        raise SynthesisError("balanced realisation needs a stable system (split off slow/unstable poles first)")
    Lc = _gramian_factor(G.A, G.B, "T")
    Lo = _gramian_factor(G.A, G.C, "N")
    W, s, Vt = np.linalg.svd(Lo.T @ Lc)
    if drop_nonminimal:
        keep = s > HSV_RTOL * s[0] if s[0] > 0 else np.zeros(s.size, bool)
    else:
        keep = s > 0
    r = int(np.sum(keep))
    if r == 0:
        return static(G.D), s
    si = 1.0 / np.sqrt(s[:r])
    T = Lc @ Vt[:r].T * si               # n × r
    Ti = (si[:, None] * W[:, :r].T) @ Lo.T   # r × n
    return Lti(Ti @ G.A @ T, Ti @ G.B, G.C @ T, G.D), (s if not drop_nonminimal else s[:r])


def balanced_truncation(G: Lti, order: int) -> Lti:
    """Balanced truncation of a stable system to ``order`` states (feed-through unchanged)."""
    Gb, s = balanced_realisation(G)
    k = min(order, Gb.n)
    return Lti(Gb.A[:k, :k], Gb.B[:k], Gb.C[:, :k], Gb.D)


def _hankel_step(Gb: Lti, s: np.ndarray, k: int) -> tuple[Lti, int]:
    """Glover's all-pass construction on a balanced minimal realisation; returns (Ĝ with k stable and
    n − k − r antistable poles, r)."""
    n = Gb.n
    sigma = s[k]
    rep = np.abs(s - sigma) <= MULT_RTOL * s[0]
    r = int(np.sum(rep))
    idx1 = np.where(~rep)[0]
    idx2 = np.where(rep)[0]
    perm = np.concatenate([idx1, idx2])
    A = Gb.A[np.ix_(perm, perm)]
    B = Gb.B[perm]
    C = Gb.C[:, perm]
    m = n - r
    A11, B1, B2, C1, C2 = A[:m, :m], B[:m], B[m:], C[:, :m], C[:, m:]
    S1 = s[idx1]
    # U with B2 = −C2ᵀ·U (exists for a balanced realisation: B2·B2ᵀ = C2ᵀ·C2 on a repeated singular value)
    U = -C2 @ np.linalg.pinv(B2.T)
    Gam = S1[:, None] ** 2 - sigma ** 2 * np.eye(m) * 0 - sigma ** 2   # diag(σ_i² − σ²) as a column scale
    Gam = np.diag(S1 ** 2 - sigma ** 2)
    Gi = np.diag(1.0 / (S1 ** 2 - sigma ** 2))
    Ah = Gi @ (sigma ** 2 * A11.T + (S1[:, None] * A11 * S1[None, :]) - sigma * C1.T @ U @ B1.T)
    Bh = Gi @ (S1[:, None] * B1 + sigma * C1.T @ U)
    Ch = C1 * S1[None, :] + sigma * U @ B1.T
    Dh = Gb.D - sigma * U
    del Gam
    return Lti(Ah, Bh, Ch, Dh), r


def _optimal_constant(F: Lti) -> np.ndarray:
    """Glover's constant D0 for a stable strictly proper F: ‖F − D0‖∞ ≤ Σ(distinct Hankel singular values).

    Repeated optimal Hankel approximations that drop the smallest singular value each time (each error is
    all-pass with that magnitude) end at a constant.
    """
    G = Lti(F.A, F.B, F.C, np.zeros_like(F.D))
    while G.n:
        Gb, s = balanced_realisation(G)
        if Gb.n == 0:
            return Gb.D
        k = Gb.n - 1
        # the smallest distinct value and its multiplicity
        while k > 0 and abs(s[k - 1] - s[-1]) <= MULT_RTOL * s[0]:
            k -= 1
        Gh, r = _hankel_step(Gb, s, k)
        G = Gh          # k stable poles, no antistable part (n − k − r = 0)
    return G.D


def hankel_norm_approx(G: Lti, order: int, constant: str = "glover") -> Lti:
    """Optimal Hankel-norm approximation of a stable system with McMillan degree ``order``.

    ``constant``: ``"glover"`` adds the constant that bounds the H∞ error by σ_{k+1} + Σ(distinct σ_j, j > k+r);
    ``"keep"`` keeps G's own feed-through (the choice for controllers: it preserves the algebraic loop gain).
    """
    Gb, s = balanced_realisation(G)
    if order >= Gb.n:
        return Gb
    if order < 0:
        raise ValueError("order must be >= 0")
    k = order
    # approximation order k requires σ_k > σ_{k+1}: step down to the start of a repeated group
    while k > 0 and abs(s[k - 1] - s[k]) <= MULT_RTOL * s[0]:
        k -= 1
    Gh, r = _hankel_step(Gb, s, k)
    stable, anti = stable_antistable(Gh)
    if constant == "glover":
        if anti.n:
            # F(s) antistable: F(−s) = −C(sI + A)⁻¹B is stable with the same Hankel singular values
            Fm = Lti(-anti.A, anti.B, -anti.C, np.zeros_like(anti.D))
            stable = Lti(stable.A, stable.B, stable.C, stable.D + _optimal_constant(Fm))
    elif constant == "keep":
        stable = Lti(stable.A, stable.B, stable.C, G.D)
    else:
        raise ValueError("constant must be 'glover' or 'keep'")
    return stable


def reduce_controller(K: Lti, order: int, method: str = "hankel", slow: float = 1e-2,
                      keep_feedthrough: bool = True) -> Lti:
    """Reduce a controller to ``order`` states, keeping its slow/unstable part (poles with Re λ > −``slow``
    rad/s) exactly; ``method`` is ``"hankel"`` or ``"balanced"``."""
    slow_part, fast = additive_split(K, lambda l: l.real > -slow)
    k = order - slow_part.n
    if k < 0:
        raise SynthesisError(f"the controller has {slow_part.n} poles slower than {slow:g} rad/s; "
                             f"order {order} cannot keep them")
    if method == "hankel":
        red = hankel_norm_approx(fast, k, constant="keep" if keep_feedthrough else "glover")
    elif method == "balanced":
        red = balanced_truncation(fast, k)
    else:
        raise ValueError("method must be 'hankel' or 'balanced'")
    out = parallel(slow_part, red) if slow_part.n else red
    if keep_feedthrough:
        out = Lti(out.A, out.B, out.C, K.D)
    return out
