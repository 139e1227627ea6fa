"""The exact network solve of the SMIB + UPFC system (spec §2-3), in the rotor (d, q) frame.

Phasors are Python complex numbers F = F_d + j F_q. The network is lossless and linear in its sources, so it is
reduced once to real coefficients: bus E sees the shunt source V_E behind x_E, the series branch as the source
W = Vb - s V_B behind x_BB = x_B + x_BV, and (topology "bus-e") line 1 to Vb; the terminal sees that Thévenin
equivalent behind x_tE and (topology "terminal") line 1 to Vb. The result is Vt = V_th + j X_Σ I_t with
V_th = c_E V_E + c_W W + c_b Vb. With the salient-pole stator (Vtd = xq Itq, Vtq = E'q - x'd Itd):
Itd = (E'q - V_th,q)/(x'd + X_Σ), Itq = V_th,d/(xq + X_Σ).

Current directions: I_t leaves the generator; i_E flows from bus E into VSC-E; i_B flows from bus E towards the
infinite bus along the UPFC line; i_tl flows from the terminal to the infinite bus along line 1.
A three-phase fault at the terminal forces Vt = 0: the generator then sees a short (Itq = 0, Itd = E'q/x'd).
"""
from __future__ import annotations

from typing import NamedTuple

import numpy as np

from .params import PlantParams


class NetworkSolution(NamedTuple):
    """Every phasor of one network solve (rotor frame, pu)."""

    Itd: float
    Itq: float
    Vt: complex        # terminal voltage
    V_Et: complex      # voltage of bus E (the UPFC's shunt bus)
    i_E: complex       # into VSC-E
    i_B: complex       # along the UPFC line, towards the infinite bus


class NetworkCoefficients:
    """Real coefficients of the reduced network, computed once per parameter set.

    ``cE, cW, cb``: V_th = cE V_E + cW W + cb Vb;  ``X_sum``: X_Σ;  ``eE, eW, eb``: bus E's Thévenin source
    V_Eeq = eE V_E + eW W + eb Vb behind ``X_Eeq``;  ``kt, kE``: V_Et = kt Vt + kE V_Eeq.
    """

    def __init__(self, p: PlantParams) -> None:
        g_E = 1.0 / p.x_E + 1.0 / p.x_BB + (1.0 / p.x_tl if p.topology == "bus-e" else 0.0)
        self.X_Eeq = 1.0 / g_E
        self.eE = self.X_Eeq / p.x_E
        self.eW = self.X_Eeq / p.x_BB
        self.eb = self.X_Eeq / p.x_tl if p.topology == "bus-e" else 0.0
        x_path = p.x_tE + self.X_Eeq
        g_t = 1.0 / x_path + (1.0 / p.x_tl if p.topology == "terminal" else 0.0)
        self.X_sum = 1.0 / g_t
        through = self.X_sum / x_path
        self.cE = through * self.eE
        self.cW = through * self.eW
        self.cb = through * self.eb + (self.X_sum / p.x_tl if p.topology == "terminal" else 0.0)
        self.kt = self.X_Eeq / x_path
        self.kE = p.x_tE / x_path


def solve_network(p: PlantParams, c: NetworkCoefficients, Eqp: float, Vb: complex, V_E: complex, V_B: complex,
                  faulted: bool = False) -> NetworkSolution:
    """Solve the network for given internal voltage E'q and source phasors (rotor frame, pu)."""
    W = Vb - p.s * V_B
    if faulted:
        Itd, Itq, Vt = Eqp / p.xdp, 0.0, 0j
    else:
        V_th = c.cE * V_E + c.cW * W + c.cb * Vb
        Itd = (Eqp - V_th.imag) / (p.xdp + c.X_sum)
        Itq = V_th.real / (p.xq + c.X_sum)
        Vt = complex(p.xq * Itq, Eqp - p.xdp * Itd)
    V_Et = c.kt * Vt + c.kE * (c.eE * V_E + c.eW * W + c.eb * Vb)
    i_E = (V_Et - V_E) / complex(0.0, p.x_E)
    i_B = (V_Et - W) / complex(0.0, p.x_BB)
    return NetworkSolution(Itd, Itq, Vt, V_Et, i_E, i_B)


def solve_network_nodal(p: PlantParams, Eqp: float, Vb: complex, V_E: complex, V_B: complex) -> NetworkSolution:
    """Reference solve of the full, unreduced network as one real linear system (for tests; slow).

    Unknowns Vt, V_Et, I_t (real and imaginary parts); equations: KCL at the terminal and at bus E, and the
    generator's two stator equations.
    """
    s = p.s
    y = lambda x: 1.0 / complex(0.0, x)  # noqa: E731 - admittance of a reactance
    # complex unknowns z = [Vt, V_Et, It]; rows: complex equations A z = b, plus the real stator equations
    A = np.zeros((2, 3), complex)
    b = np.zeros(2, complex)
    # KCL at t: It = (Vt - V_Et) y_tE [+ (Vt - Vb) y_tl]
    A[0] = [y(p.x_tE), -y(p.x_tE), -1.0]
    if p.topology == "terminal":
        A[0, 0] += y(p.x_tl)
        b[0] += Vb * y(p.x_tl)
    # KCL at E: (Vt - V_Et) y_tE [+ (Vb - V_Et) y_tl] = (V_Et - V_E) y_E + (V_Et + s V_B - Vb) y_BB
    A[1] = [y(p.x_tE), -y(p.x_tE) - y(p.x_E) - y(p.x_BB), 0.0]
    b[1] = -V_E * y(p.x_E) + (s * V_B - Vb) * y(p.x_BB)
    if p.topology == "bus-e":
        A[1, 1] -= y(p.x_tl)
        b[1] -= Vb * y(p.x_tl)
    # real form: unknowns [Re Vt, Im Vt, Re VEt, Im VEt, Re It, Im It]
    R = np.zeros((6, 6))
    rhs = np.zeros(6)
    for row in range(2):
        for col in range(3):
            a = A[row, col]
            R[2 * row, 2 * col:2 * col + 2] = [a.real, -a.imag]
            R[2 * row + 1, 2 * col:2 * col + 2] = [a.imag, a.real]
        rhs[2 * row:2 * row + 2] = [b[row].real, b[row].imag]
    R[4, [0, 5]] = [1.0, -p.xq]            # Vtd - xq Itq = 0
    R[5, [1, 4]] = [1.0, p.xdp]            # Vtq + x'd Itd = E'q
    rhs[5] = Eqp
    z = np.linalg.solve(R, rhs)
    Vt, V_Et, It = complex(z[0], z[1]), complex(z[2], z[3]), complex(z[4], z[5])
    i_E = (V_Et - V_E) * y(p.x_E)
    i_B = (V_Et + s * V_B - Vb) * y(p.x_BB)
    return NetworkSolution(It.real, It.imag, Vt, V_Et, i_E, i_B)
