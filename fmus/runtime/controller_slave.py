"""FMI face of one decentralized controller: ``y = K(s) (r - u)``, stepped exactly by the LTI kernel.

Bundled into every controller FMU (in its runtime package, see :mod:`fmus.runtime`). The generated slave script
of each controller subclasses :class:`ControllerSlave` and sets ``SPEC`` (the state space of K and its metadata,
written by ``fmus.builder`` from ``controllers.definitions``).

Semantics (units of the slot: pu in, pu or rad out; time in s):

* ``u`` is the local measurement deviation, ``r(t) = ref_step_size`` for ``t >= ref_step_time`` and 0 before;
* over a communication step [t, t+h] the error ``e = r - u`` is held (zero-order hold; a reference step inside the
  step splits it exactly at ``ref_step_time``), and the state advances exactly (matrix exponential);
* ``y = C x + D (r(t) - u)`` is computed from the current input when read: a biproper K (D != 0) has direct
  feed-through and declares ``y`` dependent on ``u``.
"""
from __future__ import annotations

import math

from .fmu_base import EVENT_TOLERANCE, UpfcSlave


class ControllerSlave(UpfcSlave):
    """Base of the generated controller slaves (abstract: ``SPEC`` is set by the subclass)."""

    SPEC: dict = {}
    REQUIRES = ("numpy",)  # NumPy only, never SciPy (see lti_kernel and expm)

    def __init__(self, **kwargs):
        super().__init__(**kwargs)  # checks REQUIRES first: the kernel imports NumPy
        from .lti_kernel import LtiKernel

        spec = self.SPEC
        self.modelName = spec["model_name"]
        self.description = spec["description"]
        unit_in, unit_out = spec["input_unit"], spec["output_unit"]
        self.kernel = LtiKernel(spec["A"], spec["B"], spec["C"], spec["D"])
        feedthrough = ("u",) if self.kernel.direct_feedthrough else ()
        self.parameter("ref_step_time", float(spec.get("ref_step_time", 1.0)), "s",
                       "time of the reference step (s); r = 0 before it")
        self.parameter("ref_step_size", float(spec.get("ref_step_size", 0.0)), unit_in,
                       f"size of the reference step ({unit_in}): r = ref_step_size for t >= ref_step_time")
        self.input("u", unit_in, f"local measurement deviation {spec['measurement']} ({unit_in})")
        self.output("y", unit_out, f"actuator deviation to {spec['actuator']} ({unit_out}): y = K(s)(r - u); "
                    f"{spec['sign']}", self._y, depends_on=feedthrough,
                    initial_depends_on=feedthrough + ("ref_step_time", "ref_step_size"))
        self.output("r", unit_in, f"reference r(t) ({unit_in})", self._r_now, depends_on=(),
                    initial_depends_on=("ref_step_time", "ref_step_size"))
        self.output("e", unit_in, f"loop error r - u ({unit_in})", self._e_now, depends_on=("u",),
                    initial_depends_on=("u", "ref_step_time", "ref_step_size"))

    # ---- model --------------------------------------------------------------------------------------------------
    def configure(self) -> None:
        for name in ("ref_step_time", "ref_step_size"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v)):
                raise ValueError(f"{name}={v!r}: expected a finite number")

    def start(self, t0: float) -> None:
        self.kernel.reset()

    def reference(self, t: float) -> float:
        return self.ref_step_size if t >= self.ref_step_time - EVENT_TOLERANCE else 0.0

    def _r_now(self) -> float:
        return self.reference(self.time)

    def _e_now(self) -> float:
        return self.reference(self.time) - self.u

    def _y(self) -> float:
        return self.kernel.output(self.reference(self.time) - self.u)

    def advance(self, t: float, h: float) -> None:
        u = float(self.u)
        if not math.isfinite(u):
            raise ValueError(f"input u={u!r} is not finite")
        ts = self.ref_step_time
        if self.ref_step_size != 0.0 and t + EVENT_TOLERANCE < ts < t + h - EVENT_TOLERANCE:
            self.kernel.step(self.reference(t) - u, ts - t)  # exact split at the reference step
            self.kernel.step(self.reference(ts) - u, t + h - ts)
        else:
            self.kernel.step(self.reference(t) - u, h)

    # ---- FMU state ----------------------------------------------------------------------------------------------
    def internal_state(self) -> dict:
        return {"x": list(self.kernel.get_state())}

    def restore_internal_state(self, state: dict) -> None:
        self.kernel.set_state(state["x"])
