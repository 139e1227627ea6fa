"""``upfc-cosim run``: co-simulate a scenario with one or more controller sets (or solve it monolithically).

With no options this is the main job: build the FMUs if missing or stale, co-simulate the 0.1 pu Pe2 reference
step at nominal loading with the mu set and the PI set, write ``runs/latest/`` and print the comparison table.
Files: ``results-<set>.csv`` (``results.csv`` with one set), ``summary.json``, a PNG in the paper's layout, and
the SSP file of every co-simulated set (it replays the run in any SSP tool). A run that fails mid-way still
writes what it computed, then exits non-zero with a one-line error; a run that recorded nothing writes nothing,
and a run that lost a set does not replace an earlier run (it goes to a dated sibling folder; docs/master.md,
"Errors").
"""
from __future__ import annotations

import json
import math
import os
import sys
import threading
import time
from dataclasses import dataclass
from pathlib import Path

from cosim.master.errors import CosimError
from cosim.study.scenarios import LOADINGS, SCENARIO_NAMES, cases
from cosim.study.setspec import SLOTS, parse_set_specs
from cosim.cli.kind import add_kind_argument, resolve_fmu_dir

from cosim.master.algorithms import ALGORITHMS  # noqa: E402
from cosim.study.runner import DEFAULT_ALGORITHM, DEFAULT_FMU_DIR, DEFAULT_STEP  # noqa: E402


def add_arguments(parser) -> None:
    parser.add_argument("--scenario", help="one of " + ", ".join(SCENARIO_NAMES) + " (default pe2-step)")
    parser.add_argument("--load", help="loading: " + ", ".join(LOADINGS) + " (default nominal)")
    parser.add_argument("--fault-ms", type=float, help="fault duration in ms (the fault scenario's cases: "
                        "10 or 15 at nominal, 12 at heavy; default the first)")
    parser.add_argument("--set", action="append", dest="set", metavar="SPEC",
                        help="controller set or slot filling, repeatable (default: mu and pi); e.g. pi, or "
                             "kpe2=pi,kvdc=published,damping=off")
    parser.add_argument("--algorithm", default=None, help="co-simulation algorithm: " + ", ".join(ALGORITHMS)
                        + f" (default {DEFAULT_ALGORITHM})")
    parser.add_argument("--step", type=float, default=None,
                        help=f"macro (communication) step in s (default {DEFAULT_STEP:g}, or with --ssp the file's own)")
    parser.add_argument("--controller-step", action="append", default=[], metavar="SLOT=S",
                        help="own communication step of a controller slot in s (a multiple of --step), repeatable")
    parser.add_argument("--stop", type=float, help="stop time in s (default 16: 15 s after the disturbance at 1 s)")
    parser.add_argument("--model", choices=("nonlinear", "linear"), help="plant model (default: the scenario's)")
    parser.add_argument("--engine", choices=("cosim", "monolithic"), default="cosim",
                        help="co-simulate the FMUs (default) or solve the closed loop as one model")
    parser.add_argument("--out", default="runs/latest",
                        help="output folder (default runs/latest), replaced as a whole when the run ends; a symbolic "
                             "link is followed (its target is replaced, the link kept)")
    parser.add_argument("--fmu-dir", default=str(DEFAULT_FMU_DIR), help=f"where the FMUs are built (default {DEFAULT_FMU_DIR})")
    add_kind_argument(parser)
    parser.add_argument("--no-plot", action="store_true", help="skip the PNG")
    parser.add_argument("--ssp", metavar="FILE",
                        help="co-simulate this SSP file as it is (its own parameter bindings; stop time and step "
                             "from the file unless --stop / --step), writing every output to DIR/results.csv; "
                             "--scenario, --load, --fault-ms, --set, --model and --engine monolithic are refused")


RUN_FILES = ("results.csv", "results-*.csv", "summary.json", "*.png", "*.ssp")
"""What a run writes into its folder; an existing --out folder must hold nothing else (it is replaced whole)."""


def check_outputs(args) -> Path:
    """The output folders, checked before any work (:func:`cosim.master.outputs.check_output`); returns --out."""
    from cosim.master.outputs import check_output

    out = check_output(args.out, "folder", "--out", owned=RUN_FILES)
    if args.ssp is None and args.engine == "cosim":
        check_output(resolve_fmu_dir(args), "folder", "--fmu-dir", cache=True)
    return out


def _case(args):
    args.scenario = args.scenario or "pe2-step"
    args.load = args.load or "nominal"
    chosen = cases(args.scenario, args.load)
    if args.fault_ms is not None:
        if args.scenario != "fault":
            raise CosimError("--fault-ms applies only to --scenario fault")
        chosen = [c for c in chosen if abs(c.fault_duration * 1e3 - args.fault_ms) < 1e-9]
        if not chosen:
            allowed = ", ".join(f"{c.fault_duration * 1e3:g}" for c in cases("fault", args.load))
            raise CosimError(f"--fault-ms {args.fault_ms:g}: the fault at {args.load} loading lasts {allowed} ms")
    case = chosen[0]
    if args.stop is not None:
        if not (math.isfinite(args.stop) and args.stop > 0):
            raise CosimError(f"--stop {args.stop}: expected a positive time in s")
        case = case.with_stop_time(args.stop)
        if case.clearing_time is not None and case.clearing_time > case.stop_time:
            raise CosimError(f"--stop {args.stop:g} s: the fault ({case.fault_duration * 1e3:g} ms from "
                             f"{case.event_time:g} s) is longer than the run")
    if args.model is not None:
        case = case.with_model(args.model)
    return case


def _steps(args, stop: float | None = None, algorithm: str | None = None) -> dict[str, float]:
    """``--controller-step`` as slot -> s, each a positive multiple of --step; with ``stop`` (s) each must also
    divide the run, and with ``algorithm`` a step other than --step needs one that takes several rates."""
    out = {}
    for item in args.controller_step:
        slot, _, value = item.partition("=")
        if slot not in SLOTS:
            raise CosimError(f"--controller-step {item!r}: unknown slot {slot!r}; expected one of {', '.join(SLOTS)}")
        try:
            h = float(value)
        except ValueError:
            raise CosimError(f"--controller-step {item!r}: expected SLOT=SECONDS") from None
        base = args.step if args.step is not None else DEFAULT_STEP
        ratio = h / base
        if not (h > 0 and math.isfinite(h)) or abs(ratio - round(ratio)) > 1e-9 or round(ratio) < 1:
            raise CosimError(f"--controller-step {item!r}: expected a positive multiple of --step {base:g} s")
        if stop is not None and (h > stop or abs(stop / h - round(stop / h)) > 1e-9 * max(1.0, stop / h)):
            raise CosimError(f"--controller-step {item!r}: expected a step that divides the run, --stop {stop:g} s")
        if algorithm is not None and round(ratio) != 1 and not ALGORITHMS[algorithm].supports_multirate:
            raise CosimError(f"--controller-step {item!r}: the {algorithm} algorithm takes one communication step "
                             f"for every FMU; expected --step alone, or another --algorithm")
        out[slot] = h
    return out


@dataclass(frozen=True)
class _Plan:
    """A scenario run's checked arguments: the case, the slots' own steps (s), the sets, the algorithm."""

    case: object
    steps: dict
    specs: list
    algorithm: str


def _plan(args) -> _Plan:
    """Every argument of a scenario run checked before any work, each refusal one line (what the master would
    refuse only at its first step included: the step in whole nanoseconds, a whole number of steps, at most
    :data:`cosim.cli.options.MAX_STEPS` of them, controller steps that divide the run)."""
    from cosim.cli.options import check_run_length

    if args.step is None:
        args.step = DEFAULT_STEP
    case = _case(args)
    check_run_length(args.step, case.stop_time)
    algorithm = args.algorithm or DEFAULT_ALGORITHM
    if algorithm not in ALGORITHMS:
        raise CosimError(f"--algorithm {algorithm!r}: expected one of {', '.join(ALGORITHMS)}")
    steps = _steps(args, case.stop_time, algorithm if args.engine == "cosim" else None)
    return _Plan(case, steps, parse_set_specs(args.set, default=default_specs()), algorithm)


def default_specs() -> list[str]:
    """mu and pi, or published and pi while the mu design file does not exist (checked without importing
    controllers.definitions, whose python-control import costs seconds)."""
    from pathlib import Path

    import controllers

    designed = (Path(controllers.__file__).parent / "designs" / "mu.json").is_file()
    return ["mu", "pi"] if designed else ["published", "pi"]


def run_file(args) -> int:
    """``--ssp FILE``: run the file as it is; results.csv (also of a failed run, up to the failure) in --out."""
    from cosim.master.outputs import staged_folder
    from cosim.study.runner import RunFailed, run_ssp

    ignored = [opt for opt, value in (("--scenario", args.scenario), ("--load", args.load), ("--set", args.set),
                                      ("--fault-ms", args.fault_ms), ("--model", args.model), ("--kind", args.kind),
                                      ("--fmu-dir", None if args.fmu_dir == str(DEFAULT_FMU_DIR) else args.fmu_dir))
               if value is not None]
    if ignored:
        raise CosimError(f"--ssp {args.ssp} runs the file as it is: {ignored[0]} does not apply (edit the file's "
                         "parameter bindings, or run a scenario without --ssp)")
    algorithm = args.algorithm or DEFAULT_ALGORITHM
    if algorithm not in ALGORITHMS:
        raise CosimError(f"--algorithm {algorithm!r}: expected one of {', '.join(ALGORITHMS)}")
    if args.engine != "cosim":
        raise CosimError("--ssp runs the co-simulation; --engine monolithic needs a scenario, not a file")
    if args.step is not None and not (math.isfinite(args.step) and args.step > 0):
        raise CosimError(f"--step {args.step}: expected a positive time in s")
    steps = _steps(args) if args.controller_step else {}
    out = Path(args.out)
    failure = None
    started = time.perf_counter()
    try:
        result = run_ssp(args.ssp, algorithm, args.step, args.stop, steps, interrupt=getattr(args, "interrupt", None))
    except RunFailed as exc:
        failure, result = exc, exc.partial
    if failure is not None and not len(result.time):
        raise CosimError(str(failure))  # refused before the first sample: nothing to write, nothing overwritten
    with staged_folder(out) as stage:
        _write_results(result.time, result.signals, stage / "results.csv")
    path = out / "results.csv"
    if failure is not None:
        raise CosimError(f"{failure} (results up to the failure, t = {result.time[-1]:g} s, are in {path})")
    if result.terminated:  # a component asked to end the run: not an error (exit 0), said in one line
        _say(result.terminated)
    _say(f"{args.ssp}: {algorithm}, {len(result.time) - 1} steps to t = {result.time[-1]:g} s in "
         f"{time.perf_counter() - started:.2f} s")
    print(f"results in {path}")
    return 0


def run(args) -> int:
    from cosim.cli.options import check_numbers

    out = check_outputs(args)
    check_numbers(args, positive=("step", "stop", "fault_ms"))
    if args.engine == "cosim":
        from cosim.master.cache import check_environment

        check_environment()
    if args.ssp is not None:
        return run_file(args)
    from cosim.master.outputs import staging

    plan = _plan(args)
    if args.engine == "cosim":      # build what is missing or stale, and check every FMU, before any run
        from cosim.study.runner import ensure_fmus

        for spec in plan.specs:
            ensure_fmus(Path(args.fmu_dir), spec, _say, kind=args.kind)
    had_run = out.is_dir() and any(out.iterdir())
    with staging(out) as stage:
        outcome = _run_cases(args, stage.path, plan)
        if outcome.failures and not outcome.written:   # nothing of the new run to keep: the old one stays
            raise _failure(outcome, stage.path, None, out, had_run)
        if any(not f.samples for f in outcome.failures):
            stage.set_aside()      # a set has no results at all: an earlier complete run is not replaced by this
    if outcome.failures:
        raise _failure(outcome, stage.path, stage.result, out, had_run)
    _print_table(plan.case, outcome.per_set, outcome.walls, out)
    return 0


@dataclass
class _SetFailure:
    """A set that did not complete: its error (a CosimError, or a worker's message) and how many samples of it
    were recorded and written (0: refused before its first step, or its process was lost)."""

    spec: object
    error: object
    samples: int


@dataclass
class _Outcome:
    """Every set's run: summaries and wall times (s) of the sets that completed, the failures in set order, and
    the labels of the sets whose results (complete or up to a failure) were written."""

    per_set: dict
    walls: dict
    failures: list
    written: list


def _failure(outcome: _Outcome, stage: Path, result: Path | None, out: Path, had_run: bool) -> CosimError:
    """The one-line error of a run with failed sets: each set's error and where its results are (``result``: the
    folder they ended up in, None when nothing was written and ``out`` was left as it was)."""
    def moved(text):  # the sets' SSP files were written in the staging folder, renamed since (or discarded)
        return None if text is None else str(text).replace(str(stage), str(result if result is not None else out))

    parts = []
    for f in outcome.failures:
        if result is None:
            where = f"nothing written; {out} is as it was" if had_run else "nothing written"
        elif f.samples:
            where = f"results up to the failure are in {result}"
        elif result != out:
            where = f"no results for it; {out} keeps the earlier run, this run's other sets are in {result}"
        else:
            where = f"no results for it in {result}"
        parts.append(f"set {f.spec.label}: {moved(f.error)} ({where})")
    first = outcome.failures[0].error
    facts = {k: getattr(first, k, None) for k in ("component", "variable", "fmi_function", "status", "time")}
    return CosimError("; ".join(parts), file=moved(getattr(first, "file", None)), **facts)


def _run_cases(args, out: Path, plan: _Plan) -> _Outcome:
    """Every set's run, written into the folder ``out`` (the FMUs are built and checked already); a set that
    fails does not stop the others."""
    from cosim.study.metrics import summarize, summary_document

    case, steps, specs, algorithm = plan.case, plan.steps, plan.specs, plan.algorithm
    say = _say
    runs, per_set, walls, failures = {}, {}, {}, []
    runner = None
    if args.engine == "cosim":
        from cosim.study.runner import CosimRunner, RunFailed

        runner = CosimRunner(args.fmu_dir, algorithm, args.step, steps, ssp_dir=out, say=say, built=True,
                             interrupt=getattr(args, "interrupt", None), kind=args.kind)
    say(f"{case.title}: {case.model} plant, {args.engine} engine"
        + (f", {algorithm} at {args.step * 1e3:g} ms, {args.kind} FMUs" if args.engine == "cosim" else ""))
    parallel = {}
    if args.engine == "cosim" and len(specs) > 1 and (os.cpu_count() or 1) > 1:
        parallel = _cosim_in_parallel(args, algorithm, steps, case, specs, out, say)
    try:
        for spec in specs:
            name = "results.csv" if len(specs) == 1 else f"results-{spec.slug}.csv"
            if spec.label in parallel:  # run, written and summarised in its own process
                done = parallel[spec.label]
                walls[spec.label] = done.wall
                if len(done.time):
                    runs[spec.label] = (done.time, done.signals)
                for line in done.notes:
                    say(f"  [{spec.label}] {line}")
                if done.error is not None:
                    failures.append(_SetFailure(spec, done.error, len(done.time)))
                else:
                    per_set[spec.label] = done.summary
                continue
            started = time.perf_counter()
            failed = None
            if args.engine == "cosim":
                try:
                    result = runner.run(case, spec, ssp_path=out / f"{spec.slug}.ssp")
                except RunFailed as exc:
                    failed, result = exc, exc.partial
                except CosimError as exc:       # refused before its first step (loading, initialization)
                    failed, result = exc, None
                if result is None:
                    t, signals = (), {}
                else:
                    t, signals = result.time, result.signals
                    if failed is None:
                        for line in _local_input_notes(result):
                            say(f"  [{spec.label}] {line}")
            else:
                from cosim.study.runner import monolithic_run_case

                t, signals = monolithic_run_case(case, spec, args.step, interrupt=getattr(args, "interrupt", None))
            walls[spec.label] = time.perf_counter() - started
            if len(t):
                runs[spec.label] = (t, signals)
                _write_results(t, signals, out / name)
            if failed is not None:
                failures.append(_SetFailure(spec, failed, len(t)))
            else:
                per_set[spec.label] = summarize(t, signals, case)
    finally:
        if runner is not None:
            runner.close()
    doc = summary_document(case, per_set, algorithm if args.engine == "cosim" else "monolithic", args.step)
    doc["engine"] = args.engine
    doc["fmu_kind"] = args.kind if args.engine == "cosim" else None   # native or python (fmus.kinds)
    doc["model"] = case.model
    doc["wall_time_s"] = walls
    (out / "summary.json").write_text(json.dumps(doc, indent=1))
    if not args.no_plot and runs:
        from cosim.study.plots import plot_case

        plot_case(runs, out / f"{case.label.replace('@', '_')}.png", case)
    return _Outcome(per_set, walls, failures, list(runs))


@dataclass
class _SetDone:
    """What a worker process hands back for one set: the signals (for the plot), its summary (None after a
    failure), the run's wall time (s), its notes on local inputs and the error message or None. The worker has
    already written the set's results CSV, the partial one too (none when nothing was recorded)."""

    time: object
    signals: dict
    summary: dict | None
    wall: float
    notes: list
    error: str | None
    interrupted_at: float | None = None
    """Simulation time (s) where a stop request ended the set (nothing of it is written), else None."""
    signum: int | None = None
    """The signal of that stop request."""


def _write_results(t, signals, path: Path) -> Path:
    from cosim.master.observers import TimeSeries, write_csv

    columns = tuple(signals)
    return write_csv(TimeSeries(t, columns, _stack(signals, columns)), path)


def _local_input_notes(result) -> list[str]:
    from cosim.study.runner import check_local_inputs
    from cosim.master.ssp import read_system

    return [f"{slot}: {line}" for slot, line in check_local_inputs(read_system(result.ssp)).items()]


def _cosim_one(fmu_dir, algorithm, step, steps, case_label, stop, model, spec_label, ssp_path, csv_path):
    """One set's co-simulation in a worker process, its results CSV written there too: a :class:`_SetDone`."""
    from cosim.study.metrics import summarize
    from cosim.study.runner import CosimRunner, RunFailed
    from cosim.study.scenarios import get_case
    from cosim.study.setspec import parse_set_spec

    from cosim.master.errors import Interrupted
    from cosim.master.interrupts import installed

    case = get_case(case_label).with_stop_time(stop).with_model(model)
    runner = CosimRunner(fmu_dir, algorithm, step, steps, ssp_dir=Path(ssp_path).parent, built=True,
                         interrupt=installed())
    started = time.perf_counter()
    error = None
    try:
        result = runner.run(case, parse_set_spec(spec_label), ssp_path=Path(ssp_path))
    except RunFailed as exc:
        result, error = exc.partial, str(exc)
    except CosimError as exc:               # refused before its first step: nothing recorded
        return _SetDone((), {}, None, time.perf_counter() - started, [], str(exc))
    except Interrupted as exc:  # a stop request: an unfinished set writes nothing
        return _SetDone((), {}, None, time.perf_counter() - started, [], None, interrupted_at=exc.time,
                        signum=exc.signum)
    finally:
        runner.close()
    wall = time.perf_counter() - started
    if len(result.time):
        _write_results(result.time, result.signals, Path(csv_path))
    if error is not None:
        return _SetDone(result.time, result.signals, None, wall, [], error)
    return _SetDone(result.time, result.signals, summarize(result.time, result.signals, case), wall,
                    _local_input_notes(result), None)


PROCESS = "co-simulation process"


def _cosim_in_parallel(args, algorithm, steps, case, specs, out, say) -> dict:
    """Co-simulate the sets side by side, each in a worker process of its own (at most one per core at a time,
    :mod:`cosim.cli.workers`): the sets are independent, and each run is single-threaded. The FMUs are built
    already. A process that dies loses its set alone; a worker stopped by a signal this process did not get
    (someone signalled that one process) is a lost set too."""
    from cosim.master.errors import Interrupted
    from cosim.master.interrupts import Interrupt
    from cosim.cli.workers import Job, WorkerLost, run_jobs, stopped_alone, worker_count

    interrupt = getattr(args, "interrupt", None) or Interrupt(raises=False)
    jobs = [Job(spec.label, _cosim_one, (args.fmu_dir, algorithm, args.step, steps, case.label, case.stop_time,
                                         case.model, spec.label, out / f"{spec.slug}.ssp",
                                         out / f"results-{spec.slug}.csv")) for spec in specs]
    # this process idles while the sets run: load the plotting stack meanwhile, not after the runs
    started = None if args.no_plot else lambda: threading.Thread(target=_load_plotting, daemon=True).start()
    done = {}
    for label, outcome in run_jobs(jobs, worker_count(len(jobs)), interrupt, process_per_job=True, started=started,
                                   process=PROCESS):
        done[label] = _SetDone((), {}, None, 0.0, [], outcome.message) if isinstance(outcome, WorkerLost) else outcome

    def at(d):
        return "" if d.interrupted_at is None else f" at t = {d.interrupted_at:.6g} s"

    if interrupt.requested:
        stopped = {label: d for label, d in done.items() if d.signum is not None}
        where = ", ".join(f"set {label}{at(d)}" for label, d in stopped.items())
        times = [d.interrupted_at for d in stopped.values() if d.interrupted_at is not None]
        raise Interrupted(min(times, default=None), interrupt.signum, f"{where or 'no set'} unfinished, not written")
    for d in done.values():     # stopped by a signal sent to its process alone: the set is lost
        if d.signum is not None:
            d.error = stopped_alone(d.signum, at(d), PROCESS)
    return done


def _load_plotting() -> None:
    """Import matplotlib and draw a throwaway figure of the same layout while the sets' processes run: the first
    figure of a process pays for fonts, the mathtext parser and the layout engine (0.3-1 s), the real one after
    the runs then only for its lines."""
    try:
        import numpy as np

        from cosim.study.plots import PAPER_SIGNALS, case_figure

        t = np.array([0.0, 1.0])
        case_figure({"warm-up": (t, {name: t * 1e-3 for name in PAPER_SIGNALS})}, "warm-up").canvas.draw()
    except Exception:  # noqa: BLE001 - the real import and plot, after the runs, report any problem
        pass


def _stack(signals, columns):
    import numpy as np

    return np.column_stack([signals[c] for c in columns]) if columns else np.zeros((0, 0))


def _say(message: str) -> None:
    print(message, file=sys.stderr, flush=True)


def _fmt(v, spec=".4g"):
    return "—" if v is None else (f"{v:{spec}}" if isinstance(v, float) else str(v))


def _print_table(case, per_set, walls, out: Path) -> None:
    keys = [("IAE_Pe2", "IAE Pe2"), ("ITAE_Pe2", "ITAE Pe2"), ("settling_time_Pe2_s", "settle (s)"),
            ("overshoot_Pe2_pct", "overshoot %"), ("max_abs_dVdc", "max|dVdc|"), ("max_abs_dw", "max|dw|"),
            ("ITAE_dw", "ITAE dw"), ("stable", "stable")]
    labels = list(per_set)
    width = max([12] + [len(x) + 2 for x in labels])
    print(f"{case.title} ({case.model} plant)")
    print(f"{'index':<14}" + "".join(f"{x:>{width}}" for x in labels))
    for key, title in keys:
        print(f"{title:<14}" + "".join(f"{_fmt(per_set[x][key]):>{width}}" for x in labels))
    print(f"{'wall time (s)':<14}" + "".join(f"{walls[x]:>{width}.2f}" for x in labels))
    print(f"results in {out}/")
