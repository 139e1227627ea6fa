"""A generic FMI 2.0 co-simulation master over FMPy (knows nothing of the UPFC study).

Modules: :mod:`~cosim.master.ssp` (SSP 1.0 reader) and :mod:`~cosim.master.structure` (the validated
:class:`System`), :mod:`~cosim.master.model_description`, :mod:`~cosim.master.execution` (simulators, bus, clock,
run loop), :mod:`~cosim.master.algorithms`, :mod:`~cosim.master.observers`, :mod:`~cosim.master.master`
(:class:`Master`, :func:`cosimulate`), :mod:`~cosim.master.errors`. It imports only itself, the standard library,
numpy, fmpy and lxml (tests/test_house.py). The names below load their module on first use, so importing
``cosim.master.errors`` stays cheap.
"""
from __future__ import annotations

import importlib

_EXPORTS = {
    "Master": "master", "cosimulate": "master", "CosimResult": "master", "default_record": "master",
    "DEFAULT_ALGORITHM": "master", "DEFAULT_STEP": "master",
    "CosimError": "errors",
    "read_system": "ssp", "System": "structure",
    "Execution": "execution", "Clock": "execution",
    "Algorithm": "algorithms", "make_algorithm": "algorithms",
    "Observer": "observers", "TimeSeries": "observers", "TimeSeriesRecorder": "observers", "CsvWriter": "observers",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str):
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'cosim.master' has no attribute {name!r}")
    return getattr(importlib.import_module(f"cosim.master.{module}"), name)
