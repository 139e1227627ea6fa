"""The steady operating point (spec §5).

From the terminal conditions (P, Q, Vt) the stator quantities follow in closed form: I_t = (P - jQ)/Vt in the
terminal frame, the q axis lies along Vt + j xq I_t, and E'q = Vtq + x'd Id, Efd = Eq = E'q + (xd - x'd) Id,
Vref = Vt + Efd/KA, Pm = P. The network then fixes three more unknowns through the complex equation
V_th(δ, sources) = Vt - j X_Σ I_t (rotor frame) and the DC power balance P_E,in + P_B,in = 0 at Vdc = VDC:
- nominal loading: (δ, Vb, δE), with mE, mB, δB at the printed settings (Vb is solved, not 1: A5);
- other loadings (A9 "fix-Vb"): (δ, mE, δE), with Vb, mB, δB at their nominal values;
  (A9 "fix-mE"): (δ, Vb, δE) with mE fixed, Vb floating.
"""
from __future__ import annotations

import cmath
import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from . import newton
from .errors import UserInputError
from .model import PlantModel, converter_power, source_phasors
from .network import NetworkCoefficients, solve_network
from .params import LOADINGS, Loading, PlantParams, resolve_loading

RESIDUAL_TOL = 1e-10


@dataclass(frozen=True)
class OperatingPoint:
    """A steady state of the plant. Angles in rad (``*_deg`` in degrees), everything else pu."""

    loading: Loading
    delta: float
    Id: float
    Iq: float
    Vtd: float
    Vtq: float
    Eqp: float
    Efd: float
    Vb: float
    mE: float
    deltaE: float
    mB: float
    deltaB: float
    Vdc: float
    Pe2: float
    Pm: float
    Vref: float
    residual: float

    @property
    def x0(self) -> tuple:
        """Equilibrium state [δ, Δω, E'q, Efd, Vdc]."""
        return (self.delta, 0.0, self.Eqp, self.Efd, self.Vdc)

    @property
    def u0(self) -> tuple:
        """Equilibrium input [mE, δE, mB, δB]."""
        return (self.mE, self.deltaE, self.mB, self.deltaB)

    @property
    def Vt(self) -> float:
        return self.loading.Vt

    def as_dict(self) -> dict:
        """The keys of ``upfc-cosim plant --json``'s ``operating_point``."""
        return {
            "delta_deg": math.degrees(self.delta), "Id": self.Id, "Iq": self.Iq, "Vtd": self.Vtd, "Vtq": self.Vtq,
            "Eqp": self.Eqp, "Efd": self.Efd, "Vb": self.Vb, "mE": self.mE,
            "deltaE_deg": math.degrees(self.deltaE), "mB": self.mB, "deltaB_deg": math.degrees(self.deltaB),
            "Pe2": self.Pe2, "Vdc": self.Vdc,
        }


def stator_quantities(p: PlantParams, loading: Loading) -> tuple[complex, complex]:
    """Terminal voltage and current in the rotor frame (Vt_dq, It_dq) from P, Q, Vt, in closed form."""
    It_term = complex(loading.P, -loading.Q) / loading.Vt
    EQ = loading.Vt + 1j * p.xq * It_term
    if abs(EQ) < 1e-12:
        raise UserInputError(f"loading P={loading.P}, Q={loading.Q}, Vt={loading.Vt}: the q axis is undefined")
    to_dq = cmath.exp(1j * (math.pi / 2 - cmath.phase(EQ)))
    return loading.Vt * to_dq, It_term * to_dq


def _solve(p: PlantParams, loading: Loading, unknowns: tuple[str, str, str], fixed: dict, guess) -> OperatingPoint:
    Vt_dq, It_dq = stator_quantities(p, loading)
    Id, Iq = It_dq.real, It_dq.imag
    Eqp = Vt_dq.imag + p.xdp * Id
    Efd = Eqp + (p.xd - p.xdp) * Id
    c = NetworkCoefficients(p)
    target = Vt_dq - 1j * c.X_sum * It_dq  # = V_th
    values = dict(fixed)

    def unpack(z):
        values.update(zip(unknowns, z))
        return values

    def residual(z):
        v = unpack(z)
        src = source_phasors(p, v["Vb"], v["delta"], p.Vdc0, v["mE"], v["deltaE"], v["mB"], v["deltaB"])
        W = src.Vb - p.s * src.V_B
        V_th = c.cE * src.V_E + c.cW * W + c.cb * src.Vb
        err = V_th - target
        dc = converter_power(p, src, solve_network(p, c, Eqp, *src))
        return [err.real, err.imag, dc]

    z = newton.solve(residual, guess, xtol=1e-13)
    res = float(np.max(np.abs(residual(z)))) if np.all(np.isfinite(z)) else math.inf
    v = unpack([float(x) for x in z])
    describe = f"loading P={loading.P}, Q={loading.Q}, Vt={loading.Vt}"
    if not (res < RESIDUAL_TOL):
        raise UserInputError(f"{describe}: no steady state found (residual {res:.1e}); expected a loading the "
                             "network can carry, e.g. inside 0.7<=P<=1.15, 0.1<=Q<=0.3")
    if not (v["Vb"] > 0 and v["mE"] > 0 and -math.pi < v["delta"] < math.pi):
        raise UserInputError(f"{describe}: the only steady state found is unphysical (Vb={v['Vb']:.3g}, "
                             f"mE={v['mE']:.3g}, delta={math.degrees(v['delta']):.1f} deg); expected a smaller loading")
    deltaE = math.remainder(v["deltaE"], 2 * math.pi)
    model = _probe_model(p, v["Vb"])
    x0 = (v["delta"], 0.0, Eqp, Efd, p.Vdc0)
    u0 = (v["mE"], deltaE, v["mB"], v["deltaB"])
    Pe2 = model.outputs(x0, u0).Pe2
    return OperatingPoint(loading, v["delta"], Id, Iq, Vt_dq.real, Vt_dq.imag, Eqp, Efd, v["Vb"], v["mE"], deltaE,
                          v["mB"], v["deltaB"], p.Vdc0, Pe2, loading.P + 0.0, loading.Vt + Efd / p.KA, res)


class _ProbeOp:
    """The minimal operating-point stand-in PlantModel needs while the operating point is being solved."""

    def __init__(self, Vb: float) -> None:
        self.Vb, self.Vref, self.Pm, self.x0, self.u0 = Vb, 0.0, 0.0, (0.0,) * 5, (0.0,) * 4


def _probe_model(p: PlantParams, Vb: float) -> PlantModel:
    return PlantModel(p, _ProbeOp(Vb))


@lru_cache(maxsize=64)
def nominal_operating_point(p: PlantParams) -> OperatingPoint:
    """The nominal point: P, Q, Vt of Table 2 with the printed mE, mB, δB; solves δ, Vb, δE."""
    fixed = {"mE": p.mE0, "mB": p.mB0, "deltaB": math.radians(p.deltaB0_deg)}
    return _solve(p, LOADINGS["nominal"], ("delta", "Vb", "deltaE"), fixed, [math.radians(50.0), 1.0, 0.4])


def operating_point(params: PlantParams | None = None, load: str | None = None, P: float | None = None,
                    Q: float | None = None, Vt: float | None = None) -> OperatingPoint:
    """The operating point at a named loading (``nominal``, ``heavy``, ``very-heavy``) or at any (P, Q, Vt).

    Off-nominal points follow assumption A9 (``params.off_nominal``). Raises :class:`UserInputError` when the
    loading has no steady state.
    """
    p = PlantParams() if params is None else params
    loading = resolve_loading(load, P, Q, Vt)
    nominal = nominal_operating_point(p)
    if loading == LOADINGS["nominal"]:
        return nominal
    if p.off_nominal == "fix-Vb":
        fixed = {"Vb": nominal.Vb, "mB": nominal.mB, "deltaB": nominal.deltaB}
        unknowns, guess = ("delta", "mE", "deltaE"), [nominal.delta, nominal.mE, nominal.deltaE]
    else:
        fixed = {"mE": nominal.mE, "mB": nominal.mB, "deltaB": nominal.deltaB}
        unknowns, guess = ("delta", "Vb", "deltaE"), [nominal.delta, nominal.Vb, nominal.deltaE]
    try:
        return _solve(p, loading, unknowns, fixed, guess)
    except UserInputError:
        # a far-away loading may need a continuation from the nominal point: walk there in small steps
        return _continuation(p, loading, nominal, unknowns, fixed)


def _continuation(p, loading, nominal, unknowns, fixed) -> OperatingPoint:
    guess = [getattr(nominal, name) for name in unknowns]
    start = last = nominal.loading
    for frac in np.linspace(0.1, 1.0, 10):
        step = Loading(start.P + frac * (loading.P - start.P), start.Q + frac * (loading.Q - start.Q),
                       start.Vt + frac * (loading.Vt - start.Vt))
        try:
            op = _solve(p, step, unknowns, fixed, guess)
        except UserInputError as exc:
            def at(x):
                return f"P={x.P:.4g}, Q={x.Q:.4g}, Vt={x.Vt:.4g}"
            where = (f"the solution branch from the nominal point {at(start)} breaks off within the first tenth of "
                     f"the way: none at {at(step)}" if last == start else
                     f"the solution branch from the nominal point ends between {at(last)}, the last loading solved, "
                     f"and {at(step)}")
            error = UserInputError(f"loading P={loading.P}, Q={loading.Q}, Vt={loading.Vt}: no steady state "
                                   f"({where}); expected a loading the network can carry, e.g. inside "
                                   "0.7<=P<=1.15, 0.1<=Q<=0.3")
            error.loading, error.last_solved, error.first_failed = loading, last, step
            raise error from exc
        guess = [getattr(op, name) for name in unknowns]
        last = step
    return op
