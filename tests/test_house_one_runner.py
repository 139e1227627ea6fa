"""The study runs an Execution one way (cosim.study.runner.run_recorded): the case runner, run_ssp and the sweep's
co-simulated points. A sweep point and the case runner give the same numbers, bit for bit, for the same case."""
from __future__ import annotations

import ast
from pathlib import Path

import numpy as np

from cosim.study.runner import CosimRunner, case_parameters
from cosim.study.scenarios import get_case
from cosim.study.setspec import parse_set_spec

ROOT = Path(__file__).resolve().parents[1]


def test_only_the_master_and_the_study_runner_record_runs():
    makers = []
    for path in sorted((ROOT / "cosim").rglob("*.py")):
        for n in ast.walk(ast.parse(path.read_text())):
            if isinstance(n, ast.Call) and getattr(n.func, "id", getattr(n.func, "attr", None)) == "TimeSeriesRecorder":
                makers.append(str(path.relative_to(ROOT)))
    assert sorted(set(makers)) == ["cosim/master/master.py", "cosim/study/runner.py"]


def test_a_sweep_point_equals_the_case_runner(built_fmus, tmp_path):
    from cosim.sweep.cosim_engine import CosimEvaluator, prepare_bundle
    from cosim.sweep.tasks import Settings

    case, spec = get_case("pe2-step@nominal").with_stop_time(1.5), parse_set_spec("pi")
    runner = CosimRunner(built_fmus, ssp_dir=tmp_path, built=True)
    try:
        run = runner.run(case, spec)
    finally:
        runner.close()
    settings = Settings(engine="cosim")
    evaluator = CosimEvaluator(settings, prepare_bundle(settings, ["pi"], {"pi": built_fmus / "pi.ssp"}))
    try:
        t, signals = evaluator.run("pi", case_parameters(case, spec), {}, case.stop_time)
    finally:
        evaluator.close()
    assert np.array_equal(t, run.time)
    for name in ("plant.dPe2", "plant.dVdc", "plant.dw"):
        assert np.array_equal(signals[name], run.signals[name]), name
