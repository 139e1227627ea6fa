"""Issue 13, defect 1: an FMU whose fmi2Reset fails is freed and instantiated again before the second run; the
algorithm must then step the new instances (it used to keep the old handles and partial functions, bound before
``initialize()``, and stepped freed memory: a segmentation fault, or silently wrong numbers).

Each case runs in its own interpreter: a failed reset leaves pythonfmu 0.7's native state damaged for later FMUs
in the same process (measured: a later fmi2Instantiate crashed), which is the FMU's problem, not the master's.
"""
from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from fmus_for_tests.support import HERE, ssd_text, write_ssp

ROOT = Path(__file__).resolve().parents[1]

SCRIPT = """
import json, sys
from cosim.master.algorithms import make_algorithm
from cosim.master.execution import Execution
from cosim.master.observers import TimeSeriesRecorder
from cosim.master.ssp import read_system
system = read_system(sys.argv[1])
out = {"runs": [], "same_handles": []}
with Execution(system, observe=["a.y", "b.y"]) as ex:
    for _ in range(2):
        recorder = TimeSeriesRecorder(["a.y", "b.y"])
        algorithm = make_algorithm(sys.argv[2])
        ex.run(algorithm, step=0.01, stop=1.0, observers=[recorder])
        s = recorder.series()
        out["runs"].append({"t": list(s.time), "a": list(s["a.y"]), "b": list(s["b.y"])})
        # the plan the algorithm stepped holds the instance handles the simulators have now
        out["same_handles"].append(all(c is ex.simulators[sim.name].c for sim, _, _, c, *_ in algorithm._fast))
    out["states"] = [s.state for s in ex.simulators.values()]
print(json.dumps(out))
"""


@pytest.fixture(scope="module")
def noreset_ssp(tmp_path_factory):
    """Lags ``a`` (T = 0.3 s, x0 = 1) and ``b`` (T = 0.7 s, x0 = -0.5) in a loop, both refusing fmi2Reset."""
    from fmus_for_tests.support import build_test_fmu

    dest = tmp_path_factory.mktemp("noreset")
    fmu = build_test_fmu(HERE / "cosim_test_noreset.py", dest, needsExecutionTool="false")
    ssd = ssd_text({"a": "noreset.fmu", "b": "noreset.fmu"}, [("a", "y", "b", "u"), ("b", "y", "a", "u")],
                   parameters={"a": {"T": 0.3, "x0": 1.0}, "b": {"T": 0.7, "x0": -0.5}}, stop=1.0, step=0.01)
    return write_ssp(dest / "loop.ssp", ssd, {"noreset.fmu": fmu})


def _jacobi_recursion(n):
    """The loop under Jacobi, written out: x_a(n+1) = e_a x_a(n) + (1 - e_a) x_b(n), the same for b."""
    ea, eb = np.exp(-0.01 / 0.3), np.exp(-0.01 / 0.7)
    xa, xb, out = 1.0, -0.5, [(1.0, -0.5)]
    for _ in range(n):
        xa, xb = ea * xa + (1 - ea) * xb, eb * xb + (1 - eb) * xa
        out.append((xa, xb))
    return np.array(out)


@pytest.mark.parametrize("name", ["jacobi", "gauss-seidel"])
def test_second_run_after_failed_reset_steps_the_new_instances(noreset_ssp, name):
    proc = subprocess.run([sys.executable, "-c", SCRIPT, str(noreset_ssp), name], cwd=ROOT, capture_output=True,
                          text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr[-2000:]   # before the fix: -11 (segmentation fault)
    out = json.loads(proc.stdout.splitlines()[-1])
    assert out["same_handles"] == [True, True]
    assert out["states"] == ["terminated", "terminated"]
    first, second = out["runs"]
    assert second == first                            # same FMUs, same inputs: bit for bit
    if name == "jacobi":  # and the right numbers: the exact recursion, only rounding differs (~1e-16 per step)
        ref = _jacobi_recursion(len(first["t"]) - 1)
        np.testing.assert_allclose(first["a"], ref[:, 0], rtol=0, atol=1e-14)
        np.testing.assert_allclose(first["b"], ref[:, 1], rtol=0, atol=1e-14)
