"""``upfc-cosim sweep``: many runs over the P-Q uncertainty region (and parameter spreads), on Dask.

A thin shell over :mod:`cosim.sweep`: parse and check every option before anything runs, then run the sweep,
then write the robustness maps and the worst-case table beside the results file.
"""
from __future__ import annotations

import sys
from pathlib import Path

from cosim.master.errors import CosimError
from cosim.study.runner import DEFAULT_FMU_DIR
from cosim.cli.kind import add_kind_argument, resolve_fmu_dir

DEFAULT_OUT = "runs/sweep/sweep.parquet"
DEFAULT_GRID = "10x10"


def add_arguments(parser) -> None:
    from cosim.sweep.grid import MAX_RUNS
    from cosim.sweep.runner import WORKERS_PER_CORE

    where = parser.add_argument_group("points")
    where.add_argument("--grid", metavar="NPxNQ", help=f"grid over the region, P points x Q points (N alone: NxN; default {DEFAULT_GRID}); at most {MAX_RUNS} "
                            "runs (points x sets x scenarios) in one sweep")
    where.add_argument("--samples", type=int, metavar="N",
                       help="N uniform random points over the region; with --grid and --spread: N parameter draws "
                            "at every grid node")
    where.add_argument("--seed", type=int, default=0, help="seed of the random draws (default 0)")
    where.add_argument("--P", metavar="LO:HI", default="0.7:1.15", help="range of P (pu, default 0.7:1.15)")
    where.add_argument("--Q", metavar="LO:HI", default="0.1:0.3", help="range of Q (pu, default 0.1:0.3)")
    where.add_argument("--Vt", type=float, default=None, help="terminal voltage of every point (pu, default 1.032)")
    where.add_argument("--spread", action="append", metavar="NAME=FRAC",
                       help="relative uniform spread of a plant parameter, e.g. M=0.1 or x_tl=5%% "
                            "(x_tl, x_BV, M, Tdo, Cdc); repeatable")
    what = parser.add_argument_group("runs")
    what.add_argument("--set", action="append", metavar="SET",
                      help="controller set (published, pi, mu, or slot overrides such as pi,damping=off); "
                           "repeatable (default: mu and pi, or published and pi until mu is designed)")
    what.add_argument("--scenario", action="append", metavar="NAME",
                      help="pe2-step (default), pm-step, fault (10 ms) or fault-<N>ms; repeatable or comma-separated")
    what.add_argument("--engine", choices=("cosim", "monolithic"), default="cosim",
                      help="co-simulate the FMUs (default) or solve the monolithic reference (quick screens)")
    what.add_argument("--model", choices=("nonlinear", "linear"), default="nonlinear",
                      help="plant model (default %(default)s)")
    what.add_argument("--step", type=float, default=None,
                      help="communication step in s (cosim; default 5e-3, or 1e-3 with the published set or a "
                           "fault scenario: see docs/sweep.md) or sample interval (monolithic, default 1e-2)")
    what.add_argument("--stop", type=float, default=None, help="stop time (s, default the scenario's 16 s)")
    what.add_argument("--algorithm", default=None, help="co-simulation algorithm (the master's default)")
    what.add_argument("--fmu-dir", "--fmus", dest="fmu_dir", metavar="DIR", default=str(DEFAULT_FMU_DIR),
                      help=f"FMUs and SSP files for --engine cosim (built there if missing; default {DEFAULT_FMU_DIR})")
    add_kind_argument(what)
    run = parser.add_argument_group("execution")
    mode = run.add_mutually_exclusive_group()
    mode.add_argument("--workers", type=int, default=None,
                      help=f"worker processes of the local Dask cluster (default: one per core; at most "
                           f"{WORKERS_PER_CORE} per core)")
    mode.add_argument("--scheduler", metavar="ADDRESS", help="use a running Dask cluster, e.g. tcp://host:8786")
    mode.add_argument("--serial", action="store_true", help="no Dask: every point in this process, in order")
    run.add_argument("--point-timeout", type=float, default=None, metavar="S",
                     help="wall-clock limit of one co-simulated point in s; a point over it becomes a failed row "
                          "(default: none)")
    run.add_argument("--out", default=DEFAULT_OUT,
                     help=f"results file, .parquet or .csv (default {DEFAULT_OUT}); rerunning resumes it")
    run.add_argument("--no-maps", action="store_true", help="skip the robustness maps")
    run.add_argument("--no-progress", action="store_true", help="no progress bar")


def _scenarios(values) -> list[str]:
    items = [s.strip() for v in (values or ["pe2-step"]) for s in v.split(",")]
    if not all(items):
        raise CosimError("--scenario: empty name; scenarios: pe2-step, pm-step, fault, fault-<N>ms")
    return list(dict.fromkeys(items))


def _points(args):
    from cosim.sweep.grid import VT, Region, grid_points, parse_grid, parse_range, parse_spreads, sample_points, unique

    region = Region(parse_range(args.P, "P"), parse_range(args.Q, "Q"))
    spreads = parse_spreads(args.spread)
    vt = VT if args.Vt is None else float(args.Vt)
    if not vt > 0:
        raise CosimError(f"--Vt {args.Vt}: expected a positive terminal voltage (pu)")
    if args.samples is not None and args.samples < 1:
        raise CosimError(f"--samples {args.samples}: expected at least one sample")
    if args.grid is not None and args.samples is not None:
        if not spreads:
            raise CosimError("--grid with --samples means N parameter draws per grid node: give --spread too, "
                             "or drop one of them")
        n_p, n_q = parse_grid(args.grid)
        return unique(grid_points(n_p, n_q, region, vt, spreads, draws=args.samples, seed=args.seed))
    if args.samples is not None:
        return unique(sample_points(args.samples, args.seed, region, vt, spreads))
    if spreads:
        raise CosimError("--spread on a grid needs --samples N (parameter draws per grid node)")
    n_p, n_q = parse_grid(args.grid or DEFAULT_GRID)
    return unique(grid_points(n_p, n_q, region, vt))


def _check_plan_size(args) -> None:
    """The runs the options ask for, counted from the options alone (no point made, nothing imported but the
    grid's module), refused above :data:`cosim.sweep.grid.MAX_RUNS`: a grid of 1e12 points never starts planning."""
    from cosim.sweep.grid import Region, check_plan_size, grid_size, parse_grid, parse_range

    region = Region(parse_range(args.P, "P"), parse_range(args.Q, "Q"))
    sets = len(dict.fromkeys(args.set)) if args.set else 2         # the default is two sets
    scenarios = len(_scenarios(args.scenario))
    if args.samples is not None and args.grid is None:
        points, what = args.samples, f"--samples {args.samples}"
    else:
        n_p, n_q = parse_grid(args.grid or DEFAULT_GRID)
        draws = args.samples if args.samples is not None and args.samples > 0 else 1
        points = grid_size(n_p, n_q, region, draws)
        what = f"--grid {args.grid or DEFAULT_GRID}" + (f" --samples {args.samples}" if draws > 1 else "")
    check_plan_size(points, sets, scenarios, what)


def _build_fmus(fmu_dir, sets, kind) -> dict:
    """Build the sets' FMUs of ``kind`` and SSP files into ``fmu_dir`` if missing or stale; returns {set: ssp path}."""
    from fmus.builder import build

    result = build(Path(fmu_dir), sets=tuple(sets), kind=kind,
                   log=lambda msg: print(f"build: {msg}", file=sys.stderr))
    return dict(result.ssp)


def _default_sets():
    try:
        from controllers.definitions import available_sets

        return ["mu", "pi"] if "mu" in available_sets() else ["published", "pi"]
    except Exception:
        return ["published", "pi"]


def run(args) -> int:
    from cosim.cli.options import check_numbers
    from cosim.master.outputs import check_output, created_folders
    from cosim.sweep.runner import check_workers
    from cosim.sweep.store import check_name

    check_name(args.out)            # the suffix: a check of the name alone, before anything is read or run
    check_output(args.out, "file", "--out")
    check_numbers(args, positive=("step", "stop", "Vt"), non_negative=("seed",))
    check_workers(args.workers)
    _check_plan_size(args)          # before any point is made or planned
    if args.engine == "cosim":
        check_output(resolve_fmu_dir(args), "folder", "--fmu-dir", cache=True)
    if args.engine == "cosim":
        from cosim.master.cache import check_environment

        check_environment()    # on this machine; a remote worker's cache is checked when it first extracts
    with created_folders(Path(args.out).parent):     # a sweep that fails before its first row leaves no folder
        return _sweep(args)


def _sweep(args) -> int:
    from cosim.sweep.engines import check_engine_available, prepare_bundle
    from cosim.sweep.maps import format_worst_case, robustness_maps, worst_case, write_worst_case
    from cosim.sweep.runner import connect, plan_tasks, run_sweep
    from cosim.sweep.store import check_output
    from cosim.sweep.tasks import Settings, check_point_timeout, check_set, scenario_case

    if args.point_timeout is not None:
        if args.engine != "cosim":
            raise CosimError("--point-timeout applies to --engine cosim (the monolithic engine has no time limit)")
        check_point_timeout(args.point_timeout)   # before the points are planned: fail fast
    points = _points(args)
    sets = list(dict.fromkeys(check_set(s) for s in (args.set or _default_sets())))
    scenarios = _scenarios(args.scenario)
    if args.step is not None:
        step, why = args.step, "--step"
    else:
        from cosim.sweep.steps import default_step

        step, why = default_step(args.engine, sets, scenarios)
    algorithm = args.algorithm
    if args.engine == "cosim":
        from cosim.sweep.cosim_engine import check_sets, default_algorithm

        check_sets(sets)
        algorithm = algorithm or default_algorithm()
    elif algorithm is not None:
        raise CosimError("--algorithm is a co-simulation option; the monolithic engine has none")
    settings = Settings(engine=args.engine, model=args.model, step=step, stop=args.stop, algorithm=algorithm,
                        kind=args.kind if args.engine == "cosim" else None, point_timeout=args.point_timeout)
    for label in scenarios:
        scenario_case(label, settings)
    out = Path(args.out)
    done = check_output(out, settings.as_dict())
    check_engine_available(settings)
    tasks = plan_tasks(points, sets, scenarios)
    pending = sum(1 for t in tasks if t.key not in done)
    client = cluster = None
    if not args.serial and pending:
        # an unreachable scheduler fails here, fast; a Ctrl-C while a local cluster starts stops the sweep after
        client, cluster = connect(args.scheduler, args.workers, getattr(args, "interrupt", None))
    try:
        ssp = _build_fmus(args.fmu_dir, sets, args.kind) if settings.engine == "cosim" and pending else None
        bundle = prepare_bundle(settings, sets, ssp) if pending else None
        where = "serial" if args.serial else (args.scheduler or "local cluster")
        kind = f"; {args.kind} FMUs" if settings.engine == "cosim" else ""
        print(f"sweep: {len(points)} points x {len(sets)} sets x {len(scenarios)} scenarios = {len(tasks)} runs, "
              f"{len(tasks) - pending} already done ({settings.engine}, {settings.model} plant, step {settings.step * 1e3:g} ms: "
              f"{why}; {where}{kind}) -> {out}", file=sys.stderr)
        outcome = run_sweep(tasks, settings, out, serial=args.serial, client=client, bundle=bundle,
                            progress=not args.no_progress, interrupt=getattr(args, "interrupt", None))
        outcome.where = where
    finally:
        if client is not None:
            client.close()
        if cluster is not None:
            cluster.close()
    stem = out.with_suffix("")
    table = worst_case(outcome.rows)
    worst_path = write_worst_case(table, stem.with_name(f"{stem.name}-worst-case.csv"))
    maps = [] if args.no_maps else robustness_maps(outcome.rows, stem, sets, scenarios)
    print(format_worst_case(table))
    errors = f"{outcome.errors} internal errors, " if outcome.errors else ""
    print(f"\n{outcome.computed} runs computed, {outcome.skipped} already in {out}, {outcome.failed} failed, "
          f"{errors}{outcome.lost} lost, in {outcome.elapsed_s:.1f} s ({outcome.where}, {outcome.workers} workers)")
    for f in outcome.failures[:5]:
        print(f"  {f['status']}: P={f['P']:.4g} Q={f['Q']:.4g} {f['set']} {f['scenario']}: {f['error']}")
    if len(outcome.failures) > 5:
        print(f"  ... and {len(outcome.failures) - 5} more (column 'error' of {out})")
    print(f"results: {out}\nworst case: {worst_path}")
    for m in maps:
        print(f"map: {m}")
    if outcome.errors:
        print(f"{outcome.errors} runs stopped on an internal error of upfc-cosim (status 'error': a bug or a worker "
              f"that could not set up, not the point's verdict; please report it with its 'error' text): a rerun "
              f"retries them", file=sys.stderr)
    if outcome.lost:
        print(f"{outcome.lost} runs lost with their workers: rerun the same command to retry them", file=sys.stderr)
    return 1 if outcome.lost or outcome.errors else 0
