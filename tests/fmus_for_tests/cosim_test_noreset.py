"""A first-order lag whose ``fmi2Reset`` fails, for the master's re-instantiation test (not part of the study).

x' = (u - x) / T, y = x, stepped exactly over a zero-order hold on u. pythonfmu 0.7 implements ``fmi2Reset`` by
constructing the slave class again. This class refuses every second construction under one instance name, which
in a host that instantiates, runs, then resets (refused: fmi2Fatal), frees and instantiates again is exactly each
reset, whenever the garbage collector gets to the freed objects.
"""
import math

from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Real

try:  # pythonfmu 0.7's exit-time use-after-free (docs/fmus.md) aborted test processes now and then after they
    # passed; defused as the study's slaves do wherever the project is importable (the processes that load this)
    from fmus.runtime.native_host import defuse_pythonfmu_exit_fault
except ImportError:
    defuse_pythonfmu_exit_fault = None


class CosimTestNoReset(Fmi2Slave):
    description = "first-order lag that refuses fmi2Reset, for co-simulation master tests"
    _constructions: dict = {}

    def __init__(self, **kwargs):
        if defuse_pythonfmu_exit_fault is not None:
            defuse_pythonfmu_exit_fault(kwargs.get("resources"))
        super().__init__(**kwargs)
        n = CosimTestNoReset._constructions.get(self.instance_name, 0) + 1
        CosimTestNoReset._constructions[self.instance_name] = n
        if n % 2 == 0:
            raise RuntimeError(f"{self.instance_name}: this FMU does not reset")
        self.T = 1.0
        self.x0 = 0.0
        self.u = 0.0
        self.y = 0.0
        for name in ("T", "x0"):
            self.register_variable(Real(name, causality=Fmi2Causality.parameter, variability=Fmi2Variability.tunable))
        self.register_variable(Real("u", causality=Fmi2Causality.input))
        self.register_variable(Real("y", causality=Fmi2Causality.output))

    def exit_initialization_mode(self):
        self.y = self.x0

    def do_step(self, current_time, step_size):
        a = math.exp(-step_size / self.T)
        self.y = a * self.y + (1.0 - a) * self.u
        return True
