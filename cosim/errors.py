"""Errors of the co-simulation master (system structure, FMU calls, algorithms).

The master never imports ``plant/``, so it has its own error type; the CLI reports both the same way.
"""


class CosimError(RuntimeError):
    """A co-simulation could not be set up or continued; the message names file, component, variable and time."""


class Interrupted(KeyboardInterrupt):
    """Ctrl-C or SIGTERM stopped the work at a step boundary (see :mod:`cosim.interrupts`).

    ``time``: simulation time (s) of the last complete step, or None where no simulation ran; ``signum``: the
    signal; ``detail``: what was kept or not (one clause). A KeyboardInterrupt, so ``except Exception`` -- which
    turns a point's failure into a stored row -- never catches it.
    """

    def __init__(self, time: float | None = None, signum: int | None = None, detail: str | None = None):
        super().__init__(time)
        self.time, self.signum, self.detail = time, signum, detail
