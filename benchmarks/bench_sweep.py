"""Sweep throughput: bare engine loop, serial sweep and the local Dask cluster, side by side; then the 10x10 job.

    PYTHONPATH=. python benchmarks/bench_sweep.py [--engine cosim|monolithic] [--model nonlinear|linear]
        [--points 8] [--workers 2] [--ssp-dir DIR] [--skip-grid]

Measured on the same rows (``--points`` random points of the uncertainty region x the pi and published sets x
the Pe2 step, full 16 s scenario), every engine warmed up first (FMUs loaded, imports done):

(a) ``bare``     the engine called in a plain loop: for cosim one Execution per set, ``execution.run`` and
                 ``summarize`` per point (exactly what a worker does, minus the sweep); for monolithic
                 ``simulate`` + ``summarize``.
(b) ``serial``   ``run_sweep(..., serial=True)``: tasks, rows, the results file, in this process.
(c) ``cluster``  ``run_sweep`` on a LocalCluster of ``--workers`` processes (start-up timed separately).

Rounds are interleaved (bare, serial, cluster, bare, ...) and the fastest of each kept, so a busy machine slows
all alike. Prints points per second, the sweep's overhead over the bare loop (target <= 10 %), the cluster's speed-up over
serial (target >= 1.7x with 2 workers on 2 cores), and then the wall time of ``upfc-cosim sweep``'s default job,
a 10x10 grid x 2 sets x the Pe2 step on a fresh local cluster, start-up included (target < 120 s).
"""
from __future__ import annotations

import argparse
import logging
import os
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from cosim.metrics import summarize  # noqa: E402
from cosim.sweep import Settings, grid_points, plan_tasks, run_sweep, sample_points  # noqa: E402
from cosim.sweep.engines import get_evaluator, prepare_bundle  # noqa: E402
from cosim.sweep.runner import connect  # noqa: E402
from cosim.sweep.tasks import parameters, scenario_case  # noqa: E402

SETS = ["pi", "published"]


def ssp_files(ssp_dir: str | None) -> dict:
    if ssp_dir:
        return {s: Path(ssp_dir) / f"{s}.ssp" for s in SETS}
    from fmus.builder import build

    out = Path(tempfile.mkdtemp(prefix="bench-sweep-fmus-"))
    return dict(build(out, sets=tuple(SETS)).ssp)


def bare(tasks, settings, bundle) -> float:
    """Seconds for the engine alone on ``tasks`` (warm)."""
    ev = get_evaluator(settings, bundle)
    start = time.perf_counter()
    for t in tasks:
        case = scenario_case(t.scenario, settings)
        time_s, signals = ev.run(t.set, parameters(case, t.point), dict(t.point.scales), case.stop_time)
        summarize(time_s, signals, case)
    return time.perf_counter() - start


def warm(tasks, settings, bundle, client=None) -> None:
    with tempfile.TemporaryDirectory() as d:
        run_sweep(tasks, settings, Path(d) / "warm.csv", serial=client is None, client=client, bundle=bundle,
                  progress=False)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--engine", choices=("cosim", "monolithic"), default="cosim")
    ap.add_argument("--model", choices=("nonlinear", "linear"), default="nonlinear")
    ap.add_argument("--algorithm", default=None)
    ap.add_argument("--points", type=int, default=8)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--ssp-dir", default=None, help="SSP files <set>.ssp to use (default: build them now)")
    ap.add_argument("--rounds", type=int, default=2, help="interleaved rounds per engine (fastest kept)")
    ap.add_argument("--skip-grid", action="store_true", help="skip the 10x10 job")
    args = ap.parse_args()
    logging.getLogger("distributed").setLevel(logging.ERROR)

    step = 1e-3 if args.engine == "cosim" else 1e-2
    algorithm = args.algorithm
    if args.engine == "cosim" and algorithm is None:
        from cosim.sweep.cosim_engine import default_algorithm

        algorithm = default_algorithm()
    settings = Settings(engine=args.engine, model=args.model, step=step, algorithm=algorithm)
    bundle = prepare_bundle(settings, SETS, ssp_files(args.ssp_dir)) if args.engine == "cosim" else None
    tasks = plan_tasks(sample_points(args.points, seed=1), SETS, ["pe2-step"])
    warmup = plan_tasks(sample_points(1, seed=99), SETS, ["pe2-step"])
    print(f"engine {args.engine} ({args.model}, step {step:g} s, algorithm {algorithm}); {len(tasks)} rows of 16 s")

    print(f"load average at start: {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores "
          f"(other processes slow every engine; rounds are interleaved and the fastest kept)")
    warm(warmup, settings, bundle)
    t0 = time.perf_counter()
    client, cluster = connect(workers=args.workers)
    t_start = time.perf_counter() - t0
    times = {"bare": [], "serial": [], "cluster": []}
    utilisation, bookkeeping = [], []
    try:
        t0 = time.perf_counter()
        warm(plan_tasks(sample_points(args.workers, seed=98), SETS, ["pe2-step"]), settings, bundle, client)
        t_warm = time.perf_counter() - t0
        for _ in range(args.rounds):
            times["bare"].append(bare(tasks, settings, bundle))
            with tempfile.TemporaryDirectory() as d:
                ser = run_sweep(tasks, settings, Path(d) / "s.parquet", serial=True, bundle=bundle, progress=False)
                times["serial"].append(ser.elapsed_s)
                inside = sum(r["elapsed_s"] for r in ser.rows)
                bookkeeping.append((ser.elapsed_s - inside) / inside)
                out = run_sweep(tasks, settings, Path(d) / "c.parquet", client=client, bundle=bundle,
                                progress=False)
            times["cluster"].append(out.elapsed_s)
            utilisation.append(sum(r["elapsed_s"] for r in out.rows) / (out.elapsed_s * args.workers))
    finally:
        client.close()
        cluster.close()

    n = len(tasks)
    best = {k: min(v) for k, v in times.items()}
    print(f"{'':<10} {'s (best)':>9} {'rows/s':>8}   all rounds (s)")
    for name, t in best.items():
        print(f"{name:<10} {t:9.2f} {n / t:8.3f}   {' '.join(f'{x:.2f}' for x in times[name])}")
    print(f"sweep overhead over the bare engine: {100 * (best['serial'] / best['bare'] - 1):+.1f} % between runs, "
          f"{100 * min(bookkeeping):.2f} % measured within the serial run (time outside the points / time in "
          f"them)   (target <= 10 %)")
    print(f"cluster speed-up over serial with {args.workers} workers: {best['serial'] / best['cluster']:.2f}x   "
          f"(target >= 1.7x); workers busy with points {100 * max(utilisation):.0f} % of the wall time")
    print(f"cluster start-up {t_start:.1f} s, worker warm-up (imports, FMU loading) {t_warm:.1f} s; "
          f"load average now {os.getloadavg()[0]:.2f}")

    if not args.skip_grid:
        grid = plan_tasks(grid_points(10, 10), SETS, ["pe2-step"])
        with tempfile.TemporaryDirectory() as d:
            t0 = time.perf_counter()
            out = run_sweep(grid, settings, Path(d) / "grid.parquet", workers=args.workers, bundle=bundle,
                            progress=True)
            wall = time.perf_counter() - t0
        print(f"10x10 grid x {len(SETS)} sets x pe2-step: {len(grid)} rows in {wall:.1f} s wall, start-up included, "
              f"{out.failed} failed   (target < 120 s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
