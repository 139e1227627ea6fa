"""The paper's μ problem for the UPFC (spec §7): linearised plant, the two MISO loops, weights, Fig. 10.

Loops (decentralised, spec §7): ``pe2`` — ΔmB (pu) → ΔPe2 (pu); ``vdc`` — ΔδE (rad) → ΔVdc (pu). Both are taken
from the linearised plant with the damping controller closed as ΔmB = ΔmB_kpe2 − Kd(s)·Δω (spec §6); the other
loop is either open or closed with a given controller, and its remaining effect enters as the output
disturbance d through Wd.

Fig. 10 / eqs. (34)–(36), per loop, with G the loop's plant:

    u_p = u + w_u                   multiplicative input uncertainty, w_u = Δu·z_u
    y   = G·u_p + Wd·d              d: the other loop's effect and the reference (they enter e alike)
    e   = −(y + Wn·n)               what K sees: reference (0) − measurement, so u = K·e (sign inside K)
    z_p = Wp·y,  z_u = Wu·u,  z_c = Wc·u

Generalized plant inputs [d, w_u, n, u], outputs [z_p, z_u, z_c, e]; M = F_l(P, K) maps [d, w_u, n] to
[z_p, z_u, z_c], which is eq. (35) (entries Wd·Wp·S, Wu·T, Wc·Wn·K·S, …). Δ = blockdiag(ΔP, Δu, ΔC) of three
1×1 complex blocks, eq. (34), in that order (ΔP: z_p → d, Δu: z_u → w_u, ΔC: z_c → n).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .lti import Lti, append, from_control, lft_lower, select, static, tf
from .structure import BlockStructure

BLOCKS = BlockStructure.complex([1, 1, 1])
#: index of the actuator in the plant input u = [mE, δE, mB, δB] and of the measurement in [Pe2, Vdc]
LOOP_INPUT = {"pe2": 2, "vdc": 1}
LOOP_OUTPUT = {"pe2": "Pe2", "vdc": "Vdc"}
LOOPS = ("pe2", "vdc")


@dataclass(frozen=True)
class LoopWeights:
    """Weights of one loop (spec §7), as (numerator, denominator) coefficient lists or constants."""

    Wu: tuple
    Wp: tuple
    Wc: tuple
    Wd: float
    Wn: float

    def systems(self) -> dict[str, Lti]:
        return {"Wu": tf(*self.Wu), "Wp": tf(*self.Wp), "Wc": tf(*self.Wc), "Wd": static([[self.Wd]]),
                "Wn": static([[self.Wn]])}

    def as_dict(self) -> dict:
        return {"Wu": {"num": list(self.Wu[0]), "den": list(self.Wu[1])},
                "Wp": {"num": list(self.Wp[0]), "den": list(self.Wp[1])},
                "Wc": {"num": list(self.Wc[0]), "den": list(self.Wc[1])}, "Wd": self.Wd, "Wn": self.Wn}


#: The paper's weights (spec §7): Wp = (s/M + ωB)/(s + ωB·A) with A = 1e-4.
PAPER_WEIGHTS = {
    "pe2": LoopWeights(Wu=([3.0, 0.0], [50.0, 1.0]), Wp=([1 / 30, 0.4], [1.0, 1e-4 * 0.4]),
                       Wc=([0.3, 0.0], [0.1, 1.0]), Wd=0.1, Wn=0.05),
    "vdc": LoopWeights(Wu=([5.0, 0.0], [50.0, 1.0]), Wp=([1 / 100, 15.0], [1.0, 1e-4 * 15.0]),
                       Wc=([0.8, 0.0], [0.1, 1.0]), Wd=0.2, Wn=0.05),
}


def damping_lti() -> Lti:
    """Kd(s) = 536.0145·s(s+3.656)/((s+0.1)(s+4.5)), the shared damping controller (Δω pu → mB pu)."""
    from controllers.definitions import damping_system

    return from_control(damping_system())


def plant_with_damping(lin) -> Lti:
    """Linearised plant with the damping loop closed: inputs [ΔδE (rad), ΔmB_kpe2 (pu)], outputs [ΔPe2, ΔVdc]
    (pu); ΔmB = ΔmB_kpe2 − Kd·Δω, Δω in pu (spec §6, A11)."""
    rows = ("Pe2", "Vdc", "dw")
    C = np.array([lin.out_C[r] for r in rows])
    D = np.array([lin.out_D[r] for r in rows])
    B = lin.B
    # inputs [δE, mB_ext, v] with mB = mB_ext + v; outputs [Pe2, Vdc, dw]; close v = −Kd·dw
    Bi = np.column_stack([B[:, 1], B[:, 2], B[:, 2]])
    Di = np.column_stack([D[:, 1], D[:, 2], D[:, 2]])
    Pd = Lti(lin.A, Bi, C, Di)
    Kd = damping_lti()
    return lft_lower(Pd, Lti(Kd.A, Kd.B, -Kd.C, -Kd.D), 1, 1)


def loop_plant(lin, loop: str, other: Lti | None = None) -> Lti:
    """SISO plant of ``loop`` (``pe2`` or ``vdc``) with the damping loop closed; the other loop open
    (``other`` None) or closed with controller ``other`` (u_other = other·(0 − y_other))."""
    G2 = plant_with_damping(lin)                   # inputs [δE, mB], outputs [Pe2, Vdc]
    i_in = 1 if loop == "pe2" else 0
    i_out = 0 if loop == "pe2" else 1
    if other is None:
        return select(G2, [i_out], [i_in])
    j_in, j_out = 1 - i_in, 1 - i_out
    # close the other loop: u_j = other·(−y_j); keep input i and output i
    P = Lti(G2.A, G2.B[:, [i_in, j_in]], G2.C[[i_out, j_out]], G2.D[np.ix_([i_out, j_out], [i_in, j_in])])
    Kneg = Lti(other.A, other.B, -other.C, -other.D)
    return lft_lower(P, Kneg, 1, 1)


def generalized_plant(G: Lti, weights: LoopWeights) -> Lti:
    """Fig. 10 interconnection for a SISO loop plant G: inputs [d, w_u, n, u], outputs [z_p, z_u, z_c, e]."""
    W = weights.systems()
    Wp, Wu, Wc = W["Wp"], W["Wu"], W["Wc"]
    wd, wn = weights.Wd, weights.Wn
    ng, npw, nu, nc = G.n, Wp.n, Wu.n, Wc.n
    n = ng + npw + nu + nc
    A = np.zeros((n, n))
    B = np.zeros((n, 4))
    C = np.zeros((4, n))
    D = np.zeros((4, 4))
    g, p, u_, c = (slice(0, ng), slice(ng, ng + npw), slice(ng + npw, ng + npw + nu), slice(ng + npw + nu, n))
    # G driven by u_p = w_u + u  (inputs 1 and 3)
    A[g, g] = G.A
    B[g, 1] = G.B[:, 0]
    B[g, 3] = G.B[:, 0]
    # y = Cg x + Dg (w_u + u) + wd d
    y_C = np.zeros(n)
    y_C[g] = G.C[0]
    y_D = np.array([wd, G.D[0, 0], 0.0, G.D[0, 0]])
    # Wp on y
    A[p, p] = Wp.A
    A[p] += np.outer(Wp.B[:, 0], y_C)
    B[p] = np.outer(Wp.B[:, 0], y_D)
    C[0] = Wp.D[0, 0] * y_C
    C[0, p] += Wp.C[0]
    D[0] = Wp.D[0, 0] * y_D
    # Wu, Wc on u
    for row, Wx, sl in ((1, Wu, u_), (2, Wc, c)):
        A[sl, sl] = Wx.A
        B[sl, 3] = Wx.B[:, 0]
        C[row, sl] = Wx.C[0]
        D[row, 3] = Wx.D[0, 0]
    # e = −(y + wn n)
    C[3] = -y_C
    D[3] = -y_D - np.array([0.0, 0.0, wn, 0.0])
    return Lti(A, B, C, D)


def design_problem(lin, loop: str, weights: LoopWeights | None = None, other: Lti | None = None):
    """(generalized plant, nmeas=1, ncon=1, blocks) of ``loop`` at the linearisation ``lin``."""
    w = PAPER_WEIGHTS[loop] if weights is None else weights
    return generalized_plant(loop_plant(lin, loop, other), w), 1, 1, BLOCKS


def closed_loop(lin, kpe2: Lti | None, kvdc: Lti | None) -> Lti:
    """The whole linear loop (damping closed, each given controller closed with u = K·(r − y)):
    inputs [r_Pe2, r_Vdc] (pu), outputs [ΔPe2, ΔVdc] (pu). A missing controller leaves its loop open."""
    G2 = plant_with_damping(lin)                  # inputs [δE, mB], outputs [Pe2, Vdc]
    # generalized plant: inputs [r_pe2, r_vdc, u_mB, u_δE]; outputs [Pe2, Vdc, e_pe2, e_vdc]
    Bu = G2.B[:, [1, 0]]
    Du = G2.D[:, [1, 0]]
    n = G2.n
    B = np.hstack([np.zeros((n, 2)), Bu])
    C = np.vstack([G2.C, -G2.C])
    D = np.block([[np.zeros((2, 2)), Du], [np.eye(2), -Du]])
    P = Lti(G2.A, B, C, D)
    parts = [kpe2 if kpe2 is not None else static([[0.0]]), kvdc if kvdc is not None else static([[0.0]])]
    return lft_lower(P, append(*parts), 2, 2)


def electromechanical_damping(cl: Lti) -> tuple[float, float]:
    """(damping ratio, frequency Hz) of the closed-loop mode with the largest share in Δδ, Δω (states 0, 1)."""
    from plant import electromechanical_mode

    em = electromechanical_mode(cl.A)
    return float(em["damping_ratio"]), float(em["frequency_hz"])
