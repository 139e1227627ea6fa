"""Error of the co-simulation against the monolithic reference, over macro steps, for each algorithm.

    PYTHONPATH=. python benchmarks/accuracy_table.py [--set pi] [--model linear] [--stop 4] [--fmu-dir DIR]

The scenario is the SSP file's (0.1 pu Pe2 reference step at t = 1 s, nominal loading). For macro steps 10, 5, 2,
1 and 0.5 ms and each algorithm it prints, for plant.Pe2 (pu):

* ``max``    the largest error over all samples;
* ``max>``   the largest error from 0.1 s after the reference step on (what remains once the lagged algebraic
             loop of Jacobi and Gauss-Seidel has rung down);
* ``L1``     the time-integrated absolute error (pu s);

and the observed order of each (log2 of the ratio to the next finer step; 1 means first order). The reference is
``cosim.monolithic`` sampled at the same instants (exact zero-order-hold transition for the linear plant, Radau
at rtol 1e-10 for the nonlinear one). Prints a Markdown table (docs/master.md holds its output).
"""
from __future__ import annotations

import argparse
import math
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from cosim.master import Master  # noqa: E402

STEPS = (0.01, 0.005, 0.002, 0.001, 0.0005)
ALGORITHMS = ("jacobi", "gauss-seidel", "iterative")
EVENT, SETTLED = 1.0, 0.1


def reference(master, set_name: str, model: str, stop: float, step: float):
    from controllers.definitions import controller_set
    from cosim import monolithic

    params = {f"{c}.{k}": v for c, d in master.system.start_values.items() for k, v in d.items()}
    params["plant.linear"] = model == "linear"
    return monolithic.simulate(controller_set(set_name), params, stop=stop, step=step, model=model).signals


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--set", default="pi")
    ap.add_argument("--model", default="linear", choices=("linear", "nonlinear"))
    ap.add_argument("--stop", type=float, default=4.0)
    ap.add_argument("--fmu-dir", type=Path, help="built FMUs and SSP files (default: build them into a temp dir)")
    args = ap.parse_args(argv)

    tmp = None
    fmu_dir = args.fmu_dir
    if fmu_dir is None:
        from fmus.builder import build

        tmp = tempfile.TemporaryDirectory(prefix="accuracy-")
        fmu_dir = Path(tmp.name)
        build(fmu_dir, sets=(args.set,))
    rows = {}
    with Master(fmu_dir / f"{args.set}.ssp", record=["plant.Pe2"]) as master:
        finest = min(STEPS)
        ref = reference(master, args.set, args.model, args.stop, finest)["plant.Pe2"]
        for alg in ALGORITHMS:
            for h in STEPS:
                started = time.perf_counter()
                s = master.run(stop=args.stop, step=h, algorithm=alg,
                               parameters={"plant.linear": args.model == "linear"}).series
                wall = time.perf_counter() - started
                e = np.abs(s["plant.Pe2"] - ref[::round(h / finest)])
                late = s.time > EVENT + SETTLED
                rows[alg, h] = (e.max(), e[late].max(), e.sum() * h, wall)

    print(f"plant.Pe2 error of the '{args.set}' set against the monolithic reference, {args.model} plant, "
          f"0.1 pu Pe2 reference step at {EVENT:g} s, {args.stop:g} s simulated (pu; L1 in pu s; order = "
          f"log2 of the ratio to the next finer step)\n")
    print("| algorithm | step (ms) | max | order | max> | order | L1 | order | wall (s) |")
    print("|---|---:|---:|---:|---:|---:|---:|---:|---:|")
    for alg in ALGORITHMS:
        for k, h in enumerate(STEPS):
            cells = []
            for i in range(3):
                v = rows[alg, h][i]
                order = ""
                if k + 1 < len(STEPS):
                    finer = rows[alg, STEPS[k + 1]][i]
                    order = f"{math.log(v / finer) / math.log(h / STEPS[k + 1]):.2f}" if finer > 0 else ""
                cells += [f"{v:.2e}", order]
            print(f"| {alg} | {h * 1e3:g} | " + " | ".join(cells) + f" | {rows[alg, h][3]:.2f} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
