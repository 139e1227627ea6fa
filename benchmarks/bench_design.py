"""Benchmark of the μ design: the whole design of both UPFC loops against the 60 s target, with per-iteration times.

    PYTHONPATH=. python benchmarks/bench_design.py            # UPFC design (both loops) + textbook D–K
    PYTHONPATH=. python benchmarks/bench_design.py --dkpy     # also dkpy on the textbook problem, if installed

Prints wall-clock and CPU seconds (this process plus the guard's worker; the machine is shared, so CPU time is
the stabler number) and the ratio to the target. The textbook run is Skogestad & Postlethwaite's distillation D–K (4th-order D-fits) until μ stalls.
"""
from __future__ import annotations

import argparse
import time

import numpy as np

TARGET_S = 60.0


def _timed(fn):
    """(result, wall s, CPU s of this process plus the guard's worker process)."""
    from controllers.mu.guard import worker_cpu_seconds

    w0, c0, g0 = time.perf_counter(), time.process_time(), worker_cpu_seconds()
    out = fn()
    return out, time.perf_counter() - w0, time.process_time() - c0 + worker_cpu_seconds() - g0


def bench_upfc() -> None:
    from controllers.mu import design as mu_design
    from controllers.mu.guard import guarded

    guarded("sleep", 0.0)          # start the guard's worker outside the timing (a one-off ~1 s)
    lines = []
    d, wall, cpu = _timed(lambda: mu_design.design(log=lines.append))
    print(f"UPFC design, both loops (D-K, reduction, tuning, whole-loop checks): {wall:6.1f} s wall, "
          f"{cpu:6.1f} s CPU (incl. the guard worker); target {TARGET_S:.0f} s -> ratio {wall / TARGET_S:.2f}")
    for loop, ld in d.loops.items():
        its = ld.dk.log
        print(f"  {loop}: {len(its)} D-K iterations in {ld.seconds['dk']:.1f} s, reduction {ld.seconds['reduction']:.1f} s;"
              f" full order {ld.full.n} mu {ld.mu_full.peak_upper:.4f} -> order {ld.reduced.n} mu "
              f"{ld.mu_reduced.peak_upper:.4f} ({ld.reduction})")
        print("     per iteration (s): " + " ".join(f"{it.seconds:.2f}" for it in its))


def bench_textbook() -> float:
    from controllers.mu import textbook as tb
    from controllers.mu.dk import dk_iteration

    r, wall, cpu = _timed(lambda: dk_iteration(tb.generalized_plant(), 2, 2, tb.BLOCKS, np.logspace(-4, 3, 71),
                                               max_iter=30, max_fit_order=4, min_fit_order=4, fit_slack=1e-4,
                                               stall_iters=8))
    mus = [it.mu_upper for it in r.log]
    first_below = next((it.iteration for it in r.log if it.mu_upper <= 1.0), None)
    print(f"textbook D-K (distillation): {len(r.log)} iterations, {wall:.1f} s wall, {cpu:.1f} s CPU; "
          f"gamma_1 {r.log[0].gamma:.4f} (book 1.1798); best mu {min(mus):.4f} (book 0.9975) at iteration "
          f"{r.best_iteration}; mu <= 1 from iteration {first_below}")
    print("     per iteration (s): " + " ".join(f"{it.seconds:.2f}" for it in r.log))
    return wall


def bench_dkpy(ours: float) -> None:
    try:
        import dkpy
    except ImportError:
        print("dkpy: not installed (pip install dkpy to compare)")
        return
    eg = dkpy.example_skogestad2006_p325()
    bs = [dkpy.ComplexFullBlock(1, 1), dkpy.ComplexFullBlock(1, 1), dkpy.ComplexFullBlock(2, 2)]
    dk = dkpy.DkIterListOrder(controller_synthesis=dkpy.HinfSynSlicot(),
                              structured_singular_value=dkpy.SsvLmiBisection(),
                              d_scale_fit=dkpy.DScaleFitSlicot(), fit_orders=[4, 4, 4])
    try:
        (K, N, mu, fits, info), wall, _ = _timed(lambda: dk.synthesize(eg["P"], eg["n_y"], eg["n_u"],
                                                                        np.logspace(-3, 3, 61), bs))
        print(f"dkpy {dkpy.__name__} (3 iterations, order-4 fits): mu {mu:.4f} in {wall:.1f} s "
              f"({wall / ours:.1f}x our whole textbook run)")
    except Exception as exc:  # dkpy's LMI solver can abort; report it rather than stop the benchmark
        print(f"dkpy failed: {type(exc).__name__}: {exc}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dkpy", action="store_true", help="also run dkpy on the textbook problem")
    ap.add_argument("--skip-textbook", action="store_true")
    args = ap.parse_args()
    bench_upfc()
    ours = bench_textbook() if not args.skip_textbook else 1.0
    if args.dkpy:
        bench_dkpy(ours)


if __name__ == "__main__":
    main()
