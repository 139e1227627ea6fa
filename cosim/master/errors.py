"""Errors of the co-simulation master (system structure, FMU calls, algorithms).

The master never imports ``plant/``, so it has its own error type; the CLI reports both the same way.
"""


class CosimError(RuntimeError):
    """A co-simulation could not be set up or continued; the message names file, component, variable and time.

    The same facts are attributes, for programs that read them instead of the message (``None`` where the error
    has no such fact): ``file`` (the SSP file, str), ``component`` (instance name), ``variable``, ``fmi_function``
    (e.g. ``"fmi2DoStep"``), ``status`` (the FMI status name: ``"discard"``, ``"error"``, ``"fatal"``), ``time``
    (s, the communication point of the failed call), and ``partial`` (what was recorded up to the failure, set
    by whoever ran the observers).
    """

    def __init__(self, message: str = "", *, file=None, component=None, variable=None, fmi_function=None,
                 status=None, time=None, partial=None):
        super().__init__(message)
        self.file = None if file is None else str(file)
        self.component, self.variable, self.fmi_function = component, variable, fmi_function
        self.status, self.time, self.partial = status, time, partial

    def fill(self, **facts) -> "CosimError":
        """Set the facts (``file``, ``component``, ...) this error does not have yet; returns it. For a caller that
        knows more than the code that raised (``read_system`` knows the file of every error in it)."""
        for name, value in facts.items():
            if getattr(self, name) is None and value is not None:
                setattr(self, name, str(value) if name == "file" else value)
        return self


class Interrupted(KeyboardInterrupt):
    """Ctrl-C or SIGTERM stopped the work at a step boundary (see :mod:`cosim.master.interrupts`).

    ``time``: simulation time (s) of the last complete step, or None where no simulation ran; ``signum``: the
    signal; ``detail``: what was kept or not (one clause). A KeyboardInterrupt, so ``except Exception`` -- which
    turns a point's failure into a stored row -- never catches it.
    """

    def __init__(self, time: float | None = None, signum: int | None = None, detail: str | None = None):
        super().__init__(time)
        self.time, self.signum, self.detail = time, signum, detail


class Terminated(CosimError):
    """A component asked to end the simulation (FMI 2.0: ``fmi2DoStep`` returned discard and
    ``fmi2GetBooleanStatus(fmi2Terminated)`` is true; FMI 3.0: ``fmi3DoStep`` set ``terminateSimulation``).

    Not a failure: the execution ends the run cleanly at ``time`` (s, the last communication point every
    component completed) and keeps this as :attr:`Execution.terminated <cosim.master.execution.Execution>`;
    ``component`` names who asked. A CosimError only so that code which does not expect it still reports it in
    one line.
    """
