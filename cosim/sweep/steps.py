"""The sweep's default communication step: the coarsest one measured to keep every index close to 1 ms.

A co-simulated point costs what the FMUs spend per macro step (pythonfmu: about 15 µs per FMU per step on this
2-core machine, whatever the model), so the step sets the price of a sweep: 16 s at 1 ms is about 2 s per point
here, at 5 ms about 0.7 s (the plant FMU still sub-steps its RK4 at 1 ms inside). Measured against 1 ms
(Gauss-Seidel, nonlinear plant, 16 s, 3x3 grid; ``python benchmarks/sweep_step_accuracy.py``):

* ``pe2-step`` and ``pm-step`` with the ``mu`` and ``pi`` sets at 5 ms: IAE, ITAE and overshoot of Pe2, the
  peaks of Δω and ΔVdc and ITAE of Δω within 0.7 %, the same stability verdicts. The settling time moves by
  0.2 % except where the response grazes the ±2 % band, where it jumps by a period of the residual oscillation
  at any step (also between 1 ms and 2 ms);
* the ``published`` set: its Δω and ΔVdc (about 1e-7 pu, as the printed Kpe2 hardly acts) are at the level of
  the 5 ms coupling error: peaks off by 350-400 % (4.5-5 times the 1 ms value);
* the ``fault`` scenarios at 5 ms: IAE of Pe2 and ITAE of Δω within 2 %, not 1 %.

So the default is 5 ms, and 1 ms (the reference) as soon as the published set or a fault scenario is swept.
``--step`` always wins.
"""
from __future__ import annotations

from typing import Sequence

from cosim.master.master import DEFAULT_STEP as REFERENCE_STEP  # noqa: F401 - the name this module's text uses

# REFERENCE_STEP: the communication step (s) of the study's runs, the master's default, the reference the
# coarser steps are measured against.

SCREENING_STEP = 5e-3
"""Default communication step (s) of a co-simulation sweep where it is measured to stay within 1 %."""

MONOLITHIC_SAMPLE = 1e-2
"""Default sample interval (s) of the monolithic engine (its solver's own steps are adaptive)."""

MAX_STEPS = 1_000_000
"""Most macro steps (or monolithic samples) in one run of a sweep: 1000 s at 1 ms, 60 times the study's 16 s. A
run records the whole bus at every step (about 110 bytes a step with the study's SSP files: 110 MB per running
point at the bound) and a point of that many steps takes about 20 s with the native FMUs, minutes with the Python
kind; ``--stop 1e300`` was 2e302 steps and became an internal error on every point."""

_NEEDS_REFERENCE_SETS = ("published",)


def check_run_length(stop: float, step: float) -> None:
    """Raise a one-line :class:`~cosim.master.errors.CosimError` naming ``--stop`` and ``--step`` if a run of
    ``stop`` s at ``step`` s is more than :data:`MAX_STEPS` steps."""
    from cosim.master.errors import CosimError

    steps = stop / step
    if not steps <= MAX_STEPS:
        raise CosimError(f"--stop {stop:g} with --step {step:g}: {steps:.3g} steps per run; expected at most "
                         f"{MAX_STEPS:,} ({MAX_STEPS * REFERENCE_STEP:g} s at {REFERENCE_STEP * 1e3:g} ms): every "
                         f"step of a run is recorded in memory")


def default_step(engine: str, sets: Sequence[str], scenarios: Sequence[str]) -> tuple[float, str]:
    """(step in s, why) for a sweep of ``sets`` x ``scenarios`` on ``engine`` when ``--step`` is not given."""
    if engine != "cosim":
        return MONOLITHIC_SAMPLE, "the monolithic engine's default sample interval"
    from cosim.study.setspec import parse_set_spec

    for label in sets:
        used = set(parse_set_spec(label).sources().values())
        for name in _NEEDS_REFERENCE_SETS:
            if name in used:
                return REFERENCE_STEP, (f"set {label}: its dw and dVdc (about 1e-7 pu) are at the level of the "
                                        f"{SCREENING_STEP * 1e3:g} ms coupling error")
    for scenario in scenarios:
        if scenario.startswith("fault"):
            return REFERENCE_STEP, (f"scenario {scenario}: at {SCREENING_STEP * 1e3:g} ms its indices move by "
                                    "up to 2 %")
    return SCREENING_STEP, (f"every index within 1 % of {REFERENCE_STEP * 1e3:g} ms for these sets and scenarios; "
                            f"--step {REFERENCE_STEP:g} for the reference")
