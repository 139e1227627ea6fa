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
