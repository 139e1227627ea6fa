"""Sweep throughput: bare engine loop, serial sweep and the local Dask cluster, side by side; then the 10x10 job.

    PYTHONPATH=. python benchmarks/bench_sweep.py [--engine cosim|monolithic] [--model nonlinear|linear]
        [--step S] [--points 8] [--workers 2] [--ssp-dir DIR] [--skip-grid] [--grid-steps 0.005,0.001]

Measured on the same rows (``--points`` random points of the uncertainty region x the default sets, mu and pi,
x the Pe2 step, full 16 s scenario, at the sweep's default step unless ``--step``), every engine warmed up first
(FMUs loaded, imports done):

(a) ``bare``     the engine called in a plain loop: for cosim one Execution per set, ``execution.run`` and
                 ``summarize`` per point (exactly what a worker does, minus the sweep); for monolithic
                 ``simulate`` + ``summarize``.
(b) ``serial``   ``run_sweep(..., serial=True)``: tasks, rows, the results file, in this process.
(c) ``cluster``  ``run_sweep`` on a LocalCluster of ``--workers`` processes (start-up timed separately).

Rounds are interleaved (bare, serial, cluster, bare, ...) and the fastest of each kept. This VM's speed moves by
tens of per cent within a minute (the hypervisor steals seconds of CPU per minute when both cores are busy), so
the sweep's overhead per point is also measured row by row, interleaved: each row runs bare, then as the worker
function ``evaluate`` (what a worker does per point), and the ratio of the sums is reported beside the time the
serial sweep spends outside its points. Prints points per second, that overhead (target <= 10 %), the cluster's
speed-up over serial (target >= 1.7x with 2 workers on 2 cores), and then the wall time of ``upfc-cosim sweep``'s
default job, a 10x10 grid x 2 sets x the Pe2 step on a fresh local cluster, start-up included (target < 120 s),
at each step of ``--grid-steps`` (default: the sweep's default step, then 1 ms for comparison), with the CPU time
stolen by the hypervisor meanwhile.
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

from cosim.study.metrics import summarize  # noqa: E402
from cosim.sweep import Settings, grid_points, plan_tasks, run_sweep, sample_points  # noqa: E402
from cosim.sweep.engines import get_evaluator, prepare_bundle  # noqa: E402
from cosim.sweep.runner import connect  # noqa: E402
from cosim.sweep.steps import default_step  # noqa: E402
from machine import stolen_cpu_s  # noqa: E402
from cosim.sweep.tasks import evaluate, parameters, scenario_case  # noqa: E402

SETS = ["mu", "pi"]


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


def per_row_overhead(tasks, settings, bundle) -> tuple[float, float, float]:
    """(seconds bare, seconds through ``evaluate``, their ratio - 1): each row both ways, back to back."""
    t_bare = t_eval = 0.0
    for t in tasks:
        t_bare += bare([t], settings, bundle)
        start = time.perf_counter()
        row = evaluate(t, settings, bundle)
        t_eval += time.perf_counter() - start
        assert row["status"] == "ok", row["error"]
    return t_bare, t_eval, t_eval / t_bare - 1.0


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
    ap.add_argument("--step", type=float, default=None, help="step of the throughput rows (default: the sweep's)")
    ap.add_argument("--grid-steps", default=None, help="steps of the 10x10 job, comma-separated (default: the "
                    "sweep's default, then 0.001)")
    args = ap.parse_args()
    logging.getLogger("distributed").setLevel(logging.ERROR)

    step = args.step if args.step is not None else default_step(args.engine, SETS, ["pe2-step"])[0]
    algorithm = args.algorithm
    if args.engine == "cosim" and algorithm is None:
        from cosim.sweep.cosim_engine import default_algorithm

        algorithm = default_algorithm()
    settings = Settings(engine=args.engine, model=args.model, step=step, algorithm=algorithm)
    files = ssp_files(args.ssp_dir) if args.engine == "cosim" else None
    bundle = prepare_bundle(settings, SETS, files) if args.engine == "cosim" else None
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
    utilisation, bookkeeping, interleaved = [], [], []
    try:
        t0 = time.perf_counter()
        warm(plan_tasks(sample_points(args.workers, seed=98), SETS, ["pe2-step"]), settings, bundle, client)
        t_warm = time.perf_counter() - t0
        for _ in range(args.rounds):
            interleaved.append(per_row_overhead(tasks, settings, bundle))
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
    rows_bare = sum(b for b, _, _ in interleaved)
    rows_eval = sum(e for _, e, _ in interleaved)
    print(f"sweep overhead per point: {100 * (rows_eval / rows_bare - 1):+.2f} % row by row, interleaved "
          f"(evaluate {rows_eval:.2f} s vs bare {rows_bare:.2f} s over {len(interleaved) * n} rows), plus "
          f"{100 * min(bookkeeping):.2f} % outside the points in the serial sweep   (target <= 10 %); "
          f"whole runs, not interleaved: {100 * (best['serial'] / best['bare'] - 1):+.1f} %")
    print(f"cluster speed-up over serial with {args.workers} workers: {best['serial'] / best['cluster']:.2f}x   "
          f"(target >= 1.7x); workers busy with points {100 * max(utilisation):.0f} % of the wall time")
    print(f"cluster start-up {t_start:.1f} s, worker warm-up (imports, FMU loading) {t_warm:.1f} s; "
          f"load average now {os.getloadavg()[0]:.2f}")

    if not args.skip_grid:
        grid = plan_tasks(grid_points(10, 10), SETS, ["pe2-step"])
        steps = [float(x) for x in args.grid_steps.split(",")] if args.grid_steps else [step, 1e-3]
        for h in dict.fromkeys(steps):
            job = Settings(engine=args.engine, model=args.model, step=h, algorithm=algorithm)
            job_bundle = prepare_bundle(job, SETS, files) if args.engine == "cosim" else None
            with tempfile.TemporaryDirectory() as d:
                stolen, t0 = stolen_cpu_s(), time.perf_counter()
                out = run_sweep(grid, job, Path(d) / "grid.parquet", workers=args.workers, bundle=job_bundle,
                                progress=True)
                wall = time.perf_counter() - t0
            print(f"10x10 grid x {len(SETS)} sets x pe2-step at {h * 1e3:g} ms: {len(grid)} rows in {wall:.1f} s "
                  f"wall, start-up included, {out.failed} failed   (target < 120 s); CPU stolen by the hypervisor "
                  f"meanwhile {stolen_cpu_s() - stolen:.1f} s", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
