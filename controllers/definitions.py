"""The paper's decentralized controllers (spec §6) as state-space realisations with their metadata.

Convention (docs/contracts.md): every controller maps the loop error ``e = r - u`` (reference minus the local
measurement, a deviation) to the actuator deviation ``y = K(s) e``, **with the loop's sign inside K**, so one
convention serves all sets:

=========  ===============  =====================  =================================================
slot       u (measurement)  y (actuator)           K
=========  ===============  =====================  =================================================
kpe2       plant.dPe2 (pu)  plant.dmB_kpe2 (pu)    -Kpe2_printed, -PI_pf, or the mu design
kvdc       plant.dVdc (pu)  plant.ddeltaE (rad)    -Kvdc_printed, -PI_dc, or the mu design
damping    plant.dw (pu)    plant.dmB_damping (pu) +Kd (r = 0, so y = -Kd dw)
=========  ===============  =====================  =================================================

Why these signs (spec §6): dPe2/dmB ~ -0.76 < 0 and d(dVdc/dt)/d(deltaE) = Kcde < 0, so the stabilising PI loops
are ``dmB = PI_pf (Pe2 - Pe2_ref)`` and ``ddeltaE = PI_dc (Vdc - Vdc_ref)``, i.e. ``K = -PI`` on ``e = r - u``; the
printed mu controllers take the signs of the PI loops they replace. The damping torque needs ``dmB = -Kd dw``
(Kpb < 0), i.e. ``K = +Kd`` on ``e = 0 - dw``.

Usage::

    from controllers.definitions import controller_set
    ctrls = controller_set("pi")          # {"kpe2": Controller, "kvdc": Controller, "damping": Controller}
    ctrls["kpe2"].matrices                # (A, B, C, D) float arrays, e (pu) -> y (pu)
    ctrls["kpe2"].system                  # the same as a control.StateSpace (imports python-control)

Building a set imports no python-control (controllers/realisation.py): the run, report, sweep and build commands
need only the matrices, and the import costs about 2 s per process.
"""
from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Mapping

import numpy as np

from plant.errors import UserInputError

from .realisation import Realisation


def _control():
    """python-control, imported only for the python-control views (``Controller.system``, transfer functions):
    the import takes about 2 s (``controllers.definitions`` annotations name ``control.StateSpace`` as strings
    only)."""
    import control

    return control


#: Names of the controller sets, in the order the project reports them.
CONTROLLER_SETS = ("published", "pi", "mu")
#: The three controller slots (FMU instance names).
SLOTS = ("kpe2", "kvdc", "damping")
#: Where the mu helper writes the designed controllers.
MU_DESIGN_FILE = Path(__file__).parent / "designs" / "mu.json"

PAPER = "Taher et al. 2008, Robust decentralized control of UPFC using mu-synthesis"


@dataclass(frozen=True)
class SlotInfo:
    """Wiring of one controller slot: plant output it reads, plant input it drives, and their units."""

    slot: str
    input: str
    output: str
    input_unit: str
    output_unit: str
    reference: str
    description: str


SLOT_INFO: Mapping[str, SlotInfo] = {
    "kpe2": SlotInfo("kpe2", "plant.dPe2", "plant.dmB_kpe2", "pu", "pu", "Pe2 reference deviation (pu)",
                     "power-flow controller on line 2: Pe2 error -> series modulation index mB"),
    "kvdc": SlotInfo("kvdc", "plant.dVdc", "plant.ddeltaE", "pu", "rad", "Vdc reference deviation (pu)",
                     "DC-link voltage regulator: Vdc error -> shunt converter phase deltaE"),
    "damping": SlotInfo("damping", "plant.dw", "plant.dmB_damping", "pu", "pu", "speed reference (always 0)",
                        "damping controller: speed deviation -> series modulation index mB"),
}


@dataclass(frozen=True)
class Controller:
    """One controller of a set: an LTI map from the loop error ``e = r - u`` to the actuator deviation ``y``.

    ``realisation`` is the state space every consumer (the stepping kernel, the FMUs, the monolithic reference)
    uses, through ``matrices``; ``system`` and ``transfer_function`` are the same map as python-control objects.
    """

    set_name: str
    slot: str
    name: str
    realisation: Realisation
    sign: str
    source: str
    notes: str = ""
    metadata: Mapping = field(default_factory=dict)

    @property
    def info(self) -> SlotInfo:
        return SLOT_INFO[self.slot]

    @property
    def input(self) -> str:
        return self.info.input

    @property
    def output(self) -> str:
        return self.info.output

    @property
    def units(self) -> tuple[str, str]:
        """(unit of e and u, unit of y)."""
        return self.info.input_unit, self.info.output_unit

    @property
    def system(self) -> control.StateSpace:
        """The realisation as a ``control.StateSpace`` (imports python-control)."""
        return self.realisation.to_control()

    @property
    def transfer_function(self) -> control.TransferFunction:
        return _control().tf(self.system)

    @property
    def matrices(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(A, B, C, D) as float arrays (SISO: n x n, n x 1, 1 x n, 1 x 1)."""
        r = self.realisation
        return r.A, r.B, r.C, r.D

    @property
    def order(self) -> int:
        return self.realisation.nstates

    @property
    def biproper(self) -> bool:
        """True when y depends on e algebraically (non-zero D): the FMU declares direct feed-through."""
        return bool(np.any(self.realisation.D != 0.0))

    def describe(self) -> str:
        return f"{self.name} [{self.set_name}/{self.slot}]: e = r - {self.input} -> {self.output}; {self.sign}"


# --------------------------------------------------------------------------------------------------------------
# The controllers as printed in the paper
# --------------------------------------------------------------------------------------------------------------

def _poly(factor) -> list[float]:
    """Monic polynomial of one factor: a real root r -> s - r; a pair (a, b) -> s^2 + a s + b."""
    return [1.0, float(factor[0]), float(factor[1])] if isinstance(factor, tuple) else [1.0, -float(factor)]


def _section(num: list[float], den: list[float]) -> Realisation:
    """Controllable-canonical realisation of num(s)/den(s), deg num <= deg den <= 2, den monic (exact entries)."""
    n = len(den) - 1
    num = [0.0] * (len(den) - len(num)) + list(num)
    d = num[0]  # direct term (zero unless biproper)
    r = [num[i] - d * den[i] for i in range(1, n + 1)]  # strictly proper remainder, coefficients s^(n-1)..s^0
    A = np.zeros((n, n))
    A[0, :] = [-c for c in den[1:]]
    A[1:, :-1] += np.eye(n - 1) if n > 1 else 0.0
    B = np.zeros((n, 1))
    B[0, 0] = 1.0
    return Realisation.of(A, B, np.array([r]), [[d]])


def _cascade(sections, gain: float) -> Realisation:
    """gain * prod(zero factors / pole factors), realised section by section (exact integrators, no cancellation).

    ``sections`` is a list of (zero factors, pole factors) with at most two roots each side; the gain scales the
    last section's output. Realising the factored form keeps an integrator at exactly s = 0, which a realisation
    of the expanded polynomials does not (it moved Kpe2's integrator to -1.6e-16).
    """
    sys = None
    for zeros, poles in sections:
        num = [1.0]
        for z in zeros:
            num = list(np.polymul(num, _poly(z)))
        den = [1.0]
        for p in poles:
            den = list(np.polymul(den, _poly(p)))
        part = _section(num, den)
        sys = part if sys is None else sys.then(part)
    A, B, C, D = (np.asarray(m, float) for m in (sys.A, sys.B, sys.C, sys.D))
    return _balanced(A, B, gain * C, gain * D)


def _balanced(A, B, C, D) -> Realisation:
    """Diagonal similarity (powers of 2, exact) that balances A's row and column norms."""
    from scipy.linalg import matrix_balance

    if A.size:
        _, (scale, _perm) = matrix_balance(A, permute=False, separate=True)
        A, B, C = A * (1.0 / scale)[:, None] * scale[None, :], B / scale[:, None], C * scale[None, :]
    return Realisation.of(A, B, C, D)


def _damping() -> Realisation:
    """Kd(s) = 536.0145 s (s + 3.656) / ((s + 0.1)(s + 4.5)) (Fig. 6, phase compensation with washout)."""
    return _cascade([([0.0, -3.656], [-0.1, -4.5])], 536.0145)


def _kpe2_printed() -> Realisation:
    """Kpe2 = 0.011 (s+176.9)(s+2.316)(s+0.1244) / (s (s+2.579)(s+10000)), verbatim."""
    return _cascade([([-176.9], [0.0]), ([-2.316], [-2.579]), ([-0.1244], [-10000.0])], 0.011)


def _kvdc_printed() -> Realisation:
    """Kvdc = 30390 (s+2.88)(s+1.406)(s^2+0.9035s+3.203) / (s (s+30.31)(s+9.35)(s^2+0.8s+32.94)).

    The paper prints "(1.406)"; read as (s+1.406) (a constant factor would leave the numerator of lower order than
    the paper's 5th-order reduced controller implies, and 'Kvdc works with' the s+ reading, spec §6).
    """
    return _cascade([([-2.88], [0.0]), ([-1.406], [-30.31]), ([(0.9035, 3.203)], [(0.8, 32.94)]), ([], [-9.35])],
                    30390.0)


#: GA-tuned PI gains (paper, "Conventional UPFC controller").
PI_GAINS = {"kpp": 0.5385, "kpi": 1.8259, "kdp": 0.398, "kdi": 0.5778}


def _pi(kp: float, ki: float) -> Realisation:
    """PI(s) = kp + ki / s (one exact integrator)."""
    return Realisation.of([[0.0]], [[1.0]], [[ki]], [[kp]])


def damping_system() -> control.StateSpace:
    """Kd(s) as a ``control.StateSpace`` (see ``_damping``)."""
    return _damping().to_control()


def kpe2_printed_system() -> control.StateSpace:
    """The printed Kpe2 as a ``control.StateSpace`` (see ``_kpe2_printed``)."""
    return _kpe2_printed().to_control()


def kvdc_printed_system() -> control.StateSpace:
    """The printed Kvdc as a ``control.StateSpace`` (see ``_kvdc_printed``)."""
    return _kvdc_printed().to_control()


def pi_system(kp: float, ki: float) -> control.StateSpace:
    """PI(s) = kp + ki / s as a ``control.StateSpace``."""
    return _pi(kp, ki).to_control()


_SIGN_KPE2 = ("K = -(printed Kpe2 or PI): dmB = Kpe2(s) (Pe2 - Pe2_ref), the stabilising sign since dPe2/dmB < 0 "
              "at the operating point")
_SIGN_KVDC = ("K = -(printed Kvdc or PI): ddeltaE = Kvdc(s) (Vdc - Vdc_ref), the stabilising sign since "
              "d(dVdc/dt)/d(deltaE) = Kcde < 0 (the paper's Fig. 12 read literally is destabilising)")
_SIGN_MU = ("K as designed, sign included: u = K(s) e with e = r - u_meas (the design maps the loop error to the "
            "actuator deviation directly, controllers/mu/design.py)")
_SIGN_DAMP = ("K = +Kd with e = 0 - dw, i.e. dmB = -Kd(s) dw, the damping sign since dPe/dmB = Kpb < 0 "
              "(dmB = +Kd dw is unstable)")


def damping_controller(set_name: str) -> Controller:
    return Controller(set_name, "damping", "Kd (damping, phase compensation)", _damping(), _SIGN_DAMP,
                      f"{PAPER}, Fig. 6 and the damping-controller equation (zeta = 0.5 design)")


def published_set() -> dict[str, Controller]:
    return {
        "kpe2": Controller("published", "kpe2", "Kpe2 (published mu, reduced 3rd order)",
                           -_kpe2_printed(), _SIGN_KPE2,
                           f"{PAPER}, reduced-order Kpe2 equation (verbatim)",
                           notes="as printed its gain is < 3e-4 over 0.1-30 rad/s: Pe2 cannot track (spec §6)"),
        "kvdc": Controller("published", "kvdc", "Kvdc (published mu, reduced 5th order)",
                           -_kvdc_printed(), _SIGN_KVDC,
                           f"{PAPER}, reduced-order Kvdc equation, printed '(1.406)' read as (s+1.406)"),
        "damping": damping_controller("published"),
    }


def pi_set() -> dict[str, Controller]:
    g = PI_GAINS
    return {
        "kpe2": Controller("pi", "kpe2", f"PI power-flow (kpp={g['kpp']}, kpi={g['kpi']})",
                           -_pi(g["kpp"], g["kpi"]), _SIGN_KPE2, f"{PAPER}, Fig. 11 (GA-tuned gains)"),
        "kvdc": Controller("pi", "kvdc", f"PI DC-voltage (kdp={g['kdp']}, kdi={g['kdi']})",
                           -_pi(g["kdp"], g["kdi"]), _SIGN_KVDC, f"{PAPER}, Fig. 12 (GA-tuned gains)"),
        "damping": damping_controller("pi"),
    }


class ControllerSetUnavailable(UserInputError):
    """A controller set that cannot be built yet (the mu design file does not exist)."""


def mu_set(path: Path | str | None = None) -> dict[str, Controller]:
    """The mu set from the design file (``controllers/designs/mu.json`` by default).

    The file holds, per slot ``kpe2`` / ``kvdc``, the state space ``A``, ``B``, ``C``, ``D`` of K mapping e to u
    (sign inside K) and any metadata; the damping controller is the shared Kd.
    """
    path = Path(path) if path is not None else MU_DESIGN_FILE
    if not path.is_file():
        raise ControllerSetUnavailable(
            f"controller set 'mu' is unavailable: {path} does not exist (run 'upfc-cosim design' to create it)")
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        raise UserInputError(f"controller set 'mu': cannot read {path}: {exc}") from None
    ctrls = {}
    for slot, sign in (("kpe2", _SIGN_MU), ("kvdc", _SIGN_MU)):
        entry = data.get(slot)
        if not isinstance(entry, dict) or not all(k in entry for k in "ABCD"):
            raise UserInputError(f"controller set 'mu': {path} has no state space A, B, C, D for slot '{slot}'")
        try:
            A = np.asarray(entry["A"], float)
            n = A.shape[0] if A.size else 0
            A = A.reshape(n, n)
            B = np.asarray(entry["B"], float).reshape(n, 1)
            C = np.asarray(entry["C"], float).reshape(1, n)
            D = np.asarray(entry["D"], float).reshape(1, 1)
        except (ValueError, TypeError) as exc:
            raise UserInputError(f"controller set 'mu': slot '{slot}' in {path} is not a SISO state space: {exc}") \
                from None
        if not all(np.all(np.isfinite(m)) for m in (A, B, C, D)):
            raise UserInputError(f"controller set 'mu': slot '{slot}' in {path} has non-finite entries")
        meta = {k: v for k, v in entry.items() if k not in "ABCD"}
        ctrls[slot] = Controller("mu", slot, f"K{slot[1:]} (mu design, order {n})", Realisation(A, B, C, D), sign,
                                 f"this project's mu-synthesis ({path.name})", metadata=meta)
    ctrls["damping"] = damping_controller("mu")
    return ctrls


def available_sets() -> tuple[str, ...]:
    """The controller sets that can be built now (``mu`` only once its design file exists)."""
    return tuple(s for s in CONTROLLER_SETS if s != "mu" or MU_DESIGN_FILE.is_file())


def controller_set(name: str) -> dict[str, Controller]:
    """The three controllers of set ``name`` (``published``, ``pi`` or ``mu``), keyed by slot."""
    if name == "published":
        return published_set()
    if name == "pi":
        return pi_set()
    if name == "mu":
        return mu_set()
    raise UserInputError(f"unknown controller set {name!r}; expected one of {', '.join(CONTROLLER_SETS)}")
