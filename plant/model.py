"""The nonlinear SMIB + UPFC model (spec §3): state equations and outputs, in scalar floats for speed.

State x = [δ (rad), Δω (pu, ω - 1), E'q (pu), Efd (pu), Vdc (pu)]; input u = [mE (pu), δE (rad), mB (pu),
δB (rad)]; Pm (pu) and the fault flag are exogenous. Swing: dδ/dt = ω0 Δω, M dΔω/dt = Pm - Pe - D Δω;
field: T'do dE'q/dt = Efd - Eq; exciter: TA dEfd/dt = -Efd + KA (Vref - Vt); DC link:
Cdc Vdc dVdc/dt = dc_scale (P_E,in + P_B,in), the real power the AC side delivers into the two converters
(P_E,in = Re(V_E i_E*), P_B,in = -s Re(V_B i_B*)). Converter voltages V_E = (mE Vdc/2) e^{jφE},
V_B = (mB Vdc/2) e^{jφB}, with φ = angle - δ + π/2 when the angles are measured from the infinite bus (A4).
"""
from __future__ import annotations

import cmath
import math
from typing import NamedTuple

from .network import NetworkCoefficients, NetworkSolution, solve_network
from .params import PlantParams


class PlantOutputs(NamedTuple):
    """Algebraic outputs of the plant (pu): electrical power Pe, UPFC-line power Pe2, terminal voltage Vt,
    reactive power Qe, internal voltage Eq, DC-link voltage Vdc, speed deviation dw, rotor angle delta (rad)."""

    Pe: float
    Pe2: float
    Vt: float
    Qe: float
    Eq: float
    Vdc: float
    dw: float
    delta: float


class Sources(NamedTuple):
    """Source phasors in the rotor frame (pu)."""

    Vb: complex
    V_E: complex
    V_B: complex


def source_phasors(p: PlantParams, Vb: float, delta: float, Vdc: float, mE: float, deltaE: float, mB: float,
                   deltaB: float) -> Sources:
    """Infinite-bus and converter phasors in the rotor frame (a network phasor maps as F e^{-j(δ - π/2)})."""
    rot = complex(math.sin(delta), math.cos(delta))
    half = 0.5 * Vdc
    if p.angle_reference == "infinite-bus":
        V_E = half * mE * cmath.exp(1j * deltaE) * rot
        V_B = half * mB * cmath.exp(1j * deltaB) * rot
    else:
        V_E = half * mE * cmath.exp(1j * deltaE)
        V_B = half * mB * cmath.exp(1j * deltaB)
    return Sources(Vb * rot, V_E, V_B)


class PlantModel:
    """Nonlinear plant at a fixed infinite-bus voltage ``Vb`` and exciter reference ``Vref`` (pu).

    ``derivatives`` is the right-hand side the plant FMU calls at every RK4 stage; it allocates nothing but a
    few Python floats and complex numbers.
    """

    def __init__(self, params: PlantParams, op) -> None:
        self.p = params
        self.c = NetworkCoefficients(params)
        self.Vb = op.Vb
        self.Vref = op.Vref
        self.x0 = tuple(op.x0)
        self.u0 = tuple(op.u0)
        self.Pm0 = op.Pm
        # constants of the inlined right-hand side
        self._from_bus = params.angle_reference == "infinite-bus"
        self._s = float(params.s)
        self._inv_d = 1.0 / (params.xdp + self.c.X_sum)
        self._inv_q = 1.0 / (params.xq + self.c.X_sum)
        self._y_E = 1.0 / complex(0.0, params.x_E)
        self._y_BB = 1.0 / complex(0.0, params.x_BB)
        self._omega0 = params.omega0
        self._xd_xdp = params.xd - params.xdp
        self._dc_k = params.dc_scale / params.Cdc

    def solve(self, x, u, faulted: bool = False) -> tuple[Sources, NetworkSolution]:
        """Source phasors and the network solution at state x and input u."""
        src = source_phasors(self.p, self.Vb, x[0], x[4], u[0], u[1], u[2], u[3])
        return src, solve_network(self.p, self.c, x[2], src.Vb, src.V_E, src.V_B, faulted)

    def derivatives(self, x, u, Pm: float, faulted: bool = False) -> tuple:
        """dx/dt at state x, input u, mechanical power Pm (pu); ``faulted`` forces Vt = 0.

        The network solve of :func:`plant.network.solve_network` is inlined here (same equations, tested equal)
        because this runs four times per RK4 step inside the plant FMU.
        """
        p, c = self.p, self.c
        delta, dw, Eqp, Efd, Vdc = x
        mE, deltaE, mB, deltaB = u
        rot = complex(math.sin(delta), math.cos(delta))
        half = 0.5 * Vdc
        if self._from_bus:
            V_E = complex(half * mE * math.cos(deltaE), half * mE * math.sin(deltaE)) * rot
            V_B = complex(half * mB * math.cos(deltaB), half * mB * math.sin(deltaB)) * rot
        else:
            V_E = complex(half * mE * math.cos(deltaE), half * mE * math.sin(deltaE))
            V_B = complex(half * mB * math.cos(deltaB), half * mB * math.sin(deltaB))
        Vb = self.Vb * rot
        W = Vb - self._s * V_B
        if faulted:
            Itd = Eqp / p.xdp
            Vt = 0j
            Pe = 0.0
            Vt_abs = 0.0
        else:
            V_th = c.cE * V_E + c.cW * W + c.cb * Vb
            Itd = (Eqp - V_th.imag) * self._inv_d
            Itq = V_th.real * self._inv_q
            Vtd = p.xq * Itq
            Vtq = Eqp - p.xdp * Itd
            Vt = complex(Vtd, Vtq)
            Pe = Vtd * Itd + Vtq * Itq
            Vt_abs = math.sqrt(Vtd * Vtd + Vtq * Vtq)
        V_Et = c.kt * Vt + c.kE * (c.eE * V_E + c.eW * W + c.eb * Vb)
        i_E = (V_Et - V_E) * self._y_E
        i_B = (V_Et - W) * self._y_BB
        P_dc = (V_E * i_E.conjugate()).real - self._s * (V_B * i_B.conjugate()).real
        return (
            self._omega0 * dw,
            (Pm - Pe - p.D * dw) / p.M,
            (Efd - Eqp - self._xd_xdp * Itd) / p.Tdo,
            (-Efd + p.KA * (self.Vref - Vt_abs)) / p.TA,
            self._dc_k * P_dc / Vdc,
        )

    def outputs(self, x, u, faulted: bool = False) -> PlantOutputs:
        """Algebraic outputs at state x and input u (Pe2 depends on u directly: a feed-through)."""
        p = self.p
        src, net = self.solve(x, u, faulted)
        Vt = net.Vt
        at = src.Vb if p.pe2_location == "infinite-bus" else net.V_Et
        return PlantOutputs(
            Pe=Vt.real * net.Itd + Vt.imag * net.Itq,
            Pe2=(at * net.i_B.conjugate()).real,
            Vt=abs(Vt),
            Qe=Vt.imag * net.Itd - Vt.real * net.Itq,
            Eq=x[2] + (p.xd - p.xdp) * net.Itd,
            Vdc=x[4],
            dw=x[1],
            delta=x[0],
        )

    def outputs_array(self, x, u, faulted=False) -> PlantOutputs:
        """:meth:`outputs` at many instants at once: ``x`` (5, n) and ``u`` (4, n) as sequences of arrays,
        ``faulted`` a boolean array (n,) or one flag; every field an array (n,).

        The same equations as :meth:`outputs` (:func:`source_phasors`, :func:`plant.network.solve_network`) in
        NumPy, tested equal to rounding; the monolithic reference evaluates its 1 ms records with it."""
        import numpy as np

        p, c = self.p, self.c
        delta, dw, Eqp, _, Vdc = (np.asarray(v, float) for v in x)
        mE, deltaE, mB, deltaB = (np.asarray(v, float) for v in u)
        faulted = np.asarray(faulted, bool)
        rot = np.sin(delta) + 1j * np.cos(delta)
        half = 0.5 * Vdc
        V_E = half * mE * np.exp(1j * deltaE)
        V_B = half * mB * np.exp(1j * deltaB)
        if self._from_bus:
            V_E, V_B = V_E * rot, V_B * rot
        Vb = self.Vb * rot
        W = Vb - p.s * V_B
        V_th = c.cE * V_E + c.cW * W + c.cb * Vb
        Itd = np.where(faulted, Eqp / p.xdp, (Eqp - V_th.imag) / (p.xdp + c.X_sum))
        Itq = np.where(faulted, 0.0, V_th.real / (p.xq + c.X_sum))
        Vt = np.where(faulted, 0j, p.xq * Itq + 1j * (Eqp - p.xdp * Itd))
        V_Et = c.kt * Vt + c.kE * (c.eE * V_E + c.eW * W + c.eb * Vb)
        i_B = (V_Et - W) / complex(0.0, p.x_BB)
        at = Vb if p.pe2_location == "infinite-bus" else V_Et
        return PlantOutputs(
            Pe=Vt.real * Itd + Vt.imag * Itq,
            Pe2=(at * i_B.conj()).real,
            Vt=np.abs(Vt),
            Qe=Vt.imag * Itd - Vt.real * Itq,
            Eq=Eqp + (p.xd - p.xdp) * Itd,
            Vdc=Vdc,
            dw=dw,
            delta=delta,
        )

    def dc_power(self, x, u, faulted: bool = False) -> float:
        """P_E,in + P_B,in (pu): the real power the AC side delivers into the converters (zero in steady state)."""
        return converter_power(self.p, *self.solve(x, u, faulted))


def converter_power(p: PlantParams, src: Sources, net: NetworkSolution) -> float:
    """P_E,in + P_B,in = Re(V_E i_E*) - s Re(V_B i_B*) (pu): the real power the AC side delivers into the two
    converters, for the source phasors and network solution of one operating state."""
    return (src.V_E * net.i_E.conjugate()).real - p.s * (src.V_B * net.i_B.conjugate()).real
