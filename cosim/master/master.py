"""The co-simulation master: one call from an SSP file to recorded trajectories.

    from cosim.master import Master
    with Master("loop.ssp", record=["a.y", "b.y"]) as master:   # FMUs loaded and instantiated once
        result = master.run(stop=2.0, step=0.01)                # default algorithm, the SSP's parameters
        again = master.run(stop=2.0, step=0.01, parameters={"b.K": -4.0})   # reset, not reloaded
    result.series["a.y"]                                        # numpy array, one value per recorded step

(docs/master.md, "Using the master on your own FMUs", says how to make ``loop.ssp``: two first-order lags.)

:func:`cosimulate` does the same for one run. Everything here goes through FMI (:mod:`cosim.master.execution`); the
master knows nothing of the plant or the controllers beyond the SSP file.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Mapping, Sequence

from cosim.master.algorithms import Algorithm, make_algorithm
from cosim.master.errors import CosimError
from cosim.master.execution import Execution
from cosim.master.observers import Observer, TimeSeries, TimeSeriesRecorder
from cosim.master.ssp import read_system
from cosim.master.structure import System

DEFAULT_ALGORITHM = "gauss-seidel"
"""Default coupling: stable for every controller set at every loading at 1 ms (tests/test_cosim_stability.py),
and as fast per step as Jacobi; see docs/master.md for the comparison."""

DEFAULT_STEP = 1e-3
"""Default macro step (s)."""


@dataclass
class CosimResult:
    """One run: the recorded ``series`` (complete unless ``error``), how it was run, and its wall time (s)."""

    series: TimeSeries
    algorithm: str
    step: float
    stop: float
    parameters: dict = field(default_factory=dict)
    elapsed_s: float = 0.0
    error: str | None = None
    terminated: str | None = None
    """Set when a component asked to end the simulation: the one-line message naming it; ``series`` then ends at
    that time (and is complete: not an error)."""

    @property
    def complete(self) -> bool:
        return self.error is None


def default_record(system: System) -> list[str]:
    """Every Real, Integer, Boolean and Enumeration output of every component (``instance.variable``), in SSP and
    modelDescription order: a :class:`TimeSeries` holds numbers; String outputs are read with
    :meth:`Execution.value <cosim.master.execution.Execution.value>` or an observer of their own."""
    return [f"{c}.{v.name}" for c in system.component_names
            for v in system.interfaces[c].variables.values()
            if v.causality == "output" and v.type in ("Real", "Integer", "Boolean", "Enumeration")]


class Master:
    """An SSP system loaded once (``ssp``: path or validated :class:`System`) and run as often as needed.

    ``record`` names the variables every run records (default: every output); more can be recorded per run
    only if named here, since the bus is laid out once. ``before_instantiate``: an opt-in compatibility hook
    (see :class:`~cosim.master.execution.Execution`).
    """

    def __init__(self, ssp: str | Path | System, record: Sequence[str] | None = None, before_instantiate=None):
        self.system = ssp if isinstance(ssp, System) else read_system(ssp)
        self.record = list(default_record(self.system) if record is None else record)
        self.execution = Execution(self.system, observe=self.record, before_instantiate=before_instantiate)

    def run(self, *, stop: float | None = None, step: float | None = None, start: float | None = None,
            algorithm: str | Algorithm = DEFAULT_ALGORITHM, algorithm_options: Mapping | None = None,
            parameters: Mapping[str, object] | None = None, steps: Mapping[str, float] | None = None,
            decimation: int = 1, observers: Sequence[Observer] = (), raise_errors: bool = True) -> CosimResult:
        """Run once. ``stop``/``step``/``start`` (s) default to the SSP's DefaultExperiment and step annotation
        (then 1 ms); ``parameters`` override the SSP's values; ``steps`` give components their own communication
        step (s). With ``raise_errors=False`` a failure is returned in ``result.error`` (with the trajectories up
        to it) instead of raised."""
        structure = self.system.structure
        stop = structure.stop_time if stop is None else stop
        if stop is None:
            raise CosimError(f"{self.system.file}: no stop time given and the SSP file has no DefaultExperiment "
                             f"stopTime")
        step = (structure.step_size or DEFAULT_STEP) if step is None else step
        start = (structure.start_time or 0.0) if start is None else start
        alg = algorithm if isinstance(algorithm, Algorithm) else make_algorithm(algorithm,
                                                                               **dict(algorithm_options or {}))
        recorder = TimeSeriesRecorder(self.record, decimation=decimation)
        t0 = time.perf_counter()
        error = None
        try:
            self.execution.run(alg, step=step, stop=stop, start=start, steps=steps, parameters=parameters,
                               observers=[recorder, *observers])
        except CosimError as exc:
            if raise_errors:
                exc.partial = CosimResult(recorder.series(), alg.name, step, stop, dict(parameters or {}),
                                          time.perf_counter() - t0, str(exc))
                raise
            error = str(exc)
        ended = self.execution.terminated
        return CosimResult(recorder.series(), alg.name, step, stop, dict(parameters or {}),
                           time.perf_counter() - t0, error, None if ended is None else str(ended))

    def close(self) -> None:
        self.execution.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def cosimulate(ssp: str | Path | System, *, record: Sequence[str] | None = None, before_instantiate=None,
               **run_options) -> CosimResult:
    """Load ``ssp``, run it once (see :meth:`Master.run`) and free the FMUs."""
    with Master(ssp, record=record, before_instantiate=before_instantiate) as master:
        return master.run(**run_options)
