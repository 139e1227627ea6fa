"""The report's runs: which cases and slot fillings it needs, and running them through an injected engine.

:func:`build_report` runs every case for every set (and the loop-at-a-time table) through ``run_case`` (and, if
given, ``reference``) and writes the report with :func:`cosim.study.report.write_report`::

    run_case(case: cosim.study.scenarios.Case, spec: cosim.study.setspec.SetSpec) -> (time, signals)

``time`` is a 1-D array (s) from 0 to ``case.stop_time``; ``signals`` maps at least ``plant.dPe2``,
``plant.dVdc`` and ``plant.dw`` (pu deviations, results.csv column names) to arrays sampled at ``time``. The
co-simulation engine is :func:`cosim.study.runner.case_engine`; the monolithic one
:func:`cosim.study.runner.monolithic_run_case`. ``upfc-cosim report`` (cosim/cli/report.py) is the command.
"""
from __future__ import annotations

import time
from pathlib import Path
from typing import TYPE_CHECKING, Callable, Iterator, Sequence

import numpy as np

from cosim.master.errors import CosimError
from cosim.study.metrics import summarize
from cosim.study.progress import Progress, format_duration
from cosim.study.scenarios import SCENARIO_NAMES, SCENARIOS, Case, cases, get_case
from cosim.study.setspec import SETS, SLOTS, SetSpec

if TYPE_CHECKING:   # cosim.study.report loads matplotlib (0.5 s): imported where used, after --out is checked
    from cosim.study.report import PaperRow, RunRecord

RunCase = Callable[[Case, SetSpec], tuple]

RunMany = Callable[[list], Iterator]
"""``run_many(jobs)``: the runs ``jobs`` lists, ``(what, case, spec)`` with ``what`` "run" or "reference", in any
order and in any processes; yields ``((what, case, spec), (time, signals), wall_s)`` as each one ends (the report's
command runs them on worker processes, cosim/cli/report.py)."""

DEFAULT_SETS = ("mu", "pi", "published")
"""Sets of the report when no ``--set`` is given, those available (``mu`` once designed), in drawing order:
solid mu-based and dashed classical, as in the paper, then the printed controllers dotted."""

LOOP_CASES = ("pe2-step@nominal", "pm-step@nominal")
"""Cases of the loop-at-a-time table: the Pe2 step exercises Kpe2, the Pm step disturbs every loop."""

QUICK_STOP = 6.0
"""Stop time (s) of the reduced grid (``--quick``): 5 s after the disturbance."""


def report_grid(quick: bool = False, stop_time: float | None = None, model: str | None = None) -> list[Case]:
    """Cases of the report: all of the catalogue, or (``quick``) the first nominal case of each scenario.

    ``model`` puts every case that allows it on that plant model (the fault stays nonlinear).
    """
    if quick:
        chosen = [cases(name, "nominal")[0] for name in SCENARIO_NAMES]
        stop_time = QUICK_STOP if stop_time is None else stop_time
    else:
        chosen = list(cases())
    if stop_time is not None:
        chosen = [c.with_stop_time(stop_time) for c in chosen]
    if model is not None:
        chosen = [c.with_model(model) if model in SCENARIOS[c.scenario].models else c for c in chosen]
    return chosen


def loop_configurations(set_label: str) -> list[tuple[str, SetSpec]]:
    """The loop-at-a-time rows for one set: open loop, each loop alone, then all together."""
    return [("none (open loop)", SetSpec.uniform(None))] + [
        (f"{slot} only", SetSpec.single_loop(slot, set_label)) for slot in SLOTS
    ] + [("all", SetSpec.uniform(set_label))]


def _checked(result, case: Case, spec: SetSpec) -> tuple[np.ndarray, dict]:
    try:
        t, signals = result
    except (TypeError, ValueError):
        raise CosimError(f"run_case({case.label}, {spec.label}) must return (time, signals)") from None
    return np.asarray(t, dtype=float), {k: np.asarray(v, dtype=float) for k, v in dict(signals).items()}


class _Runs:
    """Runs each (case, spec) once, timed and summarised, whichever table asks first."""

    def __init__(self, run_case: RunCase, progress: Progress):
        self.run_case, self.progress = run_case, progress
        self.done: dict[tuple[Case, SetSpec], RunRecord] = {}
        self.ready: dict[tuple[str, Case, SetSpec], tuple] = {}

    @staticmethod
    def _label(what: str, case: Case, spec: SetSpec) -> str:
        return f"{case.label}, set {spec.label}" + (", monolithic reference" if what == "reference" else "")

    def run_all(self, run_many: RunMany, jobs: list) -> None:
        """Run ``jobs`` ((what, case, spec)) through ``run_many`` up front; :meth:`get` then takes their results.
        The progress line counts each run as it ends."""
        for (what, case, spec), result, wall in run_many(jobs):
            with self.progress.item(self._label(what, case, spec)):
                self.ready[(what, case, spec)] = (*_checked(result, case, spec), wall)

    def _run(self, what: str, case: Case, spec: SetSpec, engine: RunCase) -> tuple:
        done = self.ready.pop((what, case, spec), None)
        if done is not None:
            return done
        with self.progress.item(self._label(what, case, spec)):
            started = time.perf_counter()
            t, signals = _checked(engine(case, spec), case, spec)
            return t, signals, time.perf_counter() - started

    def get(self, case: Case, spec: SetSpec, reference: RunCase | None = None) -> RunRecord:
        from cosim.study.report import RunRecord

        key = (case, spec)
        if key not in self.done:
            t, signals, wall = self._run("run", case, spec, self.run_case)
            record = RunRecord(case, spec.label, t, signals, summarize(t, signals, case), wall)
            if reference is not None:
                t_ref, signals_ref, record.reference_wall_s = self._run("reference", case, spec, reference)
                record.reference = (t_ref, signals_ref)
            self.done[key] = record
        return self.done[key]


def build_report(
    out_dir,
    run_case: RunCase,
    *,
    sets: Sequence[SetSpec],
    cases: Sequence[Case],
    loop_cases: Sequence[Case] | None = None,
    reference: RunCase | None = None,
    paper_rows: Sequence[PaperRow] = (),
    progress: Progress | None = None,
    progress_stream=None,
    command: str = "upfc-cosim report",
    run_many: RunMany | None = None,
) -> Path:
    """Run every case for every set (and the loop-at-a-time table), then write the report; returns report.md.

    ``loop_cases`` defaults to :data:`LOOP_CASES` (with the grid's stop time); loop rows are made for every set
    given as one plain name (not for slot mixes). The progress line goes to ``progress_stream`` (stderr by default)
    unless a ``progress`` is given. ``run_many`` (:data:`RunMany`), if given, makes every run and reference run of
    the report first, all at once (``run_case`` and ``reference`` are then only the engines' names for the same
    runs); the records are the same either way.
    """
    from cosim.study.report import LoopRecord, ReportInputs, write_report

    started = time.perf_counter()
    sets, cases = list(sets), list(cases)
    if not sets or not cases:
        raise CosimError("the report needs at least one set and one case")
    if loop_cases is None:
        first = cases[0]
        loop_cases = [get_case(label).with_stop_time(first.stop_time) for label in LOOP_CASES]
        loop_cases = [c.with_model(first.model) if first.model in SCENARIOS[c.scenario].models else c
                      for c in loop_cases]
    plain = [s.label for s in sets if s.label in SETS]
    main_keys = {(c, s) for c in cases for s in sets}
    loop_keys = {(c, spec) for label in plain for c in loop_cases for _, spec in loop_configurations(label)}
    total = len(main_keys) * (2 if reference else 1) + len(loop_keys - main_keys)
    progress = progress or Progress(total, "report", stream=progress_stream)
    runs = _Runs(run_case, progress)
    if run_many is not None:   # the slow ones first: the workers then end together
        grid = list(dict.fromkeys((c, s) for c in cases for s in sets))
        loops_only = sorted(loop_keys - main_keys, key=lambda k: (k[0].label, k[1].label))
        jobs = [("reference", c, s) for c, s in grid] if reference else []
        runs.run_all(run_many, jobs + [("run", c, s) for c, s in grid + loops_only])

    main = [runs.get(case, spec, reference) for case in cases for spec in sets]
    main_wall = time.perf_counter() - started
    loops = []
    for label in plain:
        for case in loop_cases:
            for closed, spec in loop_configurations(label):
                record = runs.get(case, spec)
                loops.append(LoopRecord(label, closed, spec.label, case.label, record.summary))
    progress.note(f"runs finished in {format_duration(time.perf_counter() - started)}; writing the report")
    timing = {
        "scenario grid: runs and reference runs (s)": main_wall,
        "loop-at-a-time runs (s)": time.perf_counter() - started - main_wall,
    }
    path = write_report(
        out_dir,
        ReportInputs(runs=main, loops=loops, paper_rows=list(paper_rows), command=command, timing=timing),
    )
    progress.close()
    return path


PRINTED_NOMINAL = {"Vtd": 0.396, "Vtq": 0.953, "Id": 0.4317, "Iq": 0.6601}
"""Stator quantities the paper prints at the nominal point (its "Ed, Eq" are Vtd, Vtq; spec §1)."""


def plant_paper_rows() -> list[PaperRow]:
    """The paper's printed nominal operating point and damping design beside the reconstructed plant's."""
    import math as m

    from controllers.definitions import controller_set
    from cosim.study.monolithic import _controllers, closed_loop_matrices, plant_setup
    from cosim.study.report import PaperRow
    from plant import PlantParams, operating_point
    from plant.linear import electromechanical_mode

    op = operating_point(PlantParams(), load="nominal")
    rows = []
    for name, printed in PRINTED_NOMINAL.items():
        ours = getattr(op, name)
        digits = len(repr(printed).split(".")[1])
        rows.append(PaperRow(f"{name} at nominal loading (pu)", f"{printed}", f"{ours:.{digits + 2}f}",
                             "agrees" if abs(ours - printed) <= 0.5 * 10 ** -digits else "**differs**"))
    for name, printed, tolerance in (("delta", 51.61, 0.25), ("deltaE", 26.9, 0.25)):
        ours = m.degrees(getattr(op, name))
        verdict = "agrees" if abs(ours - printed) <= 0.05 else (
            "within about 0.2° (the table's reactances; spec §5)" if abs(ours - printed) <= tolerance else "**differs**")
        rows.append(PaperRow(f"{'δ' if name == 'delta' else 'δE'} at nominal loading (deg)", f"{printed}",
                             f"{ours:.2f}", verdict))
    p, opp, _ = plant_setup({"plant.load": 0})
    a_cl, *_ = closed_loop_matrices(p, opp, _controllers({"damping": controller_set("pi")["damping"]}, {}))
    mode = electromechanical_mode(a_cl)
    zeta = mode["damping_ratio"]
    rows.append(PaperRow("EM damping ratio with the damping controller, nominal", "0.5 (design value)",
                         f"{zeta:.3f} at {mode['frequency_hz']:.3f} Hz",
                         "agrees" if abs(zeta - 0.5) <= 0.02 else "**differs**"))
    return rows


def default_sets() -> tuple[str, ...]:
    """The sets of :data:`DEFAULT_SETS` that can be built now."""
    from controllers.definitions import available_sets

    return tuple(s for s in DEFAULT_SETS if s in available_sets())


