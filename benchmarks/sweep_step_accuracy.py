"""How far the sweep's indices move with the co-simulation step: the evidence behind cosim/sweep/steps.py.

    PYTHONPATH=. python benchmarks/sweep_step_accuracy.py [--ssp-dir build/fmus] [--grid 3] [--steps 0.005,0.002]

For each scenario x set, every point of an NxN grid over the uncertainty region (N = --grid) is co-simulated
(Gauss-Seidel, nonlinear plant, 16 s) at 1 ms and at each step of --steps, and the largest relative difference
from 1 ms of every index of summary.json is printed, with whether every stability verdict agrees. The settling
time is listed apart: where a response grazes the ±2 % band it jumps by a period of the residual oscillation at
any step, so its worst case says more about the point than about the step.
"""
from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from cosim.study.metrics import summarize  # noqa: E402
from cosim.sweep import Settings, grid_points  # noqa: E402
from cosim.sweep.engines import get_evaluator, prepare_bundle  # noqa: E402
from cosim.sweep.steps import REFERENCE_STEP  # noqa: E402
from cosim.sweep.tasks import parameters, scenario_case  # noqa: E402

SETS = ("mu", "pi", "published")
SCENARIOS = ("pe2-step", "pm-step", "fault")
INDICES = ("IAE_Pe2", "ITAE_Pe2", "overshoot_Pe2_pct", "max_abs_dw", "max_abs_dVdc", "ITAE_dw")
REFERENCE = REFERENCE_STEP


def ssp_files(ssp_dir: str | None) -> dict:
    if ssp_dir:
        return {s: Path(ssp_dir) / f"{s}.ssp" for s in SETS}
    from fmus.builder import build

    return dict(build(Path(tempfile.mkdtemp(prefix="step-accuracy-fmus-")), sets=SETS).ssp)


def run(step: float, files: dict, points, scenario: str, set_name: str) -> list[dict]:
    settings = Settings(engine="cosim", step=step)
    evaluator = get_evaluator(settings, prepare_bundle(settings, list(SETS), files))
    case = scenario_case(scenario, settings)
    out = []
    for p in points:
        t, signals = evaluator.run(set_name, parameters(case, p), dict(p.scales), case.stop_time)
        out.append(summarize(t, signals, case))
    return out


def relative(a, b) -> float | None:
    if a is None or b is None:
        return None if a == b else float("inf")
    return abs(a - b) / max(abs(b), 1e-30)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--ssp-dir", default=None, help="folder with mu.ssp, pi.ssp, published.ssp (default: build)")
    ap.add_argument("--grid", type=int, default=3, help="N of the NxN grid (default 3)")
    ap.add_argument("--steps", default="0.005", help="steps to compare with 1 ms, comma-separated (s)")
    args = ap.parse_args()
    files = ssp_files(args.ssp_dir)
    points = grid_points(args.grid, args.grid)
    steps = [float(x) for x in args.steps.split(",")]
    print(f"{args.grid}x{args.grid} grid, 16 s runs, Gauss-Seidel; largest relative difference from 1 ms (%)")
    print(f"{'scenario':<10}{'set':<11}{'step':>6}  " + "".join(f"{k:>18}" for k in INDICES)
          + f"{'settling':>10}{'verdicts':>10}")
    for scenario in SCENARIOS:
        for set_name in SETS:
            ref = run(REFERENCE, files, points, scenario, set_name)
            for step in steps:
                got = run(step, files, points, scenario, set_name)
                worst = {k: max(relative(g[k], r[k]) or 0.0 for g, r in zip(got, ref)) for k in INDICES}
                settle = max(relative(g["settling_time_Pe2_s"], r["settling_time_Pe2_s"]) or 0.0
                             for g, r in zip(got, ref))
                same = all(g["stable"] == r["stable"] for g, r in zip(got, ref))
                print(f"{scenario:<10}{set_name:<11}{step * 1e3:>4g}ms  "
                      + "".join(f"{100 * worst[k]:>18.3g}" for k in INDICES)
                      + f"{100 * settle:>10.3g}{'same' if same else 'DIFFER':>10}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
