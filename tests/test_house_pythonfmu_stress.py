"""Issue 13, defect 7: the master no longer imports an FMU's Python module to work around pythonfmu 0.7 (that is
the opt-in cosim.master.compat.pythonfmu07 now). Measured here that the FMU side alone suffices: the study's FMUs
pin their own globals (fmus/runtime/fmu_base.py), and the plain test FMU keeps its globals through its methods.
Many instantiations, resets and FMU-state rollbacks (iterative) in one process, garbage collected each round:
no crash, and the slave module's dict never loses references (it lost one per instantiation before the pins,
and the interpreter crashed once it reached zero; the lag's count grows, as each instantiation executes its
script again)."""
from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from fmus_for_tests.support import LOOP, LOOP_CONNECTIONS, lag_fmu, ssd_text, write_ssp  # noqa: F401

ROOT = Path(__file__).resolve().parents[1]
STRESS = """
import gc, json, sys
from cosim.master.algorithms import make_algorithm
from cosim.master.execution import Execution
from cosim.master.ssp import read_system
system = read_system(sys.argv[1])
counts = []
for i in range(4):
    with Execution(system) as ex:
        for r in range(3):
            ex.run(make_algorithm("iterative"), step=1e-3, stop=0.02)
        module = sys.modules[sys.argv[2]] if sys.argv[2] in sys.modules else \\
            next(m for n, m in sys.modules.items() if n.startswith(sys.argv[2]))
    gc.collect()
    counts.append(sys.getrefcount(module.__dict__))
print(json.dumps({"counts": counts, "compat_loaded": "cosim.master.compat.pythonfmu07" in sys.modules}))
"""


def _stress(ssp, module_prefix):
    proc = subprocess.run([sys.executable, "-c", STRESS, str(ssp), module_prefix], cwd=ROOT, capture_output=True,
                          text=True, timeout=300, env={**__import__("os").environ, "PYTHONMALLOC": "debug"})
    assert proc.returncode == 0, proc.stderr[-2000:]
    out = json.loads(proc.stdout.splitlines()[-1])
    assert not out["compat_loaded"]
    counts = out["counts"]  # 4 rounds of (instantiations + 2 resets) each: never a lost reference
    assert all(b >= a for a, b in zip(counts, counts[1:])), counts


@pytest.mark.parametrize("set_name", ["pi"])
def test_study_fmus_need_no_help_from_the_master(built_fmus, set_name):
    _stress(built_fmus / f"{set_name}.ssp", "upfc_plant")


def test_plain_pythonfmu_test_fmu_needs_no_help_either(lag_fmu, tmp_path):
    ssd = ssd_text({"a": "lag.fmu", "b": "lag.fmu"}, LOOP_CONNECTIONS, parameters=LOOP, stop=1.0, step=0.01)
    _stress(write_ssp(tmp_path / "loop.ssp", ssd, {"lag.fmu": lag_fmu}), "cosim_test_lag")
