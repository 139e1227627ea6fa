"""Errors of the co-simulation master (system structure, FMU calls, algorithms).

The master never imports ``plant/``, so it has its own error type; the CLI reports both the same way.
"""


class CosimError(RuntimeError):
    """A co-simulation could not be set up or continued; the message names file, component, variable and time."""
