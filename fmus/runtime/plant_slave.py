"""The SMIB + UPFC plant as an FMI 2.0 co-simulation slave (a thin face over the bundled ``plant`` package).

The physics is ``plant/`` of upfc-cosim, bundled into this FMU's runtime package as its sub-package ``physics``
(a renamed copy, so it never shadows or is shadowed by an installed upfc-cosim). Nonlinear by default; ``linear``
selects the linearised model. Inside each communication step the state is integrated by classical RK4 with
``max(substeps, ceil(h / max_internal_step))`` sub-steps, cut exactly at the Pm step and at the fault instants;
the inputs are held (zero-order hold).

Inputs are deviations from the operating point's UPFC settings; the two contributions to mB (the power-flow
controller's and the damping controller's) are summed here: mB = mB0 + dmB_kpe2 + dmB_damping.
Outputs are computed from the current state and the current inputs when read (Pe2, Pe, Vt and Qe depend on the
inputs algebraically: direct feed-through).
"""
from __future__ import annotations

import dataclasses
import math

from pythonfmu import DefaultExperiment

from .fmu_base import EVENT_TOLERANCE, UpfcSlave
from .physics.params import LOADINGS, PlantParams  # standard library only: NumPy loads in configure
from .physics.stepper import PlantStepper, Scenario

#: Values of the ``load`` parameter; 3 selects the custom loading (P, Q, Vt0).
LOAD_PRESETS = ("nominal", "heavy", "very-heavy")
#: Bounds that keep every step finite in time (the native plant has the same): the largest ``substeps``, the
#: smallest ``max_internal_step`` (s), and the RK4 sub-steps of one communication step (fewer than this).
MAX_SUBSTEPS, MIN_INTERNAL_STEP, MAX_STEP_SUBSTEPS = 100_000, 1e-9, 10_000_000

#: Unit and description of each PlantParams field exposed as a parameter.
PARAMETER_DOCS = {
    "M": ("s", "inertia constant M = 2H (s)"),
    "Tdo": ("s", "d-axis open-circuit transient time constant T'do (s)"),
    "xd": ("pu", "d-axis synchronous reactance (pu)"),
    "xq": ("pu", "q-axis synchronous reactance (pu)"),
    "xdp": ("pu", "d-axis transient reactance x'd (pu)"),
    "D": ("pu", "damping coefficient (pu torque per pu speed; A10: 0)"),
    "KA": ("pu", "exciter gain (pu/pu)"),
    "TA": ("s", "exciter time constant (s)"),
    "x_tE": ("pu", "terminal-to-bus-E transformer reactance (pu)"),
    "x_E": ("pu", "shunt (excitation) transformer reactance (pu)"),
    "x_B": ("pu", "series (boosting) transformer reactance (pu)"),
    "x_tl": ("pu", "line 1 reactance, no UPFC (pu; A2)"),
    "x_BV": ("pu", "line 2 reactance, the UPFC line (pu; A2)"),
    "Vdc0": ("pu", "DC-link voltage at the operating point (pu)"),
    "Cdc": ("pu", "DC-link capacitance (pu)"),
    "dc_scale": ("pu", "DC-link power scaling, Cdc Vdc dVdc/dt = dc_scale (P_E + P_B) (A8: 3/2)"),
    "mE0": ("pu", "shunt converter modulation index at the nominal point (pu)"),
    "mB0": ("pu", "series converter modulation index at the nominal point (pu)"),
    "deltaB0_deg": ("deg", "series converter phase at the nominal point (deg)"),
    "topology": (None, "A1 network topology: terminal | bus-e | single"),
    "series": (None, "A3 series source convention: rise (V_Et + V_B) | drop (V_Et - V_B)"),
    "angle_reference": (None, "A4 converter angle reference: infinite-bus | rotor"),
    "f0": ("Hz", "A6 system frequency (Hz)"),
    "pe2_location": (None, "A7 where Pe2 is measured: infinite-bus | sending"),
    "off_nominal": (None, "A9 off-nominal loadings re-solve: fix-Vb (mE, deltaE) | fix-mE (Vb, deltaE)"),
}

INPUTS = (
    ("dmE", "pu", "shunt converter modulation index deviation dmE (pu)"),
    ("ddeltaE", "rad", "shunt converter phase deviation ddeltaE (rad), from the DC-voltage controller"),
    ("dmB_kpe2", "pu", "series modulation index deviation from the power-flow controller (pu); summed into mB"),
    ("dmB_damping", "pu", "series modulation index deviation from the damping controller (pu); summed into mB"),
    ("ddeltaB", "rad", "series converter phase deviation ddeltaB (rad)"),
)
_ALL_INPUTS = tuple(name for name, _, _ in INPUTS)


class PlantSlave(UpfcSlave):
    """SMIB + UPFC plant (Taher et al. 2008 as reconstructed in upfc-cosim's spec/model.md)."""

    # step_size: the study's step (cosim.master.master.DEFAULT_STEP), written out because this module runs inside
    # the FMU, where upfc-cosim need not be installed
    default_experiment = DefaultExperiment(start_time=0.0, stop_time=10.0, step_size=1e-3)
    REQUIRES = ("numpy",)  # NumPy only: the operating point is solved by plant/newton.py, not SciPy

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.modelName = "upfc_plant"
        self.description = ("SMIB + UPFC plant (Taher et al. 2008): nonlinear or linearised, RK4 with sub-steps, "
                            "Pm step and terminal-fault scenario; inputs are UPFC setting deviations")
        self.parameter("load", 0, None, "loading: 0 nominal, 1 heavy, 2 very-heavy (Table 2), 3 custom (P, Q, Vt0)")
        self.parameter("P", LOADINGS["nominal"].P, "pu", "custom loading: terminal active power P (pu; load=3)")
        self.parameter("Q", LOADINGS["nominal"].Q, "pu", "custom loading: terminal reactive power Q (pu; load=3)")
        self.parameter("Vt0", LOADINGS["nominal"].Vt, "pu", "custom loading: terminal voltage magnitude (pu; load=3)")
        self.parameter("linear", False, None, "true: the linearised model (deviations; no fault model)")
        self.parameter("substeps", 1, None, "minimum RK4 sub-steps per communication step (1 to 100000)")
        self.parameter("max_internal_step", 1e-3, "s", "largest RK4 sub-step (s; at least 1e-9 s, and a step of h "
                       "may need at most 1e7 sub-steps)")
        self.parameter("pm_step_time", 1.0, "s", "time of the mechanical power step (s)")
        self.parameter("pm_step_size", 0.0, "pu", "size of the mechanical power step (pu); 0 disables it")
        self.parameter("fault_start", 1.0, "s", "start of the three-phase terminal fault, Vt = 0 (s)")
        self.parameter("fault_duration", 0.0, "s", "duration of the terminal fault (s); 0 disables it")
        defaults = PlantParams()
        for f in dataclasses.fields(PlantParams):
            unit, doc = PARAMETER_DOCS.get(f.name, ("pu", f"plant parameter {f.name} (see plant.params)"))
            value = getattr(defaults, f.name)
            self.parameter(f.name, float(value) if isinstance(value, (int, float)) else value, unit, doc)
        for name, unit, doc in INPUTS:
            self.input(name, unit, doc)
        out = self.output
        out("Pe2", "pu", "real power on the UPFC line 2, Pe2 (pu)", lambda: self._outputs().Pe2, _ALL_INPUTS)
        out("Vdc", "pu", "DC-link voltage Vdc (pu)", lambda: self._x()[4])
        out("dw", "pu", "rotor speed deviation omega - 1 (pu)", lambda: self._x()[1])
        out("delta", "rad", "rotor angle delta (rad)", lambda: self._x()[0])
        out("Vt", "pu", "terminal voltage magnitude (pu)", lambda: self._outputs().Vt, _ALL_INPUTS)
        out("Pe", "pu", "electrical power of the generator (pu)", lambda: self._outputs().Pe, _ALL_INPUTS)
        out("dPe2", "pu", "Pe2 deviation from the operating point (pu)", lambda: self._outputs().Pe2 - self.op.Pe2,
            _ALL_INPUTS)
        out("dVdc", "pu", "Vdc deviation from the operating point (pu)", lambda: self._x()[4] - self.op.Vdc)
        out("Qe", "pu", "reactive power at the generator terminal (pu)", lambda: self._outputs().Qe, _ALL_INPUTS)
        out("Eqp", "pu", "q-axis transient internal voltage E'q (pu)", lambda: self._x()[2])
        out("Efd", "pu", "field voltage Efd (pu)", lambda: self._x()[3])
        out("Pm", "pu", "mechanical power Pm(t) (pu)", self._Pm)
        self._cache = None

    # ---- model --------------------------------------------------------------------------------------------------
    def configure(self) -> None:
        from .physics import LinearPlantModel, PlantModel, operating_point  # REQUIRES checked at instantiation

        options = {f.name: getattr(self, f.name) for f in dataclasses.fields(PlantParams)}
        params = PlantParams(**options)
        load = int(self.load)
        if load in (0, 1, 2):
            op = operating_point(params, load=LOAD_PRESETS[load])
        elif load == 3:
            op = operating_point(params, P=self.P, Q=self.Q, Vt=self.Vt0)
        else:
            raise ValueError(f"load={self.load!r}: expected 0 (nominal), 1 (heavy), 2 (very-heavy) or 3 (custom)")
        scenario = Scenario(float(self.pm_step_time), float(self.pm_step_size), float(self.fault_start),
                            float(self.fault_duration))
        if self.linear and scenario.fault_duration > 0.0:
            raise ValueError("linear=true has no fault model: set fault_duration=0 or use the nonlinear model")
        if not (isinstance(self.substeps, int) and 1 <= self.substeps <= MAX_SUBSTEPS):
            raise ValueError(f"substeps={self.substeps!r}: expected an integer from 1 to {MAX_SUBSTEPS}")
        if not (math.isfinite(self.max_internal_step) and self.max_internal_step >= MIN_INTERNAL_STEP):
            raise ValueError(f"max_internal_step={self.max_internal_step!r}: expected a number of seconds >= "
                             f"{MIN_INTERNAL_STEP:g}")
        self.params, self.op, self.scenario = params, op, scenario
        self.model = LinearPlantModel(params, op) if self.linear else PlantModel(params, op)
        self.stepper = PlantStepper(self.model, scenario, substeps=int(self.substeps), t0=self.time)
        self._u0 = tuple(op.u0)
        self._cache = None

    def start(self, t0: float) -> None:
        self.stepper.t, self.stepper.x = t0, tuple(self.model.x0)
        self._cache = None

    def inputs_changed(self) -> None:
        self._cache = None

    def _u(self) -> tuple:
        mE0, dE0, mB0, dB0 = self._u0
        return (mE0 + self.dmE, dE0 + self.ddeltaE, mB0 + self.dmB_kpe2 + self.dmB_damping, dB0 + self.ddeltaB)

    def _Pm(self) -> float:
        self._x()
        return self.scenario.Pm(self.time + EVENT_TOLERANCE, self.op.Pm)

    def _faulted(self, t: float) -> bool:
        return self.scenario.faulted(t + EVENT_TOLERANCE)

    def _x(self) -> tuple:
        if not self.ensure_configured():
            raise RuntimeError(self._failure)
        return self.stepper.x

    def _outputs(self):
        if self._cache is None:
            if not self.ensure_configured():
                raise RuntimeError(self._failure)
            self._cache = self.model.outputs(self.stepper.x, self._u(), self._faulted(self.time))
        return self._cache

    def advance(self, t: float, h: float) -> None:
        u = self._u()
        if not all(math.isfinite(v) for v in u):
            raise ValueError(f"non-finite input (mE, deltaE, mB, deltaB) = {u}")
        st = self.stepper
        st.t = t
        n = max(int(self.substeps), math.ceil(h / self.max_internal_step - 1e-9))
        if n >= MAX_STEP_SUBSTEPS:
            raise ValueError(f"step h={h!r} s needs {n} RK4 sub-steps (substeps={self.substeps}, max_internal_step="
                             f"{self.max_internal_step!r} s): expected fewer than {MAX_STEP_SUBSTEPS:g} per "
                             "communication step")
        st.substeps = n
        x = st.advance(h, u)
        self._cache = None
        if not all(math.isfinite(v) for v in x):
            raise ArithmeticError(f"the plant state became non-finite at t={t + h!r} s: {x}")

    # ---- FMU state ----------------------------------------------------------------------------------------------
    def internal_state(self) -> dict:
        t, x = self.stepper.get_state()
        return {"t": t, "x": list(x)}

    def restore_internal_state(self, state: dict) -> None:
        self.stepper.set_state((state["t"], state["x"]))
        self._cache = None
