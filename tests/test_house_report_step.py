"""Issue 13, defect 2: ``upfc-cosim report --step`` reaches both the co-simulation and the monolithic reference
under the default engine (a module-level default runner used to replace it with 1 ms)."""
from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from cosim.cli import report as command
from cosim.study import runner
from cosim.study.scenarios import get_case
from cosim.study.setspec import parse_set_spec

STEP = 2e-3


def test_case_engine_runs_cosimulation_and_reference_at_its_step(built_fmus):
    case = get_case("pe2-step@nominal").with_stop_time(1.2)
    run_case, run_reference, close = runner.case_engine(built_fmus, step=STEP)
    try:
        t, signals = run_case(case, parse_set_spec("pi"))
    finally:
        close()
    t_ref, ref = run_reference(case, parse_set_spec("pi"))
    n = round(1.2 / STEP)
    # the clock counts integer nanoseconds: t_n = n * 2 ms exactly (to the double nearest n * 0.002)
    np.testing.assert_array_equal(t, np.arange(n + 1) * 2_000_000 / 1e9)
    np.testing.assert_allclose(t_ref, t, rtol=0, atol=1e-12)
    assert len(signals["plant.dPe2"]) == len(ref["plant.dPe2"]) == n + 1


def test_report_command_passes_its_step_and_fmu_dir(built_fmus, tmp_path, monkeypatch):
    real, seen = runner.case_engine, []

    def recording(fmu_dir, step, **settings):
        seen.append((fmu_dir, step))
        run_case, run_reference, close = real(fmu_dir, step=step, **settings)

        def checked(case, spec):
            t, signals = run_case(case, spec)
            seen.append(float(np.diff(t).max()))
            return t, signals
        return checked, run_reference, close

    monkeypatch.setattr(runner, "case_engine", recording)
    parser = argparse.ArgumentParser()
    command.add_arguments(parser)
    args = parser.parse_args(["--quick", "--serial", "--stop", "1.2", "--no-loops", "--no-reference", "--set", "pi",
                              "--step", str(STEP), "--fmu-dir", str(built_fmus), "--out", str(tmp_path / "r")])
    assert command.run(args) == 0
    assert (Path(seen[0][0]), seen[0][1]) == (built_fmus, STEP)
    assert seen[1:] and all(abs(h - STEP) < 1e-12 for h in seen[1:])  # every case ran at 2 ms
