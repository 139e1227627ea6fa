"""Runs the study's cases: the glue between the builder, the SSP files, the master and the reference.

This is command-level code (it may build FMUs and call the monolithic reference); the master's own modules
(``structure``, ``execution``, ``algorithms``, ``observers``) stay free of ``plant/`` and ``controllers/``.

A case (``cosim.study.scenarios.Case``) with a slot filling (``cosim.study.setspec.SetSpec``) becomes one SSP file whose
parameter bindings carry the whole scenario, so the run can be replayed from that file by any SSP tool. The
:class:`CosimRunner` keeps one :class:`~cosim.master.execution.Execution` per slot filling and resets it between cases
(FMUs loaded once).

Loop independence: :func:`check_local_inputs` refuses a structure in which a controller sees anything but its
own local measurement (its reference is a parameter of its own FMU).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Mapping

import numpy as np

from cosim.master.errors import CosimError
from cosim.study.scenarios import Case
from cosim.study.setspec import SLOTS, SetSpec

DEFAULT_FMU_DIR = Path("build/fmus")
"""Where ``upfc-cosim build`` writes the FMUs and the per-set SSP files, and every command looks for them."""
# The master's defaults (Gauss-Seidel at 1 ms, stable for every set at every loading; docs/master.md) are the study's.
from cosim.master.master import DEFAULT_ALGORITHM, DEFAULT_STEP  # noqa: E402

from fmus.wiring import MEASUREMENT, PLANT, PLANT_SIGNALS  # noqa: E402

#: The one local measurement each controller slot may read (plant output), from fmus/wiring.py.
LOCAL_MEASUREMENT = {slot: (PLANT, output) for slot, output in MEASUREMENT.items()}


def slot_fmus(spec: SetSpec) -> dict[str, str | None]:
    """Instance -> FMU name (None for a slot switched off) of a slot filling."""
    from fmus.components import PLANT_FMU, controller_fmu_name

    out: dict[str, str | None] = {"plant": PLANT_FMU}
    for slot, source in spec.sources().items():
        out[slot] = None if source is None else controller_fmu_name(source, slot)
    return out


def case_parameters(case: Case, spec: SetSpec) -> dict[str, object]:
    """The case's FMU parameters (``instance.variable``), without those of slots that are switched off."""
    active = set(spec.active_slots) | {"plant"}
    return {k: v for k, v in case.fmu_parameters().items() if k.split(".", 1)[0] in active}


def _sources_newer_than(stamp: Path) -> bool:
    """Whether any source an FMU is built from (plant/, controllers/, fmus/, the designs) changed after ``stamp``."""
    import controllers
    import fmus
    import plant

    when = stamp.stat().st_mtime
    for package in (plant, controllers, fmus):
        root = Path(package.__file__).parent
        for path in root.rglob("*"):
            if path.suffix in (".py", ".json", ".c", ".h") and "__pycache__" not in path.parts and path.stat().st_mtime > when:
                return True
    return False


def ensure_fmus(fmu_dir: Path, spec: SetSpec, say=None, kind: str | None = None) -> bool:
    """Build the FMUs (and the per-set SSP files) the slot filling needs if they are missing or stale.

    Quick test first, make-style: every set's SSP file and the build manifest exist and no source is newer than
    the manifest; only otherwise the builder runs (it compares exact fingerprints and rebuilds what changed; its
    fingerprints need python-control, a 2 s import the main job otherwise never pays). ``kind``
    (:data:`fmus.kinds.KINDS`; default: the folder's own, else python) is what is built. Then every FMU the set
    uses must be the one the build wrote (:func:`fmus.identity.check_fmus`: modelIdentifier = file name, GUID as
    the manifest records), else a one-line :class:`CosimError` naming the file. Returns True if it built.
    """
    import json

    from fmus.identity import check_fmus
    from fmus.kinds import MANIFEST, kind_of

    kind = kind or kind_of(fmu_dir) or "python"

    sets = spec.sets_used or ("pi",)
    names = sorted({name for name in slot_fmus(spec).values() if name is not None})
    manifest = Path(fmu_dir) / MANIFEST
    try:
        guids = json.loads(manifest.read_text()).get("guids", {})
    except (OSError, ValueError, AttributeError):
        guids = {}
    built = False
    if not (kind_of(fmu_dir) == kind and all((Path(fmu_dir) / f"{s}.ssp").is_file() for s in sets)
            and all(n in guids for n in names) and not _sources_newer_than(manifest)):
        from fmus.builder import build

        build(fmu_dir, sets=sets, log=say, kind=kind)
        built = True
    check_fmus(fmu_dir, names)   # each FMU is the one the build wrote (not another copied under its name)
    return built


def write_case_ssp(path: Path, case: Case, spec: SetSpec, fmu_dir: Path, step: float) -> Path:
    """One self-contained SSP archive for this case and slot filling (scenario in its parameter bindings)."""
    from fmus.ssp import SspScenario, write_ssp

    by_instance: dict[str, dict] = {}
    for key, value in case_parameters(case, spec).items():
        inst, name = key.split(".", 1)
        by_instance.setdefault(inst, {})[name] = value
    scenario = SspScenario(parameters=by_instance, stop_time=case.stop_time, step_size=step, name=case.label)
    path.parent.mkdir(parents=True, exist_ok=True)
    return write_ssp(path, slot_fmus(spec), fmu_dir, scenario)


def check_local_inputs(system) -> dict[str, str]:
    """Check that each controller reads only its own local measurement; returns slot -> a one-line description.

    Raises :class:`CosimError` naming the file, the controller and the offending connection otherwise (``file``,
    ``component``: the controller, ``variable``: its input the connection ends at).
    """
    lines = {}
    for slot in SLOTS:
        if slot not in system.component_names:
            lines[slot] = "off (its plant input is bound to 0)"
            continue
        feeds = [c for c in system.connections if c.end_element == slot]
        want = LOCAL_MEASUREMENT[slot]
        for c in feeds:
            if (c.start_element, c.start_connector) != want or c.end_connector != "u":
                raise CosimError(f"{system.file}: controller '{slot}' reads {c.start_element}.{c.start_connector} "
                                 f"into {slot}.{c.end_connector}; expected only its local measurement "
                                 f"{want[0]}.{want[1]} -> {slot}.u", file=system.file, component=slot,
                                 variable=c.end_connector)
        if len(feeds) != 1:
            raise CosimError(f"{system.file}: controller '{slot}' has {len(feeds)} connected inputs; expected "
                             f"exactly one, {want[0]}.{want[1]} -> {slot}.u", file=system.file, component=slot)
        lines[slot] = f"reads only {want[0]}.{want[1]} (its reference: its own parameters ref_step_*)"
    return lines


@dataclass
class CaseRun:
    """One co-simulated case: samples, the SSP file that reproduces it, and wall time (s)."""

    time: np.ndarray
    signals: dict[str, np.ndarray]
    ssp: Path
    wall_s: float
    complete: bool = True
    error: str | None = None
    terminated: str | None = None
    """A component's request to end the simulation (the one-line message naming it); ``time`` ends there."""


class CosimRunner:
    """Co-simulates cases through the master, one reusable Execution per slot filling.

    ``steps`` gives controller slots their own communication step (s, a multiple of ``step``); ``built`` says the
    FMUs in ``fmu_dir`` are known to be up to date (a worker process after its parent built them); ``interrupt``
    (:class:`cosim.master.interrupts.Interrupt`) is the stop request every run checks at its step boundaries.
    ``fmu_dir`` holds one kind's FMUs (:mod:`fmus.kinds`); ``kind`` is what is built into it when it is empty
    (default: python). Without ``fmu_dir``: ``build/fmus/<kind>``, the kind native where it was built.
    """

    def __init__(self, fmu_dir: Path | str | None = None, algorithm: str = DEFAULT_ALGORITHM,
                 step: float = DEFAULT_STEP, steps: Mapping[str, float] | None = None,
                 ssp_dir: Path | str | None = None, say=None, built: bool = False, interrupt=None,
                 kind: str | None = None):
        from cosim.master.algorithms import make_algorithm

        make_algorithm(algorithm)                    # an unknown name fails now, in one line
        if not (isinstance(step, (int, float)) and math.isfinite(step) and step > 0):
            raise CosimError(f"--step must be a positive number of seconds, got {step!r}")
        from fmus.kinds import kind_of, resolve

        if fmu_dir is None:
            fmu_dir, kind = resolve(DEFAULT_FMU_DIR, kind)
        self.fmu_dir = Path(fmu_dir)
        self.kind = kind or kind_of(self.fmu_dir) or "python"   # what ensure_fmus builds into an empty fmu_dir
        self.algorithm, self.step, self.steps = algorithm, float(step), dict(steps or {})
        self.ssp_dir = Path(ssp_dir) if ssp_dir is not None else self.fmu_dir / "cases"
        self.say = say
        self._executions: dict[SetSpec, object] = {}
        self._built: set[str] = set()
        self._all_built = built        # the caller has built the FMUs already: skip the staleness check
        self.interrupt = interrupt

    def _execution(self, case: Case, spec: SetSpec, ssp: Path):
        from cosim.master.execution import Execution
        from cosim.master.ssp import read_system

        ex = self._executions.get(spec)
        if ex is None:
            system = read_system(ssp)
            check_local_inputs(system)
            observe = list(PLANT_SIGNALS) + [f"{s}.y" for s in spec.active_slots]
            ex = Execution(system, observe=observe, interrupt=self.interrupt)
            self._executions[spec] = ex
        return ex

    def run(self, case: Case, spec: SetSpec, ssp_path: Path | None = None) -> CaseRun:
        """Co-simulate ``case`` with slot filling ``spec``; writes the case's SSP file first."""
        from cosim.master.algorithms import make_algorithm

        missing = [s for s in spec.sets_used if s not in self._built]
        if missing and not self._all_built:
            ensure_fmus(self.fmu_dir, spec, self.say, self.kind)
            self._built.update(spec.sets_used)
        ssp = ssp_path or self.ssp_dir / f"{spec.slug}.ssp"
        if spec not in self._executions or ssp_path is not None:
            write_case_ssp(ssp, case, spec, self.fmu_dir, self.step)
        ex = self._execution(case, spec, ssp)
        columns = list(PLANT_SIGNALS) + [f"{s}.y" for s in spec.active_slots]
        steps = {slot: h for slot, h in self.steps.items() if slot in spec.active_slots}
        try:
            return run_recorded(ex, make_algorithm(self.algorithm), columns, step=self.step, stop=case.stop_time,
                                parameters=case_parameters(case, spec), steps=steps, ssp=ssp)
        except RunFailed:
            self._executions.pop(spec, None)
            try:
                ex.close()
            except Exception:  # noqa: BLE001 - the run already failed; its error is the one to report
                pass
            raise

    def close(self) -> None:
        for ex in self._executions.values():
            ex.close()
        self._executions.clear()


class RunFailed(CosimError):
    """A co-simulation stopped early; ``partial`` holds what was recorded up to the failure."""

    def __init__(self, message: str, partial: CaseRun, cause: CosimError | None = None):
        facts = {k: getattr(cause, k, None) for k in ("file", "component", "variable", "fmi_function", "status",
                                                      "time")}
        super().__init__(message, partial=partial, **facts)


def run_recorded(execution, algorithm, columns, *, step: float, stop: float, start: float = 0.0,
                 parameters: Mapping[str, object] | None = None, steps: Mapping[str, float] | None = None,
                 observers=(), ssp: Path | str | None = None, interrupt=None) -> CaseRun:
    """The study's one way of running an :class:`~cosim.master.execution.Execution` (the case runner, ``run_ssp``
    and the sweep's points): record ``columns`` (``instance.variable``) at every macro step (s: ``step``,
    ``stop``, ``start``), with ``parameters`` over the SSP's and further ``observers``; returns a
    :class:`CaseRun`. A :class:`CosimError` becomes :class:`RunFailed`, carrying the record up to the failure
    and the error's facts; anything else (Ctrl-C) passes through untouched. ``interrupt``
    (:class:`cosim.master.interrupts.Interrupt`) replaces the execution's own stop request for this run."""
    import time as _time

    from cosim.master.observers import TimeSeriesRecorder

    recorder = TimeSeriesRecorder(columns)
    started = _time.perf_counter()
    error = None
    try:
        execution.run(algorithm, step=step, stop=stop, start=start, steps=steps, parameters=parameters,
                      observers=[recorder, *observers], interrupt=interrupt)
    except CosimError as exc:
        error = exc
    series = recorder.series()
    ended = getattr(execution, "terminated", None)
    run = CaseRun(series.time, {c: series[c] for c in columns}, Path(ssp or execution.system.file),
                  _time.perf_counter() - started, series.complete, None if error is None else str(error),
                  None if ended is None or error is not None else str(ended))
    if error is not None:
        raise RunFailed(str(error), run, error)
    return run


def ssp_outputs(system) -> list[str]:
    """Every Real, Integer, Boolean and Enumeration output of every component (``instance.variable``), in file
    order (Strings are not recorded: docs/master.md, "results.csv")."""
    from cosim.master.master import default_record

    return default_record(system)


def run_ssp(path: Path | str, algorithm: str = DEFAULT_ALGORITHM, step: float | None = None,
            stop: float | None = None, steps: Mapping[str, float] | None = None, interrupt=None) -> CaseRun:
    """Co-simulate an SSP file as it is (its own parameter bindings), recording every output.

    ``step`` and ``stop`` (s) default to the file's fixed-step annotation (else 1 ms) and DefaultExperiment stop
    time. Raises a one-line :class:`CosimError` for a file that cannot run, :class:`RunFailed` (with the samples
    up to the failure) for a run that stops early.
    """
    from cosim.master.algorithms import make_algorithm
    from cosim.master.execution import Execution
    from cosim.master.ssp import read_system

    chosen = make_algorithm(algorithm)
    system = read_system(path)
    step = step if step is not None else (system.structure.step_size or DEFAULT_STEP)
    stop = stop if stop is not None else system.structure.stop_time
    if stop is None:
        raise CosimError(f"{system.file}: the file gives no stop time (DefaultExperiment stopTime); pass --stop")
    columns = ssp_outputs(system)
    with Execution(system, observe=columns, interrupt=interrupt) as ex:
        return run_recorded(ex, chosen, columns, step=step, stop=stop, start=system.structure.start_time or 0.0,
                            steps=steps, ssp=path)


def case_engine(fmu_dir: Path | str | None = None, step: float = DEFAULT_STEP, **settings) -> tuple:
    """``(run_case, run_reference, close)`` for the report: ``run_case(case, spec) -> (time, signals)``
    co-simulates through one :class:`CosimRunner` (``fmu_dir``, ``step`` in s, further ``settings`` of the
    runner), ``run_reference`` solves the same case monolithically at the same ``step``; ``close()`` frees the
    FMUs. Nothing is kept at module level: two engines with different steps can live side by side."""
    runner = CosimRunner(fmu_dir, step=step, **settings)

    def run_case(case: Case, spec: SetSpec) -> tuple:
        run = runner.run(case, spec)
        return run.time, run.signals

    def run_reference(case: Case, spec: SetSpec) -> tuple:
        return monolithic_run_case(case, spec, runner.step, interrupt=runner.interrupt)

    return run_case, run_reference, runner.close


def run_reference(case: Case, spec: SetSpec, step: float = DEFAULT_STEP) -> tuple:
    """``(time, signals)`` of the same case from the monolithic reference (no FMUs)."""
    return monolithic_run_case(case, spec, step)


def monolithic_run_case(case: Case, spec: SetSpec, step: float = DEFAULT_STEP, interrupt=None) -> tuple:
    """The case solved as one model (``cosim.study.monolithic``) with the controllers ``spec`` names; ``(time, signals)``.

    Parameters of a slot that is switched off are dropped, as a master drops them for an absent FMU instance.
    ``interrupt``: Ctrl-C / SIGTERM end the solution within a fraction of a second with the model time reached
    (:func:`cosim.study.monolithic.simulate`).
    """
    from controllers.definitions import controller_set
    from cosim.study.monolithic import simulate

    sources = spec.sources()
    sets = {name: controller_set(name) for name in spec.sets_used}
    slots = {slot: (sets[src][slot] if src else None) for slot, src in sources.items()}
    parameters = case_parameters(case, spec)
    run = simulate(slots, parameters, stop=case.stop_time, step=step, model=case.model, interrupt=interrupt)
    return run.time, run.signals
