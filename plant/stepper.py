"""Fixed-step RK4 integration of the plant over a communication step, with scenario events.

The plant FMU advances its state with :class:`PlantStepper`: each communication step h is cut at the scenario's
event instants (the Pm step, fault start and fault clearing) and every piece is integrated with ``substeps``
classical RK4 steps per full h (at least one per piece), inputs held constant (zero-order hold). Events that
coincide with communication points cost nothing extra.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from .errors import UserInputError


@dataclass(frozen=True)
class Scenario:
    """Exogenous events of the plant (times in s, sizes in pu).

    Pm(t) = Pm0 + pm_step_size for t >= pm_step_time; the terminal is faulted (Vt = 0) for
    fault_start <= t < fault_start + fault_duration. A zero size or duration disables the event.
    """

    pm_step_time: float = 1.0
    pm_step_size: float = 0.0
    fault_start: float = 1.0
    fault_duration: float = 0.0

    def __post_init__(self) -> None:
        for name in ("pm_step_time", "pm_step_size", "fault_start", "fault_duration"):
            v = getattr(self, name)
            if not math.isfinite(v):
                raise UserInputError(f"scenario parameter {name}={v}: expected a finite number")
        if self.fault_duration < 0:
            raise UserInputError(f"scenario parameter fault_duration={self.fault_duration}: expected >= 0 s")

    def events(self) -> tuple[float, ...]:
        out = []
        if self.pm_step_size != 0.0:
            out.append(self.pm_step_time)
        if self.fault_duration > 0.0:
            out += [self.fault_start, self.fault_start + self.fault_duration]
        return tuple(sorted(out))

    def Pm(self, t: float, Pm0: float) -> float:
        return Pm0 + (self.pm_step_size if t >= self.pm_step_time else 0.0)

    def faulted(self, t: float) -> bool:
        return self.fault_duration > 0.0 and self.fault_start <= t < self.fault_start + self.fault_duration


class PlantStepper:
    """Advances a plant model (``PlantModel`` or ``LinearPlantModel``) through communication steps.

    The state is ``self.x`` (a tuple) at time ``self.t``; :meth:`advance` integrates to t + h under held input u.
    """

    def __init__(self, model, scenario: Scenario, substeps: int = 1, t0: float = 0.0) -> None:
        if int(substeps) != substeps or substeps < 1:
            raise UserInputError(f"plant substeps={substeps}: expected a positive integer")
        self.model = model
        self.scenario = scenario
        self.substeps = int(substeps)
        self.events = scenario.events()
        self.t = t0
        self.x = tuple(model.x0)

    def advance(self, h: float, u) -> tuple:
        """Integrate from t to t + h with input u held; returns the new state."""
        if not (h > 0 and math.isfinite(h)):
            raise UserInputError(f"communication step h={h}: expected a finite positive number of seconds")
        t_end = self.t + h
        cuts = [e for e in self.events if self.t + 1e-12 < e < t_end - 1e-12]
        a, x = self.t, self.x
        for b in cuts + [t_end]:
            n = max(1, math.ceil(self.substeps * (b - a) / h - 1e-9))
            x = self._rk4(x, u, a, b, n)
            a = b
        self.t, self.x = t_end, x
        return x

    def _rk4(self, x, u, a: float, b: float, n: int):
        f = self.model.derivatives
        sc = self.scenario
        Pm0 = self.model.Pm0
        dt = (b - a) / n
        # Pm and the fault flag are constant on (a, b): the events were cut out; sample at the midpoint
        mid = 0.5 * (a + b)
        Pm = sc.Pm(mid, Pm0)
        faulted = sc.faulted(mid)
        x0, x1, x2, x3, x4 = x
        half = 0.5 * dt
        sixth = dt / 6.0
        for _ in range(n):
            k1 = f((x0, x1, x2, x3, x4), u, Pm, faulted)
            k2 = f((x0 + half * k1[0], x1 + half * k1[1], x2 + half * k1[2], x3 + half * k1[3], x4 + half * k1[4]),
                   u, Pm, faulted)
            k3 = f((x0 + half * k2[0], x1 + half * k2[1], x2 + half * k2[2], x3 + half * k2[3], x4 + half * k2[4]),
                   u, Pm, faulted)
            k4 = f((x0 + dt * k3[0], x1 + dt * k3[1], x2 + dt * k3[2], x3 + dt * k3[3], x4 + dt * k3[4]),
                   u, Pm, faulted)
            x0 += sixth * (k1[0] + 2.0 * (k2[0] + k3[0]) + k4[0])
            x1 += sixth * (k1[1] + 2.0 * (k2[1] + k3[1]) + k4[1])
            x2 += sixth * (k1[2] + 2.0 * (k2[2] + k3[2]) + k4[2])
            x3 += sixth * (k1[3] + 2.0 * (k2[3] + k3[3]) + k4[3])
            x4 += sixth * (k1[4] + 2.0 * (k2[4] + k3[4]) + k4[4])
        return (x0, x1, x2, x3, x4)

    def get_state(self) -> tuple:
        """The whole internal state (t, x) for FMU get/set state."""
        return (self.t, self.x)

    def set_state(self, state) -> None:
        self.t, self.x = float(state[0]), tuple(float(v) for v in state[1])
