"""The master's accuracy table: co-simulation vs the monolithic reference over macro steps x algorithms.

    PYTHONPATH=. python benchmarks/accuracy_table.py [--stop 6] [--set pi] [--fmu-dir build/fmus]

Case: 0.1 pu Pe2-reference step at 1 s, nominal loading, the pi set, linear and nonlinear plant FMU. Errors of
plant.Pe2 as % of the step, at the same instants t_n (``cosim.study.accuracy``): ``max`` over all t_n, ``max settled``
leaving out the 10 macro steps from the step instant, ``mean`` over the run, and the order observed in ``mean``
between this step and the one above it. Prints Markdown (the table in docs/master.md).
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from cosim.master.algorithms import ALGORITHMS as MASTER_ALGORITHMS  # noqa: E402
from cosim.study.accuracy import SETTLE_STEPS, observed_order, trajectory_error  # noqa: E402
from cosim.study.runner import DEFAULT_FMU_DIR, CosimRunner, monolithic_run_case  # noqa: E402
from cosim.study.scenarios import cases  # noqa: E402
from cosim.study.setspec import SetSpec  # noqa: E402

STEPS_MS = (10, 5, 2, 1, 0.5)
ALGORITHMS = tuple(MASTER_ALGORITHMS)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--stop", type=float, default=6.0, help="stop time in s (default 6: 5 s after the step)")
    ap.add_argument("--set", default="pi")
    ap.add_argument("--fmu-dir", default=str(DEFAULT_FMU_DIR))
    args = ap.parse_args(argv)
    spec = SetSpec.uniform(args.set)
    started = time.perf_counter()
    print(f"Pe2 error vs the monolithic reference, % of the 0.1 pu step ({args.set} set, Pe2-reference step at "
          f"1 s, nominal loading, {args.stop:g} s). *max settled* leaves out the {SETTLE_STEPS} macro steps from "
          f"the step instant; *order* is observed in *mean* against the step above.\n")
    for model in ("linear", "nonlinear"):
        case = cases("pe2-step", "nominal")[0].with_stop_time(args.stop).with_model(model)
        refs = {h: monolithic_run_case(case, spec, h * 1e-3) for h in STEPS_MS}
        print(f"**{model} plant**\n")
        print("| algorithm | step (ms) | max | max settled | mean | order | wall (s) |")
        print("|---|---:|---:|---:|---:|---:|---:|")
        for algorithm in ALGORITHMS:
            runner = CosimRunner(args.fmu_dir, algorithm, 1e-3, ssp_dir=Path(args.fmu_dir) / "accuracy")
            rows, means = [], {}
            for h in STEPS_MS:
                runner.step = h * 1e-3
                run = runner.run(case, spec)
                t, ref = refs[h]
                e = trajectory_error(t, run.signals["plant.Pe2"], ref["plant.Pe2"], 0.1, h * 1e-3, events=[1.0])
                means[h] = e.mean
                rows.append((h, e, run.wall_s))
            runner.close()
            order = observed_order(means)
            for h, e, wall in rows:
                p = f"{order[h]:.2f}" if h in order else ""
                print(f"| {algorithm} | {h:g} | {100 * e.max:.3g} | {100 * e.max_settled:.3g} | "
                      f"{100 * e.mean:.3g} | {p} | {wall:.2f} |")
        print()
    print(f"(produced by `PYTHONPATH=. python benchmarks/accuracy_table.py` in {time.perf_counter() - started:.0f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
