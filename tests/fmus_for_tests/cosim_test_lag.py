"""A first-order lag FMU for the master's own tests (not part of the study).

x' = (K (u + r(t)) - x) / T, y = x + D (u + r(t)), r(t) = step_size for t >= step_time, else 0.
Stepped exactly (zero-order hold on u over the step), so a loop of two lags has a closed-form
continuous reference. ``fail_time`` / ``nan_time`` (s, negative = never) make the FMU fail in
``do_step`` or output NaN from that time on, for the master's error-path tests.
"""
import math

from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Integer, Real

try:  # pythonfmu 0.7's exit-time use-after-free (docs/fmus.md) aborted test processes now and then after they
    # passed; defused as the study's slaves do wherever the project is importable (the processes that load this)
    from fmus.runtime.native_host import defuse_pythonfmu_exit_fault
except ImportError:
    defuse_pythonfmu_exit_fault = None


class CosimTestLag(Fmi2Slave):
    description = "first-order lag with direct feed-through, for co-simulation master tests"

    def __init__(self, **kwargs):
        if defuse_pythonfmu_exit_fault is not None:
            defuse_pythonfmu_exit_fault(kwargs.get("resources"))
        super().__init__(**kwargs)
        self.T = 1.0
        self.K = 1.0
        self.D = 0.0
        self.x0 = 0.0
        self.step_time = 0.0
        self.step_size = 0.0
        self.fail_time = -1.0
        self.nan_time = -1.0
        self.u = 0.0
        self.mode = 0
        self.x = 0.0
        self.t = 0.0
        for name, description in [("T", "time constant (s)"), ("K", "gain"), ("D", "direct feed-through"),
                                  ("x0", "initial state"), ("step_time", "reference step time (s)"),
                                  ("step_size", "reference step size"), ("fail_time", "fail from this time (s)"),
                                  ("nan_time", "output NaN from this time (s)")]:
            self.register_variable(Real(name, causality=Fmi2Causality.parameter,
                                        variability=Fmi2Variability.tunable, description=description))
        self.register_variable(Real("u", causality=Fmi2Causality.input, description="input"))
        self.register_variable(Integer("mode", causality=Fmi2Causality.input,
                                       variability=Fmi2Variability.discrete, description="unused"))
        self.register_variable(Real("y", causality=Fmi2Causality.output, description="output",
                                    getter=self._y))
        self.register_variable(Real("x", causality=Fmi2Causality.local, description="state"))
        self.register_variable(Real("t", causality=Fmi2Causality.local, description="time (s)"))

    def _r(self, t):
        return self.step_size if t >= self.step_time else 0.0

    def _y(self):
        if 0.0 <= self.nan_time <= self.t:
            return float("nan")
        return self.x + self.D * (self.u + self._r(self.t))

    def exit_initialization_mode(self):
        self.x = self.x0

    def do_step(self, current_time, step_size):
        if 0.0 <= self.fail_time <= current_time:
            raise RuntimeError(f"deliberate failure at t = {current_time}")
        a = math.exp(-step_size / self.T)
        self.x = a * self.x + (1.0 - a) * self.K * (self.u + self._r(current_time))
        self.t = current_time + step_size
        return True
