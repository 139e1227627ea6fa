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
