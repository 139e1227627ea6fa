"""An FMU with Integer coupling only, for the master's tests (not part of the study).

``count`` (Integer output) is the number of steps taken; ``k`` (Integer input) is copied into ``seen`` (Real
output) at every step, so ``seen`` at t_(n+1) is the value ``k`` held over the step from t_n.
"""
from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Integer, Real

try:  # pythonfmu 0.7's exit-time use-after-free (docs/fmus.md) aborted test processes now and then after they
    # passed; defused as the study's slaves do wherever the project is importable (the processes that load this)
    from fmus.runtime.native_host import defuse_pythonfmu_exit_fault
except ImportError:
    defuse_pythonfmu_exit_fault = None


class CosimTestCounter(Fmi2Slave):
    description = "step counter with an Integer input echoed to a Real output, for co-simulation master tests"

    def __init__(self, **kwargs):
        if defuse_pythonfmu_exit_fault is not None:
            defuse_pythonfmu_exit_fault(kwargs.get("resources"))
        super().__init__(**kwargs)
        self.count = 0
        self.k = 0
        self.seen = 0.0
        self.register_variable(Integer("count", causality=Fmi2Causality.output,
                                       variability=Fmi2Variability.discrete))
        self.register_variable(Integer("k", causality=Fmi2Causality.input, variability=Fmi2Variability.discrete))
        self.register_variable(Real("seen", causality=Fmi2Causality.output))

    def do_step(self, current_time, step_size):
        self.seen = float(self.k)
        self.count += 1
        return True
