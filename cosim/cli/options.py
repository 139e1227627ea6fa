"""Numeric command-line options, checked before any work: one line naming the option, its value and what was
expected (raised as :class:`cosim.master.errors.CosimError`, exit 2). Imports nothing heavy."""
from __future__ import annotations

import math

from cosim.master.errors import CosimError

_RULES = {
    "positive": ("a positive finite number", lambda v: math.isfinite(v) and v > 0),
    "non_negative": ("a finite number >= 0", lambda v: math.isfinite(v) and v >= 0),
    "finite": ("a finite number", math.isfinite),
    "count": ("a whole number >= 1", lambda v: v >= 1),
}


def check_numbers(args, **rules) -> None:
    """``check_numbers(args, positive=("step", "stop"), finite=("P",))``: every named attribute of ``args`` that
    is not None must satisfy its rule (``positive``, ``non_negative``, ``finite``, ``count``); the option is
    named ``--`` + the attribute with ``_`` as ``-`` (``tune_seconds`` is ``--tune-seconds``)."""
    for rule, names in rules.items():
        what, ok = _RULES[rule]
        for name in names:
            value = getattr(args, name, None)
            if value is not None and not ok(value):
                raise CosimError(f"--{name.replace('_', '-')} {value!r}: expected {what}")


MAX_STEPS = 10_000_000
"""The most macro steps a command runs from 0 to --stop: 10^4 s at the 1 ms default. Beyond, the record alone
(a dozen columns of doubles per step) passes a gigabyte and the run takes hours: such a --step or --stop is a typo."""


def check_run_length(step: float, stop: float) -> int:
    """The number of steps of a run from 0 to ``stop`` (s) at ``step`` (s), checked before any work as the
    master's clock will (:class:`cosim.master.execution.Clock`: whole nanoseconds, whole steps) and against
    :data:`MAX_STEPS`; a one-line :class:`CosimError` naming --step and --stop otherwise."""
    from cosim.master.execution import Clock

    where = f"--step {step:g} s, --stop {stop:g} s"
    try:
        steps = Clock(0.0, step, stop, where).steps
    except CosimError as exc:
        raise CosimError(str(exc)) from None
    if steps > MAX_STEPS:
        raise CosimError(f"{where}: {steps:.3g} steps; expected at most {MAX_STEPS:.0e} (a larger --step or a "
                         "shorter --stop)")
    return steps
