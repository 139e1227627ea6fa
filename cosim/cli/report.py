"""`upfc-cosim report [--out DIR] [--set SPEC ...] [--quick] [--stop T]`: every scenario for every set, one report.

Parses the options, picks the engine and calls :func:`cosim.study.report_runs.build_report`, which does the work.
Engines: ``--engine cosim`` (default) co-simulates the FMUs through :func:`cosim.study.runner.case_engine` at
``--step``, with the monolithic solution at the same step as the reference of the accuracy table.
``--engine monolithic`` runs everything on the monolithic reference itself (no FMUs, no accuracy table).
"""
from __future__ import annotations

import functools
import os
import sys
import time
from dataclasses import dataclass
from pathlib import Path

from cosim.study.report_runs import DEFAULT_SETS, QUICK_STOP, build_report, default_sets, plant_paper_rows, \
    report_grid
from cosim.study.runner import DEFAULT_FMU_DIR, DEFAULT_STEP, monolithic_run_case
from cosim.study.setspec import parse_set_specs
from cosim.cli.kind import add_kind_argument, resolve_fmu_dir


def add_arguments(parser) -> None:
    parser.add_argument("--out", default="runs/report", metavar="DIR",
                        help="folder for report.md and its PNGs (default %(default)s), replaced as a whole when the "
                             "report is written; a symbolic link is followed (its target is replaced, the link kept)")
    parser.add_argument("--set", action="append", metavar="SPEC", dest="set",
                        help=f"controller set or slot mix, repeatable (default: every available one of {', '.join(DEFAULT_SETS)}); "
                             "e.g. pi or kpe2=pi,kvdc=published,damping=off")
    parser.add_argument("--quick", action="store_true",
                        help=f"reduced grid: one case per scenario at nominal loading, stopped at {QUICK_STOP:g} s")
    parser.add_argument("--stop", type=float, metavar="T", help="stop time of every run (s)")
    parser.add_argument("--engine", choices=("cosim", "monolithic"), default="cosim",
                        help="co-simulate the FMUs (default) or solve each closed loop monolithically")
    parser.add_argument("--model", choices=("nonlinear", "linear"),
                        help="plant model of the step scenarios (default: each case's, nonlinear); "
                             "the fault always runs on the nonlinear plant")
    parser.add_argument("--step", type=float, default=DEFAULT_STEP, metavar="S",
                        help=f"output (and monolithic sampling) step in s (default {DEFAULT_STEP:g})")
    parser.add_argument("--no-loops", action="store_true", help="skip the loop-at-a-time table")
    parser.add_argument("--no-reference", action="store_true", help="skip the monolithic reference runs")
    parser.add_argument("--serial", action="store_true",
                        help="every run in this process, one after another (default: on one worker process per core)")
    parser.add_argument("--fmu-dir", default=str(DEFAULT_FMU_DIR), help=f"where the FMUs are built (default {DEFAULT_FMU_DIR})")
    add_kind_argument(parser)


REPORT_FILES = ("report.md", "*.png")
"""What the report writes into its folder; an existing --out folder must hold nothing else (it is replaced whole)."""


def run(args) -> int:
    from cosim.cli.options import check_numbers, check_run_length
    from cosim.master.outputs import check_output, staged_folder

    out = check_output(args.out, "folder", "--out", owned=REPORT_FILES)
    if args.engine == "cosim":
        check_output(resolve_fmu_dir(args), "folder", "--fmu-dir", cache=True)
    check_numbers(args, positive=("step", "stop"))
    if args.engine == "cosim":
        from cosim.master.cache import check_environment

        check_environment()
    specs = parse_set_specs(args.set, default=default_sets())
    grid = report_grid(args.quick, args.stop, args.model)
    for stop in sorted({case.stop_time for case in grid}):   # what the master would refuse at a run's start
        check_run_length(args.step, stop)

    def monolithic(case, spec):
        return monolithic_run_case(case, spec, args.step, interrupt=getattr(args, "interrupt", None))

    if args.engine == "monolithic":
        run_case, run_reference, paper_rows, close = monolithic, None, plant_paper_rows, None
    else:
        from cosim.study import runner

        run_case, run_reference, close = runner.case_engine(args.fmu_dir, step=args.step, kind=args.kind,
                                                            interrupt=getattr(args, "interrupt", None))
        paper_rows = plant_paper_rows
    run_many = None
    if not args.serial and (os.cpu_count() or 1) > 1:
        if args.engine == "cosim":   # built and checked here, once: the workers only load them
            from cosim.study.runner import ensure_fmus

            for spec in specs:
                ensure_fmus(Path(args.fmu_dir), spec, kind=args.kind)
        run_many = functools.partial(_on_workers, settings=(args.engine, args.fmu_dir, args.step, args.kind),
                                     interrupt=getattr(args, "interrupt", None))
    command = "upfc-cosim report " + " ".join(sys.argv[2:]) if sys.argv[1:2] == ["report"] else "upfc-cosim report"
    try:
        with staged_folder(out) as stage:
            path = build_report(
                stage,
                run_case,
                sets=specs,
                cases=grid,
                loop_cases=[] if args.no_loops else None,
                reference=None if args.no_reference else run_reference,
                paper_rows=paper_rows() if paper_rows else (),
                command=command.strip(),
                run_many=run_many,
            )
    finally:
        if close is not None:
            close()
    print(out / path.name)
    return 0


@dataclass
class _JobDone:
    """What a worker hands back for one run: ``(time, signals)`` and its wall time (s), or the one-line ``error``,
    or the ``signum`` and model ``time_reached`` (s) of a stop request that ended it."""

    result: tuple | None
    wall: float
    error: str | None = None
    signum: int | None = None
    time_reached: float | None = None


_ENGINES: dict = {}
"""A worker process's engines, by settings: its FMUs are loaded once, for every run it makes."""


def _report_job(what, case_label, stop, model, spec_label, settings) -> _JobDone:
    """One run of the report (``what``: "run" or "reference") in a worker process; the case and set as their
    labels (a case carries mapping proxies, which do not pickle)."""
    from cosim.master.errors import CosimError, Interrupted
    from cosim.master.interrupts import installed
    from cosim.study.runner import monolithic_run_case
    from cosim.study.scenarios import get_case
    from cosim.study.setspec import parse_set_spec

    case = get_case(case_label).with_stop_time(stop).with_model(model)
    spec = parse_set_spec(spec_label)
    engine_name, fmu_dir, step, kind = settings
    interrupt = installed()
    started = time.perf_counter()
    try:
        if what == "reference" or engine_name == "monolithic":
            result = monolithic_run_case(case, spec, step, interrupt=interrupt)
        else:
            if settings not in _ENGINES:
                from cosim.study.runner import case_engine

                _ENGINES[settings] = case_engine(fmu_dir, step=step, kind=kind, interrupt=interrupt, built=True)
            result = _ENGINES[settings][0](case, spec)
    except Interrupted as exc:
        return _JobDone(None, time.perf_counter() - started, signum=exc.signum, time_reached=exc.time)
    except CosimError as exc:
        return _JobDone(None, time.perf_counter() - started, error=str(exc))
    return _JobDone(result, time.perf_counter() - started)


def _on_workers(jobs, settings, interrupt):
    """The report's runs on one worker process per core (:mod:`cosim.cli.workers`), as
    :data:`cosim.study.report_runs.RunMany` yields them. A run that fails, a worker that dies or is stopped by a
    signal to it alone, ends the report with one line (the others are stopped); a stop request to this command
    ends it with :class:`~cosim.master.errors.Interrupted` once the runs under way have stopped."""
    from cosim.master.errors import CosimError, Interrupted
    from cosim.master.interrupts import Interrupt
    from cosim.cli.workers import Job, WorkerLost, run_jobs, stopped_alone, worker_count

    interrupt = interrupt or Interrupt(raises=False)
    todo = [Job((what, case, spec), _report_job, (what, case.label, case.stop_time, case.model, spec.label, settings))
            for what, case, spec in jobs]
    reached = []
    for (what, case, spec), done in run_jobs(todo, worker_count(len(todo)), interrupt):
        name = f"{case.label}, set {spec.label}" + (", monolithic reference" if what == "reference" else "")
        if isinstance(done, WorkerLost):
            raise CosimError(f"{name}: {done.message}")
        if done.signum is not None:
            if interrupt.requested:
                reached.append(done.time_reached)
                continue
            at = "" if done.time_reached is None else f" at t = {done.time_reached:.6g} s"
            raise CosimError(f"{name}: {stopped_alone(done.signum, at)}")
        if done.error is not None:
            raise CosimError(f"{name}: {done.error}")
        if not interrupt.requested:
            yield (what, case, spec), done.result, done.wall
    if interrupt.requested:
        times = [t for t in reached if t is not None]
        raise Interrupted(min(times, default=None), interrupt.signum, "the report is not written")
