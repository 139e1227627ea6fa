"""What one row of a sweep is, and how a worker computes it.

A :class:`Task` is (point, controller set, scenario); :func:`evaluate` runs it on the process's cached evaluator
(:mod:`cosim.sweep.engines`) and returns the row: inputs, every index of ``summary.json``, a status, the error
text if it failed, and the seconds it took. Nothing a point can do (an FMU error, a diverging or non-converging
solve, an operating point that does not exist) escapes as an exception: it becomes a row with ``status`` =
``failed``. This module is imported by Dask workers, so it stays light: no plant, no controllers, no Dask.
"""
from __future__ import annotations

import math
import os
import socket
import time
import traceback
from dataclasses import dataclass, replace

from cosim.master.errors import CosimError
from cosim.master.master import DEFAULT_STEP
from fmus.wiring import CUSTOM_LOAD
from cosim.study.metrics import SUMMARY_KEYS, summarize
from cosim.study.scenarios import MODELS, SCENARIO_NAMES, Case, get_scenario
from cosim.study.setspec import parse_set_spec
from cosim.sweep.grid import SPREAD_PARAMETERS, Point
from cosim.sweep.steps import check_run_length

ENGINES = ("cosim", "monolithic")

STATUS_OK, STATUS_FAILED, STATUS_LOST, STATUS_ERROR = "ok", "failed", "lost", "error"
"""Row outcomes: computed; the point itself failed (kept, not retried); the worker was lost (retried on rerun);
an internal error, a bug of upfc-cosim or a worker that cannot set up its engine, not a verdict on the point
(kept with the error text so it can be reported, retried on rerun)."""


def check_point_timeout(seconds) -> None:
    """Raise a one-line CosimError unless ``seconds`` is None or a positive finite number (``--point-timeout``)."""
    if seconds is not None and not (isinstance(seconds, (int, float)) and math.isfinite(seconds) and seconds > 0):
        raise CosimError(f"--point-timeout {seconds!r}: expected a positive number of seconds")


@dataclass(frozen=True)
class Settings:
    """Engine settings shared by every row of one results file (a rerun must use the same)."""

    engine: str = "cosim"
    model: str = "nonlinear"
    step: float = DEFAULT_STEP
    """Communication step of the co-simulation, or the monolithic engine's sample interval (s)."""
    stop: float | None = None
    """Stop time (s); ``None``: the scenario's own (16 s, 15 s after the disturbance)."""
    algorithm: str | None = None
    """Co-simulation algorithm (the master's default if ``None``); unused by the monolithic engine."""
    kind: str | None = None
    """FMU kind of the co-simulated points (``native``, ``native-fmi3``, ``python``: ``--kind``); stored with the
    results, so a resume with another kind is refused. ``None`` for the monolithic engine (no FMUs)."""
    point_timeout: float | None = None
    """Wall-clock limit (s) of one co-simulated point: a point over it is a failed row. Not stored with the
    results (it does not change what a finished row holds), so a rerun may change it. Cosim engine only."""

    def __post_init__(self):
        if self.engine not in ENGINES:
            raise CosimError(f"unknown engine {self.engine!r}; engines: {', '.join(ENGINES)}")
        if self.model not in MODELS:
            raise CosimError(f"unknown plant model {self.model!r}; models: {', '.join(MODELS)}")
        if not (isinstance(self.step, (int, float)) and math.isfinite(self.step) and self.step > 0):
            raise CosimError(f"--step {self.step!r}: expected a positive number of seconds")
        if self.stop is not None and not (math.isfinite(self.stop) and self.stop > 0):
            raise CosimError(f"--stop {self.stop!r}: expected a positive number of seconds")
        check_point_timeout(self.point_timeout)

    def as_dict(self) -> dict:
        return {"engine": self.engine, "model": self.model, "step": self.step, "stop": self.stop,
                "algorithm": self.algorithm, "kind": self.kind}


def scenario_case(label: str, settings: Settings) -> Case:
    """The scenario a sweep label names: ``pe2-step``, ``pm-step``, ``fault`` (10 ms) or ``fault-<N>ms``.

    The loading comes from each point; the case's own (nominal) loading is replaced in :func:`parameters`.
    """
    name, duration = label, None
    if label.startswith("fault-") and label.endswith("ms"):
        try:
            duration = float(label[len("fault-"):-2]) * 1e-3
        except ValueError:
            duration = None
        name = "fault" if duration is not None else label
    if name not in SCENARIO_NAMES:
        raise CosimError(f"unknown scenario {label!r}; scenarios: {', '.join(SCENARIO_NAMES)}, fault-<N>ms")
    case = get_scenario(name).cases[0]
    if duration is not None:
        if not duration > 0:
            raise CosimError(f"scenario {label!r}: expected a positive fault duration")
        case = replace(case, fault_duration=duration)
    case = case.with_model(settings.model)
    if settings.stop is not None:
        case = case.with_stop_time(settings.stop)
    check_run_length(case.stop_time, settings.step)
    return case


def check_set(label: str) -> str:
    """The canonical label of a ``--set`` value (``pi``, ``pi,damping=off``); unknown sets are a one-line error."""
    return parse_set_spec(label).label


@dataclass(frozen=True)
class Task:
    """One row to compute: a point, a controller set (a ``--set`` label) and a scenario label."""

    point: Point
    set: str
    scenario: str

    @property
    def key(self) -> tuple[str, str, str]:
        return (self.point.id, self.set, self.scenario)


def parameters(case: Case, point: Point) -> dict:
    """FMU parameters of one run: the case's scenario at the point's custom loading (``plant.load`` = 3)."""
    params = case.fmu_parameters()
    params.update({"plant.load": CUSTOM_LOAD, "plant.P": float(point.P), "plant.Q": float(point.Q),
                   "plant.Vt0": float(point.Vt)})
    return params


def input_columns(task: Task) -> dict:
    """The row's input columns: point id, loading, the multiplier of every spreadable parameter, set, scenario."""
    row = {"point_id": task.point.id, "P": float(task.point.P), "Q": float(task.point.Q), "Vt": float(task.point.Vt)}
    for name in SPREAD_PARAMETERS:
        row[f"scale_{name}"] = task.point.scale(name)
    row["set"] = task.set
    row["scenario"] = task.scenario
    return row


def empty_indices() -> dict:
    return {k: None for k in SUMMARY_KEYS}


def worker_name() -> str:
    return f"{socket.gethostname()}:{os.getpid()}"


def evaluate(task: Task, settings: Settings, bundle=None, interrupt=None) -> dict:
    """Compute one row (runs on a worker). ``bundle`` carries the FMUs for the cosim engine (see engines).

    ``interrupt`` (:class:`cosim.master.interrupts.Interrupt`): a stop request ends the point at its next step with
    :class:`~cosim.master.errors.Interrupted`, which is never a row (an unfinished point is not data).
    """
    from cosim.sweep.engines import get_evaluator

    row = input_columns(task)
    start = time.perf_counter()
    evaluator = None
    try:
        evaluator = get_evaluator(settings, bundle)     # the worker's engine: its failure is not the point's
        case = scenario_case(task.scenario, settings)
        if settings.engine == "cosim":     # the monolithic engine solves the operating point itself
            check_steady_state(task.point)
        time_s, signals = evaluator.run(task.set, parameters(case, task.point), dict(task.point.scales),
                                        case.stop_time, interrupt=interrupt)
        row.update(summarize(time_s, signals, case))
        row.update(status=STATUS_OK, error=None)
    except Exception as exc:  # every failure of a point is data, not the end of the sweep
        if interrupt is not None:
            interrupt.check()   # ... unless the failure is what a stop request did to it
        row.update(empty_indices())
        verdict = evaluator is not None and is_project_error(exc)    # else a bug, or the worker's set-up
        row.update(status=STATUS_FAILED if verdict else STATUS_ERROR, error=failure_text(exc))
    row["elapsed_s"] = time.perf_counter() - start
    row["worker"] = worker_name()
    return row


def check_steady_state(point: Point) -> None:
    """Raise the plant's one-line error ("no steady state") for a point the network cannot carry, the check of
    ``upfc-cosim plant``, before an FMU turns that point into NaN outputs at t = 0 s."""
    from plant import PlantParams, operating_point

    nominal = PlantParams()
    changed = {k: getattr(nominal, k) * float(v) for k, v in dict(point.scales).items() if float(v) != 1.0}
    operating_point(nominal.with_options(**changed) if changed else nominal, P=point.P, Q=point.Q, Vt=point.Vt)


def evaluate_batch(tasks, settings: Settings, bundle=None) -> list[dict]:
    """:func:`evaluate` for several tasks in one go (one Dask task for many short rows), on a Dask worker: a
    stop request of the worker (:func:`cosim.master.interrupts.install_in_worker`) ends the batch with the rows
    finished so far, never with an exception (that would bring the worker down)."""
    from cosim.master.errors import Interrupted
    from cosim.master.interrupts import installed

    interrupt = installed()
    rows = []
    try:
        for t in tasks:
            rows.append(evaluate(t, settings, bundle, interrupt))
    except Interrupted:
        pass
    return rows


def default_batch(settings: Settings) -> int:
    """Rows per Dask task: 1 where a row takes seconds (every cosim run, the nonlinear monolithic solve); 8 for
    the linear monolithic engine, whose rows take tens of milliseconds, about Dask's own cost per task."""
    return 8 if settings.engine == "monolithic" and settings.model == "linear" else 1


def is_project_error(exc: BaseException) -> bool:
    """Whether ``exc`` is one of the project's own one-line verdicts (:class:`CosimError`: the master, an FMU, a
    diverging run; ``plant.errors.UserInputError``: no steady state), not a bug. By name, so that this module
    does not import the plant."""
    return isinstance(exc, CosimError) or any(c.__name__ == "UserInputError" for c in type(exc).__mro__)


def failure_text(exc: BaseException) -> str:
    """One line: the exception type (unless a project error) and message, plus where it came from if not ours."""
    msg = " ".join(str(exc).split()) or type(exc).__name__
    if is_project_error(exc):
        return msg
    where = traceback.extract_tb(exc.__traceback__)[-1] if exc.__traceback__ else None
    origin = f" ({os.path.basename(where.filename)}:{where.lineno})" if where else ""
    return f"{type(exc).__name__}: {msg}{origin}"


def lost_row(task: Task, reason: str) -> dict:
    """The row of a task whose worker was lost for good (retried by a rerun)."""
    row = input_columns(task)
    row.update(empty_indices())
    row.update(status=STATUS_LOST, error=reason, elapsed_s=None, worker=None)
    return row



def worker_version() -> str:
    """The upfc-cosim version a process runs (checked on every worker before a sweep)."""
    try:
        from importlib.metadata import version

        return version("upfc-cosim")
    except Exception:
        import cosim

        return getattr(cosim, "__version__", "source")
