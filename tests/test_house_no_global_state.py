"""Issue 13, defect 7: library functions leave the process's global state alone: drawing the sweep's maps does
not switch matplotlib's backend or load pyplot, and the master reaches an FMU only through FMI."""
from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

MAPS = """
import json, sys, matplotlib
from cosim.sweep.maps import robustness_maps
rows = [{"point_id": f"{p}-{q}", "P": p, "Q": q, "set": "pi", "scenario": "pe2-step", "ITAE_Pe2": 1 + p + q,
         "max_abs_dw": 1e-5 * (1 + p), "max_abs_dVdc": 1e-4, "stable": True, "status": "ok",
         "settling_time_Pe2_s": 1.0} for p in (0.7, 0.85, 1.0) for q in (0.1, 0.2, 0.3)]
path = robustness_maps(rows, sys.argv[1])[0]
print(json.dumps({"backend": matplotlib.get_backend(), "pyplot": "matplotlib.pyplot" in sys.modules,
                  "size": path.stat().st_size}))
"""


def test_maps_keep_the_backend_and_do_not_load_pyplot(tmp_path):
    env = {**__import__("os").environ, "MPLBACKEND": "svg"}   # a caller's choice the library must not change
    proc = subprocess.run([sys.executable, "-c", MAPS, str(tmp_path / "m")], cwd=ROOT, env=env,
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr[-2000:]
    out = json.loads(proc.stdout.splitlines()[-1])
    assert out["backend"] == "svg" and out["pyplot"] is False
    assert out["size"] > 10_000   # a real PNG was drawn
