"""A small continuous-time state-space type and the operations the μ toolchain needs.

``Lti`` holds float ``A, B, C, D`` arrays (no names, no sampling time). It is deliberately lighter than
``control.StateSpace``: the D–K loop forms hundreds of interconnections and frequency responses, and plain
arrays keep that fast and explicit. Convert with :func:`to_control` / :func:`from_control` at the edges.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg as la


@dataclass(frozen=True)
class Lti:
    """x' = A x + B u, y = C x + D u (continuous time)."""

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray

    def __post_init__(self):
        A = np.atleast_2d(np.asarray(self.A, dtype=float))
        D = np.atleast_2d(np.asarray(self.D, dtype=float))
        n = A.shape[0] if A.size else 0
        B = np.asarray(self.B, dtype=float).reshape(n, D.shape[1])
        C = np.asarray(self.C, dtype=float).reshape(D.shape[0], n)
        A = A.reshape(n, n)
        object.__setattr__(self, "A", A)
        object.__setattr__(self, "B", B)
        object.__setattr__(self, "C", C)
        object.__setattr__(self, "D", D)

    @property
    def n(self) -> int:
        return self.A.shape[0]

    @property
    def nin(self) -> int:
        return self.D.shape[1]

    @property
    def nout(self) -> int:
        return self.D.shape[0]

    def poles(self) -> np.ndarray:
        return la.eigvals(self.A) if self.n else np.zeros(0, complex)

    def is_stable(self, margin: float = 0.0) -> bool:
        """All poles strictly left of ``-margin`` (a system without states is stable)."""
        return bool(self.n == 0 or np.max(self.poles().real) < -margin)

    def __call__(self, s):
        """Transfer matrix at one complex point ``s``."""
        if self.n == 0:
            return self.D.astype(complex)
        return self.C @ np.linalg.solve(s * np.eye(self.n) - self.A, self.B) + self.D


def static(D) -> Lti:
    """A constant gain matrix as a system without states."""
    D = np.atleast_2d(np.asarray(D, dtype=float))
    return Lti(np.zeros((0, 0)), np.zeros((0, D.shape[1])), np.zeros((D.shape[0], 0)), D)


def tf(num, den) -> Lti:
    """SISO transfer function (coefficients, highest power first) in observable canonical form.

    Requires ``len(num) <= len(den)`` (proper). Leading zeros of ``num`` are allowed.
    """
    num = np.trim_zeros(np.atleast_1d(np.asarray(num, dtype=float)), "f")
    den = np.trim_zeros(np.atleast_1d(np.asarray(den, dtype=float)), "f")
    if num.size == 0:
        num = np.zeros(1)
    if num.size > den.size:
        raise ValueError("improper transfer function: numerator degree above denominator degree")
    num, den = num / den[0], den / den[0]
    n = den.size - 1
    num = np.concatenate([np.zeros(n + 1 - num.size), num])
    d = num[0]
    if n == 0:
        return static([[d]])
    r = num[1:] - d * den[1:]
    A = np.zeros((n, n))
    A[:, 0] = -den[1:]
    A[:-1, 1:] = np.eye(n - 1)
    return Lti(A, r.reshape(n, 1), np.eye(1, n), [[d]])


def zpk(zeros, poles, gain) -> Lti:
    """SISO system from zeros, poles and a gain (k·Π(s − z)/Π(s − p)); complex roots must come in pairs."""
    return tf(gain * np.real(np.poly(zeros)) if len(zeros) else [gain], np.real(np.poly(poles)))


def series(*systems: Lti) -> Lti:
    """``series(G1, G2, G3)`` is the system G3·G2·G1 (signal goes through G1 first)."""
    out = systems[0]
    for g in systems[1:]:
        if g.nin != out.nout:
            raise ValueError(f"series: {out.nout} outputs feed a system with {g.nin} inputs")
        A = np.block([[out.A, np.zeros((out.n, g.n))], [g.B @ out.C, g.A]])
        B = np.vstack([out.B, g.B @ out.D])
        C = np.hstack([g.D @ out.C, g.C])
        out = Lti(A, B, C, g.D @ out.D)
    return out


def append(*systems: Lti) -> Lti:
    """Block-diagonal stacking: inputs and outputs of each system side by side."""
    return Lti(
        la.block_diag(*[g.A for g in systems]) if any(g.n for g in systems) else np.zeros((0, 0)),
        _block_diag_rect([g.B for g in systems]),
        _block_diag_rect([g.C for g in systems]),
        _block_diag_rect([g.D for g in systems]),
    )


def parallel(g1: Lti, g2: Lti) -> Lti:
    """g1 + g2 (same inputs, outputs added)."""
    s = append(g1, g2)
    m, p = g1.nin, g1.nout
    return Lti(s.A, s.B @ np.vstack([np.eye(m), np.eye(m)]), np.hstack([np.eye(p), np.eye(p)]) @ s.C,
               g1.D + g2.D)


def scale_io(g: Lti, out_gain=None, in_gain=None) -> Lti:
    """diag(out_gain)·g·diag(in_gain) with constant gains (vectors or matrices)."""
    Lo = np.eye(g.nout) if out_gain is None else _as_matrix(out_gain)
    Ri = np.eye(g.nin) if in_gain is None else _as_matrix(in_gain)
    return Lti(g.A, g.B @ Ri, Lo @ g.C, Lo @ g.D @ Ri)


def select(g: Lti, outputs=None, inputs=None) -> Lti:
    """Sub-system with the given output and input index lists."""
    o = slice(None) if outputs is None else list(outputs)
    i = slice(None) if inputs is None else list(inputs)
    return Lti(g.A, g.B[:, i], g.C[o, :], g.D[o][:, i])


def inverse(g: Lti) -> Lti:
    """Inverse of a square system with invertible D."""
    Di = np.linalg.inv(g.D)
    return Lti(g.A - g.B @ Di @ g.C, g.B @ Di, -Di @ g.C, Di)


def lft_lower(P: Lti, K: Lti, nmeas: int, ncon: int) -> Lti:
    """Lower LFT F_l(P, K): P's last ``nmeas`` outputs feed K, K's outputs drive P's last ``ncon`` inputs.

    Handles D22 ≠ 0 exactly; raises ``ZeroDivisionError``-free ``np.linalg.LinAlgError`` if I − D22·Dk is singular
    (an ill-posed algebraic loop).
    """
    nz, nw = P.nout - nmeas, P.nin - ncon
    if K.nin != nmeas or K.nout != ncon:
        raise ValueError(f"lft_lower: K is {K.nout}x{K.nin}, expected {ncon}x{nmeas}")
    B1, B2 = P.B[:, :nw], P.B[:, nw:]
    C1, C2 = P.C[:nz], P.C[nz:]
    D11, D12 = P.D[:nz, :nw], P.D[:nz, nw:]
    D21, D22 = P.D[nz:, :nw], P.D[nz:, nw:]
    R = np.eye(nmeas) - D22 @ K.D
    Rt = np.eye(ncon) - K.D @ D22
    Ri_C2 = np.linalg.solve(R, np.hstack([C2, D21, D22 @ K.C]))   # R⁻¹[C2, D21, D22·Ck]
    Rti = np.linalg.solve(Rt, np.hstack([K.D @ C2, K.D @ D21, K.C]))  # R̃⁻¹[Dk·C2, Dk·D21, Ck]
    n = P.n
    RC2, RD21, RD22Ck = Ri_C2[:, :n], Ri_C2[:, n:n + nw], Ri_C2[:, n + nw:]
    TC2, TD21, TCk = Rti[:, :n], Rti[:, n:n + nw], Rti[:, n + nw:]
    A = np.block([[P.A + B2 @ TC2, B2 @ TCk], [K.B @ RC2, K.A + K.B @ RD22Ck]])
    B = np.vstack([B1 + B2 @ TD21, K.B @ RD21])
    C = np.hstack([C1 + D12 @ TC2, D12 @ TCk])
    D = D11 + D12 @ TD21
    return Lti(A, B, C, D)


def feedback_negative(G: Lti, K: Lti) -> Lti:
    """Closed loop u = r − K·y around y = G·u: the map from r to y."""
    # Generalized plant with inputs [r, v], u = r − v, outputs [y, y]; K closes y → v.
    P = Lti(G.A, np.hstack([G.B, -G.B]), np.vstack([G.C, G.C]), np.block([[G.D, -G.D], [G.D, -G.D]]))
    return lft_lower(P, K, G.nout, G.nin)


def freqresp(g: Lti, omega) -> np.ndarray:
    """Frequency response G(jω) as a complex array of shape (len(omega), nout, nin).

    Uses the eigendecomposition of A when its eigenvector matrix is well conditioned (cond < 1e4: then
    G(jω) = C·V·(jω − Λ)⁻¹·V⁻¹·B + D costs O(n) per frequency), else Hessenberg form and one solve per frequency.
    """
    omega = np.atleast_1d(np.asarray(omega, dtype=float))
    if g.n == 0:
        return np.broadcast_to(g.D.astype(complex), (omega.size,) + g.D.shape).copy()
    lam, V = np.linalg.eig(g.A)
    if np.linalg.cond(V) < 1e4:
        CV = g.C @ V
        ViB = np.linalg.solve(V, g.B.astype(complex))
        s = 1j * omega[:, None] - lam[None, :]
        return np.einsum("pk,wk,km->wpm", CV, 1.0 / s, ViB) + g.D[None]
    # A Hessenberg form keeps the repeated solves accurate when A mixes very slow and very fast poles.
    H, Q = la.hessenberg(g.A, calc_q=True)
    Bq, Cq = Q.T @ g.B, g.C @ Q
    eye = np.eye(g.n)
    M = 1j * omega[:, None, None] * eye[None] - H[None]
    X = np.linalg.solve(M, np.broadcast_to(Bq.astype(complex), (omega.size,) + Bq.shape))
    return Cq[None] @ X + g.D[None]


def to_control(g: Lti):
    """python-control ``StateSpace`` of ``g``."""
    import control

    return control.ss(g.A, g.B, g.C, g.D)


def from_control(sys) -> Lti:
    """``Lti`` from a python-control ``StateSpace`` or ``TransferFunction``."""
    import control

    s = control.ss(sys)
    return Lti(s.A, s.B, s.C, s.D)


def dcgain(g: Lti) -> np.ndarray:
    return g(0.0).real


def _as_matrix(x) -> np.ndarray:
    x = np.asarray(x, dtype=float)
    return np.diag(x) if x.ndim == 1 else x


def _block_diag_rect(mats) -> np.ndarray:
    rows = sum(m.shape[0] for m in mats)
    cols = sum(m.shape[1] for m in mats)
    out = np.zeros((rows, cols))
    r = c = 0
    for m in mats:
        out[r:r + m.shape[0], c:c + m.shape[1]] = m
        r += m.shape[0]
        c += m.shape[1]
    return out
