"""Observers: what is recorded while a co-simulation runs.

An observer names the variables it needs (``variables``, ``"instance.variable"``; the execution puts them on its
bus) and is called ``start(execution, clock)`` after initialization (t0), ``step_complete(n)`` after each macro
step (t_n = clock(n), s) and ``finish(n, error)`` once at the end, also when the run fails, so what was recorded up
to the failure is kept.

:class:`TimeSeriesRecorder` keeps chosen variables in memory, every ``decimation``-th step; :func:`write_csv`
writes what it holds; :class:`CsvWriter` streams the same rows to a file while the run goes on. Both write under a
temporary name beside the file and rename it into place when done (:func:`cosim.master.outputs.atomic_file`): the
file's name holds its old content or the new complete one, never a half-written file.
"""
from __future__ import annotations

import array
import math
import time as _time
from contextlib import ExitStack
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import numpy as np

from cosim.master.errors import CosimError
from cosim.master.outputs import atomic_file


class Observer:
    """Base class (does nothing)."""

    variables: tuple[str, ...] = ()

    def start(self, execution, clock) -> None:
        pass

    def step_complete(self, n: int) -> None:
        pass

    def finish(self, n: int, error: Exception | None) -> None:
        pass


class WallClockLimit(Observer):
    """Stops a run that has spent more than ``seconds`` of wall-clock time since its start (a co-simulation that
    crawls, e.g. an iterative step that keeps iterating): raises a CosimError naming the limit and the simulated
    time reached. Checks the clock every ``every`` macro steps (a few nanoseconds per step)."""

    def __init__(self, seconds: float, every: int = 64):
        if not (isinstance(seconds, (int, float)) and math.isfinite(seconds) and seconds > 0):
            raise CosimError(f"wall-clock limit {seconds!r}: expected a positive number of seconds")
        self.seconds, self.every = float(seconds), max(1, int(every))
        self._deadline, self._clock = math.inf, None

    def start(self, execution, clock) -> None:
        self._deadline, self._clock = _time.perf_counter() + self.seconds, clock

    def step_complete(self, n: int) -> None:
        if n % self.every == 0 and _time.perf_counter() > self._deadline:
            raise CosimError(f"wall-clock limit of {self.seconds:g} s reached at t = {self._clock(n):g} s of "
                             f"{self._clock.stop:g} s")


@dataclass(frozen=True)
class TimeSeries:
    """Recorded values: ``time`` (s, shape (k,)), ``columns`` (``"instance.variable"``), ``values`` (k, m).

    ``complete`` is False when the run stopped early (the rows end at the last completed step).
    """

    time: np.ndarray
    columns: tuple[str, ...]
    values: np.ndarray
    complete: bool = True
    error: str | None = None

    def __getitem__(self, column: str) -> np.ndarray:
        try:
            return self.values[:, self.columns.index(column)]
        except ValueError:
            raise KeyError(f"{column!r} was not recorded (recorded: {', '.join(self.columns)})") from None

    def __len__(self) -> int:
        return len(self.time)

    def as_dict(self) -> dict[str, np.ndarray]:
        """``{"time": ..., column: ...}`` (the layout the metrics and plots read)."""
        out = {"time": self.time}
        out.update({c: self.values[:, k] for k, c in enumerate(self.columns)})
        return out


class TimeSeriesRecorder(Observer):
    """Records ``variables`` at t0 and then every ``decimation``-th macro step, in memory.

    Each record copies the whole bus (a few hundred nanoseconds); columns are picked out when
    :meth:`series` is called.
    """

    def __init__(self, variables: Sequence[str], decimation: int = 1):
        if int(decimation) != decimation or decimation < 1:
            raise CosimError(f"decimation must be a positive integer, got {decimation!r}")
        self.variables = tuple(variables)
        self.decimation = int(decimation)
        self._execution = None

    def start(self, execution, clock) -> None:
        slots = _numeric_slots(execution, self.variables)  # may refuse: the recorder then never started
        self._execution = execution
        self._clock = clock
        self._real_cols = [(k, s.index) for k, s in enumerate(slots) if s.bus == "real"]
        self._int_cols = [(k, s.index) for k, s in enumerate(slots) if s.bus == "int"]
        self._bus, self._ibus = execution.bus, execution.ibus
        self._real = array.array("d")
        self._int = array.array("i")
        self._steps = array.array("q")
        self._error = None
        self._complete = False
        self._record(0)

    def _record(self, n: int) -> None:
        self._steps.append(n)
        self._real.extend(self._bus)
        if self._int_cols:
            self._int.extend(self._ibus)

    def step_complete(self, n: int) -> None:
        if n % self.decimation == 0:
            self._steps.append(n)
            self._real.extend(self._bus)
            if self._int_cols:
                self._int.extend(self._ibus)

    def finish(self, n: int, error: Exception | None) -> None:
        self._complete = error is None
        self._error = None if error is None else str(error)
        if error is None and n % self.decimation:
            self._record(n)  # always end with the stop time

    def series(self) -> TimeSeries:
        """What has been recorded so far."""
        if self._execution is None:
            return TimeSeries(np.zeros(0), self.variables, np.zeros((0, len(self.variables))), False)
        k = len(self._steps)
        values = np.empty((k, len(self.variables)))
        if self._real_cols:
            real = np.frombuffer(self._real, dtype=np.float64).reshape(k, len(self._bus))
            values[:, [c for c, _ in self._real_cols]] = real[:, [i for _, i in self._real_cols]]
        if self._int_cols:
            ints = np.frombuffer(self._int, dtype=np.int32).reshape(k, len(self._ibus))
            values[:, [c for c, _ in self._int_cols]] = ints[:, [i for _, i in self._int_cols]]
        time = np.array([self._clock(int(s)) for s in self._steps])
        return TimeSeries(time, self.variables, values, self._complete, self._error)


def _numeric_slots(execution, variables):
    """The bus slots of ``variables``; a String among them is refused in one line (records hold numbers)."""
    slots = [execution.slot(v) for v in variables]
    for v, s in zip(variables, slots):
        if s.bus == "str":
            raise CosimError(f"{execution.system.file}: cannot record {v}: it is a String and records hold numbers "
                             f"(read it with Execution.value or an observer of your own)",
                             file=execution.system.file, component=s.component, variable=s.variable)
    return slots


def write_csv(series: TimeSeries, path: str | Path) -> Path:
    """Write ``time`` then every column (``instance.variable``) to ``path``; floats round-trip exactly. Atomic: on
    any error ``path`` keeps its old content."""
    path = Path(path)
    with atomic_file(path) as tmp, open(tmp, "w", newline="") as f:
        f.write(",".join(("time",) + tuple(series.columns)) + "\n")
        f.writelines(_row(t, row) for t, row in zip(series.time.tolist(), series.values.tolist()))
    return path


def _row(t: float, row) -> str:
    """One CSV line: Python's shortest round-trip ``repr`` of each float ('nan', 'inf', '-inf' included)."""
    return f"{t!r},{','.join(map(repr, row))}\n"


def read_csv(path: str | Path) -> TimeSeries:
    """Read a file written by :func:`write_csv` (or :class:`CsvWriter`)."""
    path = Path(path)
    with open(path) as f:
        header = f.readline().strip().split(",")
    if not header or header[0] != "time":
        raise CosimError(f"{path}: not a results file (first column must be 'time')")
    data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    if data.size == 0:
        data = np.zeros((0, len(header)))
    return TimeSeries(data[:, 0], tuple(header[1:]), data[:, 1:])


class CsvWriter(Observer):
    """Streams ``variables`` to a CSV file every ``decimation``-th step, under a temporary name beside ``path``
    that is renamed onto it when the run ends: complete, or up to the last recorded step when the run fails. A
    run stopped by Ctrl-C / SIGTERM (:class:`~cosim.master.errors.Interrupted`) discards it: ``path`` keeps what it
    held before."""

    def __init__(self, path: str | Path, variables: Sequence[str], decimation: int = 1):
        if int(decimation) != decimation or decimation < 1:
            raise CosimError(f"decimation must be a positive integer, got {decimation!r}")
        self.path = Path(path)
        self.variables = tuple(variables)
        self.decimation = int(decimation)
        self._file = None
        self._output = ExitStack()

    def start(self, execution, clock) -> None:
        self._clock = clock
        slots = _numeric_slots(execution, self.variables)
        self._getters = [(execution.bus if s.bus == "real" else execution.ibus, s.index) for s in slots]
        self._output = ExitStack()
        try:
            self._file = self._output.enter_context(open(self._output.enter_context(atomic_file(self.path)), "w",
                                                         newline=""))
            self._file.write(",".join(("time",) + self.variables) + "\n")
            self._write(0)
        except BaseException as exc:
            self._end(exc)
            raise

    def _write(self, n: int) -> None:
        self._file.write(_row(self._clock(n), [float(b[i]) for b, i in self._getters]))

    def step_complete(self, n: int) -> None:
        if n % self.decimation == 0:
            self._write(n)

    def finish(self, n: int, error: Exception | None) -> None:
        if self._file is None:
            return
        try:
            if error is None and n % self.decimation:
                self._write(n)
        except BaseException as exc:
            self._end(exc)
            raise
        # a failed run's rows up to the failure are kept; a stopped one (Ctrl-C, SIGTERM) leaves the old file
        self._end(error if isinstance(error, KeyboardInterrupt) else None)

    def _end(self, error: BaseException | None) -> None:
        """Close the file: renamed into place, or with ``error`` removed (``path`` untouched)."""
        self._file = None
        if error is None:
            self._output.close()
        else:
            self._output.__exit__(type(error), error, error.__traceback__)
