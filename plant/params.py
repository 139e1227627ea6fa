"""Plant data (paper Tables 1-2) and the modelling assumptions A1-A11 of ``docs/model.md`` as named options.

All reactances and voltages are per unit on the machine base, times in s, angles in rad unless a name ends in
``_deg``. The defaults are the spec's; every alternative the spec names can be selected by keyword.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, fields, replace

from .errors import UserInputError

TOPOLOGIES = ("terminal", "bus-e", "single")          # A1: line 1 from the terminal / from bus E / Wang's single line
SERIES_CONVENTIONS = ("rise", "drop")                 # A3: voltage after the series converter V_Et + V_B / V_Et - V_B
ANGLE_REFERENCES = ("infinite-bus", "rotor")          # A4: converter angles measured from Vb / from the rotor q axis
PE2_LOCATIONS = ("infinite-bus", "sending")           # A7: Pe2 = Re(Vb iB*) / Re(V_Et iB*) at bus E
OFF_NOMINAL_RULES = ("fix-Vb", "fix-mE")              # A9: other loadings re-solve (mE, deltaE) / (Vb, deltaE)


@dataclass(frozen=True)
class Loading:
    """A steady operating condition at the generator terminal: P, Q (pu on machine base), Vt (pu)."""

    P: float
    Q: float
    Vt: float


#: Table 2 of the paper, by the names the CLI accepts.
LOADINGS: dict[str, Loading] = {
    "nominal": Loading(0.80, 0.15, 1.032),
    "heavy": Loading(1.125, 0.285, 1.032),
    "very-heavy": Loading(1.15, 0.30, 1.032),
}

#: The uncertainty region used for design and robustness studies (pu).
UNCERTAINTY_REGION = {"P": (0.7, 1.15), "Q": (0.1, 0.3)}


@dataclass(frozen=True)
class PlantParams:
    """Parameters of the SMIB + UPFC plant and the convention options A1-A11.

    Machine (Table 1): ``M`` inertia constant 2H (s, the paper's "8 MJ/MVA"), ``Tdo`` T'do (s), ``xd``, ``xq``,
    ``xdp`` (x'd), ``D`` damping (pu torque / pu speed; A10: 0). Exciter: ``KA`` (pu/pu), ``TA`` (s).
    Network: ``x_tE`` terminal-to-bus-E transformer, ``x_E`` shunt (excitation) transformer, ``x_B`` series
    (boosting) transformer, ``x_tl`` line 1 (no UPFC), ``x_BV`` line 2 (UPFC line), all pu. DC link: ``Vdc0``
    (pu), ``Cdc`` (pu), ``dc_scale`` = 3/2 (A8: Cdc*Vdc*dVdc/dt = dc_scale * (P_E,in + P_B,in)).
    UPFC nominal settings (Table 1, spec §1): ``mE0``, ``mB0`` (pu), ``deltaB0_deg`` (deg).
    Options: ``topology`` (A1), ``series`` (A3), ``angle_reference`` (A4), ``f0`` (A6, Hz), ``pe2_location``
    (A7), ``off_nominal`` (A9).
    """

    M: float = 8.0
    Tdo: float = 5.044
    xd: float = 1.0
    xq: float = 0.6
    xdp: float = 0.3
    D: float = 0.0
    KA: float = 10.0
    TA: float = 0.05
    x_tE: float = 0.1
    x_E: float = 0.1
    x_B: float = 0.1
    x_tl: float = 1.3
    x_BV: float = 1.0
    Vdc0: float = 2.0
    Cdc: float = 3.0
    dc_scale: float = 1.5
    mE0: float = 1.0233
    mB0: float = 0.1047
    deltaB0_deg: float = -55.87
    topology: str = "terminal"
    series: str = "rise"
    angle_reference: str = "infinite-bus"
    f0: float = 50.0
    pe2_location: str = "infinite-bus"
    off_nominal: str = "fix-Vb"

    def __post_init__(self) -> None:
        for name in ("M", "Tdo", "xd", "xq", "xdp", "TA", "x_tE", "x_E", "x_B", "x_tl", "x_BV", "Vdc0", "Cdc",
                     "dc_scale", "f0"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise UserInputError(f"plant parameter {name}={value!r}: expected a finite positive number")
        for name in ("D", "KA", "mE0", "mB0", "deltaB0_deg"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value)):
                raise UserInputError(f"plant parameter {name}={value!r}: expected a finite number")
        if self.D < 0 or self.KA < 0:
            raise UserInputError(f"plant parameters D={self.D}, KA={self.KA}: expected non-negative values")
        for name, allowed in (("topology", TOPOLOGIES), ("series", SERIES_CONVENTIONS),
                              ("angle_reference", ANGLE_REFERENCES), ("pe2_location", PE2_LOCATIONS),
                              ("off_nominal", OFF_NOMINAL_RULES)):
            if getattr(self, name) not in allowed:
                raise UserInputError(f"plant option {name}={getattr(self, name)!r}: expected one of "
                                     + ", ".join(allowed))
        if self.xdp > self.xd:
            raise UserInputError(f"plant parameters xdp={self.xdp} > xd={self.xd}: expected x'd <= xd")

    @property
    def omega0(self) -> float:
        """Synchronous speed ω0 = 2π f0 (rad/s)."""
        return 2.0 * math.pi * self.f0

    @property
    def s(self) -> int:
        """Series source sign: +1 for "rise" (V_Et + V_B), -1 for "drop" (V_Et - V_B)."""
        return 1 if self.series == "rise" else -1

    @property
    def x_BB(self) -> float:
        """Reactance of the UPFC branch, series transformer plus line 2 (pu)."""
        return self.x_B + self.x_BV

    def with_options(self, **changes) -> "PlantParams":
        """A copy with some fields changed (validated); unknown names are a user error."""
        known = {f.name for f in fields(self)}
        for name in changes:
            if name not in known:
                raise UserInputError(f"unknown plant parameter {name!r}: expected one of " + ", ".join(sorted(known)))
        return replace(self, **changes)


def resolve_loading(load: str | None = None, P: float | None = None, Q: float | None = None,
                    Vt: float | None = None) -> Loading:
    """The loading named ``load`` (default nominal), with any of P, Q, Vt overriding it."""
    name = "nominal" if load is None else load
    if name not in LOADINGS:
        raise UserInputError(f"unknown loading {name!r}: expected one of " + ", ".join(LOADINGS))
    base = LOADINGS[name]
    loading = Loading(base.P if P is None else float(P), base.Q if Q is None else float(Q),
                      base.Vt if Vt is None else float(Vt))
    for label, value in (("P", loading.P), ("Q", loading.Q), ("Vt", loading.Vt)):
        if not math.isfinite(value):
            raise UserInputError(f"loading {label}={value}: expected a finite number")
    if loading.Vt <= 0:
        raise UserInputError(f"loading Vt={loading.Vt}: expected a positive terminal voltage (pu)")
    return loading
