"""Closed-form linearisation (spec §4): the Heffron-Phillips constants K1...K9 and the UPFC input constants.

Every quantity of the network solve is differentiated by hand with respect to the seven variables
z = [δ, E'q, Vdc, mE, δE, mB, δB]; each derivative is carried as a complex vector over z (forward mode, no
numerical differencing). The source phasors' derivatives are simple: ∂Vb/∂δ = -j Vb, ∂V_E/∂δ = -j V_E (angles
from the infinite bus), ∂V_E/∂δE = j V_E, ∂V_E/∂mE = (Vdc/2) e^{jφE}, ∂V_E/∂Vdc = V_E/Vdc, and likewise for V_B;
everything downstream is a linear map or a product. Names (seed eqs. 9-14):
ΔPe = K1 Δδ + K2 ΔE'q + Kpd ΔVdc + Kpe ΔmE + Kpde ΔδE + Kpb ΔmB + Kpdb ΔδB,
ΔEq with (K4, K3, Kqd, Kqe, Kqde, Kqb, Kqdb) (K3 := ∂Eq/∂E'q), ΔVt with (K5, K6, Kvd, Kve, ...),
dΔVdc/dt = K7 Δδ + K8 ΔE'q - K9 ΔVdc + Kce ΔmE + Kcde ΔδE + Kcb ΔmB + Kcdb ΔδB, and the Pe2 row
(Kp2d, Kp2q, Kp2v, Kp2e, Kp2de, Kp2b, Kp2db).
"""
from __future__ import annotations

import cmath
import math
from dataclasses import dataclass

import numpy as np

from .model import PlantModel, PlantOutputs, converter_power, source_phasors
from .network import NetworkCoefficients
from .params import PlantParams

Z_DELTA, Z_EQP, Z_VDC, Z_ME, Z_DELTAE, Z_MB, Z_DELTAB = range(7)
STATE_NAMES = ("delta", "dw", "Eqp", "Efd", "Vdc")
INPUT_NAMES = ("mE", "deltaE", "mB", "deltaB")
K_KEYS = ("K1", "K2", "K3", "K4", "K5", "K6", "K7", "K8", "K9", "Kpd", "Kpe", "Kpde", "Kpb", "Kpdb", "Kqd", "Kqe",
          "Kqde", "Kqb", "Kqdb", "Kvd", "Kve", "Kvde", "Kvb", "Kvdb", "Kce", "Kcde", "Kcb", "Kcdb")


@dataclass(frozen=True)
class Gradients:
    """∂(quantity)/∂z for z = [δ, E'q, Vdc, mE, δE, mB, δB], each a real vector of length 7."""

    Pe: np.ndarray
    Eq: np.ndarray
    Vt: np.ndarray
    Pe2: np.ndarray
    dVdc_dt: np.ndarray


def gradients(params: PlantParams, op) -> Gradients:
    """Analytic derivatives of Pe, Eq, |Vt|, Pe2 and dVdc/dt at the operating point ``op``."""
    p = params
    c = NetworkCoefficients(p)
    delta, _, Eqp, _, Vdc = op.x0
    mE, deltaE, mB, deltaB = op.u0
    src = source_phasors(p, op.Vb, delta, Vdc, mE, deltaE, mB, deltaB)
    model = PlantModel(p, op)
    _, net = model.solve(op.x0, op.u0)

    unit = lambda k: np.eye(7, dtype=complex)[k]  # noqa: E731
    rotor = p.angle_reference == "infinite-bus"
    phase_E = src.V_E / mE if mE != 0 else 0.5 * Vdc * _unit_phasor(p, delta, deltaE)
    phase_B = src.V_B / mB if mB != 0 else 0.5 * Vdc * _unit_phasor(p, delta, deltaB)
    dVb = -1j * src.Vb * unit(Z_DELTA)
    dVE = src.V_E / Vdc * unit(Z_VDC) + phase_E * unit(Z_ME) + 1j * src.V_E * unit(Z_DELTAE)
    dVB = src.V_B / Vdc * unit(Z_VDC) + phase_B * unit(Z_MB) + 1j * src.V_B * unit(Z_DELTAB)
    if rotor:
        dVE = dVE - 1j * src.V_E * unit(Z_DELTA)
        dVB = dVB - 1j * src.V_B * unit(Z_DELTA)
    dW = dVb - p.s * dVB
    dVth = c.cE * dVE + c.cW * dW + c.cb * dVb
    dItd = (unit(Z_EQP).real - dVth.imag) / (p.xdp + c.X_sum)
    dItq = dVth.real / (p.xq + c.X_sum)
    dIt = dItd + 1j * dItq
    dVt = dVth + 1j * c.X_sum * dIt
    Vt = net.Vt
    dVtd, dVtq = dVt.real, dVt.imag
    dPe = dVtd * net.Itd + Vt.real * dItd + dVtq * net.Itq + Vt.imag * dItq
    dEq = unit(Z_EQP).real + (p.xd - p.xdp) * dItd
    dVt_abs = (Vt.real * dVtd + Vt.imag * dVtq) / abs(Vt)
    dVEeq = c.eE * dVE + c.eW * dW + c.eb * dVb
    dVEt = c.kt * dVt + c.kE * dVEeq
    diE = (dVEt - dVE) / (1j * p.x_E)
    diB = (dVEt - dW) / (1j * p.x_BB)
    at, dat = (src.Vb, dVb) if p.pe2_location == "infinite-bus" else (net.V_Et, dVEt)
    dPe2 = (dat * np.conj(net.i_B) + at * np.conj(diB)).real
    dPE = (dVE * np.conj(net.i_E) + src.V_E * np.conj(diE)).real
    dPB = -p.s * (dVB * np.conj(net.i_B) + src.V_B * np.conj(diB)).real
    dc_power = converter_power(p, src, net)
    k = p.dc_scale / (p.Cdc * Vdc)
    dVdc_dt = k * (dPE + dPB) - k * dc_power / Vdc * unit(Z_VDC).real
    return Gradients(dPe, dEq, dVt_abs, dPe2, dVdc_dt)


def _unit_phasor(p: PlantParams, delta: float, angle: float) -> complex:
    rot = complex(math.sin(delta), math.cos(delta)) if p.angle_reference == "infinite-bus" else 1.0
    return cmath.exp(1j * angle) * rot


@dataclass(frozen=True)
class LinearPlant:
    """Linear model about an operating point: dx/dt = A Δx + B Δu + E ΔPm, [ΔPe2, ΔVdc] = C Δx + D Δu.

    State [Δδ (rad), Δω (pu), ΔE'q, ΔEfd, ΔVdc (pu)]; input [ΔmE (pu), ΔδE (rad), ΔmB (pu), ΔδB (rad)];
    ``E`` the Pm input column (1/M in the Δω row). ``out_*`` give every output's row: Pe, Pe2, Vt (C_, D_ rows).
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    E: np.ndarray
    K: dict
    out_C: dict
    out_D: dict

    def eigenvalues(self) -> np.ndarray:
        return np.linalg.eigvals(self.A)

    def electromechanical_mode(self) -> dict:
        """The oscillatory eigenvalue with the largest participation of Δδ and Δω (frequency Hz, damping ratio)."""
        return electromechanical_mode(self.A)


def electromechanical_mode(A: np.ndarray, n_plant: int = 5) -> dict:
    """The EM mode of a (closed-loop) state matrix whose first two states are Δδ and Δω.

    Picks the complex eigenvalue (Im > 0) whose right eigenvector has the largest share in Δδ, Δω (normalising
    Δδ by ω0-scale is unnecessary: the share is measured after scaling each eigenvector to unit norm on the
    plant states). Returns frequency (Hz), damping ratio, and the eigenvalue.
    """
    w, V = np.linalg.eig(A)
    best, best_share = None, -1.0
    for i, lam in enumerate(w):
        if lam.imag <= 1e-6:
            continue
        v = V[:n_plant, i]
        v = v / (np.linalg.norm(v) or 1.0)
        share = abs(v[0]) ** 2 + abs(v[1]) ** 2
        if share > best_share:
            best, best_share = lam, share
    if best is None:
        return {"frequency_hz": 0.0, "damping_ratio": 1.0, "eigenvalue": [0.0, 0.0]}
    return {"frequency_hz": abs(best) / (2 * math.pi), "damping_ratio": -best.real / abs(best),
            "eigenvalue": [best.real, best.imag]}


def linearise(params: PlantParams, op) -> LinearPlant:
    """The closed-form A, B, C, D (seed eq. 14) and all K constants at the operating point ``op``."""
    p = params
    g = gradients(p, op)
    K = {
        "K1": g.Pe[Z_DELTA], "K2": g.Pe[Z_EQP], "K3": g.Eq[Z_EQP], "K4": g.Eq[Z_DELTA], "K5": g.Vt[Z_DELTA],
        "K6": g.Vt[Z_EQP], "K7": g.dVdc_dt[Z_DELTA], "K8": g.dVdc_dt[Z_EQP], "K9": -g.dVdc_dt[Z_VDC],
    }
    inputs = (("e", Z_ME), ("de", Z_DELTAE), ("b", Z_MB), ("db", Z_DELTAB))
    for prefix, grad in (("p", g.Pe), ("q", g.Eq), ("v", g.Vt), ("c", g.dVdc_dt)):
        if prefix != "c":
            K[f"K{prefix}d"] = grad[Z_VDC]
        for suffix, idx in inputs:
            K[f"K{prefix}{suffix}"] = grad[idx]
    K = {key: float(K[key]) for key in K_KEYS}
    u_idx = [Z_ME, Z_DELTAE, Z_MB, Z_DELTAB]
    M, T, TA, KA = p.M, p.Tdo, p.TA, p.KA
    A = np.array([
        [0.0, p.omega0, 0.0, 0.0, 0.0],
        [-K["K1"] / M, -p.D / M, -K["K2"] / M, 0.0, -K["Kpd"] / M],
        [-K["K4"] / T, 0.0, -K["K3"] / T, 1.0 / T, -K["Kqd"] / T],
        [-KA * K["K5"] / TA, 0.0, -KA * K["K6"] / TA, -1.0 / TA, -KA * K["Kvd"] / TA],
        [K["K7"], 0.0, K["K8"], 0.0, -K["K9"]],
    ])
    B = np.vstack([np.zeros(4), -g.Pe[u_idx] / M, -g.Eq[u_idx] / T, -KA * g.Vt[u_idx] / TA, g.dVdc_dt[u_idx]])
    out_C, out_D = {}, {}
    for name, grad in (("Pe", g.Pe), ("Pe2", g.Pe2), ("Vt", g.Vt), ("Eq", g.Eq)):
        out_C[name] = np.array([grad[Z_DELTA], 0.0, grad[Z_EQP], 0.0, grad[Z_VDC]])
        out_D[name] = np.array(grad[u_idx])
    out_C["Vdc"], out_D["Vdc"] = np.array([0.0, 0.0, 0.0, 0.0, 1.0]), np.zeros(4)
    out_C["dw"], out_D["dw"] = np.array([0.0, 1.0, 0.0, 0.0, 0.0]), np.zeros(4)
    out_C["delta"], out_D["delta"] = np.array([1.0, 0.0, 0.0, 0.0, 0.0]), np.zeros(4)
    C = np.vstack([out_C["Pe2"], out_C["Vdc"]])
    D = np.vstack([out_D["Pe2"], out_D["Vdc"]])
    E = np.array([0.0, 1.0 / M, 0.0, 0.0, 0.0])
    return LinearPlant(A, B, C, D, E, K, out_C, out_D)


class LinearPlantModel:
    """The linearised plant with the same interface as :class:`plant.model.PlantModel` (absolute values in,
    absolute values out), for the plant FMU's ``linear`` mode. It has no fault: ``faulted=True`` is an error."""

    def __init__(self, params: PlantParams, op) -> None:
        self.p = params
        self.lin = linearise(params, op)
        self.x0, self.u0, self.Pm0 = tuple(op.x0), tuple(op.u0), op.Pm
        self.Vb, self.Vref = op.Vb, op.Vref
        self._A = self.lin.A.tolist()
        self._B = self.lin.B.tolist()
        self._y0 = PlantModel(params, op).outputs(op.x0, op.u0)
        self._rows = {k: (self.lin.out_C[k].tolist(), self.lin.out_D[k].tolist())
                      for k in ("Pe", "Pe2", "Vt", "Eq")}

    def derivatives(self, x, u, Pm: float, faulted: bool = False) -> tuple:
        if faulted:
            from .errors import UserInputError
            raise UserInputError("the linearised plant has no fault model: expected model=nonlinear for a fault")
        dx = [a - b for a, b in zip(x, self.x0)]
        du = [a - b for a, b in zip(u, self.u0)]
        out = []
        for i in range(5):
            Ai, Bi = self._A[i], self._B[i]
            out.append(sum(a * d for a, d in zip(Ai, dx)) + sum(b * d for b, d in zip(Bi, du)))
        out[1] += (Pm - self.Pm0) / self.p.M
        return tuple(out)

    def outputs(self, x, u, faulted: bool = False) -> PlantOutputs:
        dx = [a - b for a, b in zip(x, self.x0)]
        du = [a - b for a, b in zip(u, self.u0)]

        def row(name):
            Cr, Dr = self._rows[name]
            return getattr(self._y0, name) + sum(a * d for a, d in zip(Cr, dx)) + sum(b * d for b, d in zip(Dr, du))

        Pe, Pe2, Vt = row("Pe"), row("Pe2"), row("Vt")
        return PlantOutputs(Pe=Pe, Pe2=Pe2, Vt=Vt, Qe=self._y0.Qe, Eq=row("Eq"), Vdc=x[4], dw=x[1], delta=x[0])
