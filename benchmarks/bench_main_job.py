"""Wall time of the main job, ``upfc-cosim run`` with no options (both sets, 16 s at 1 ms), against its 5 s target.

    PYTHONPATH=. python benchmarks/bench_main_job.py [--rounds 5]

Runs the command as a user does (a fresh interpreter each time, in a scratch folder whose ``build/fmus`` is built
once beforehand, as after the first run), and prints every round's wall time, the fastest, the median and the
slowest, each as a ratio to the target, with the load average at the start and the CPU time the hypervisor stole
during each round (Linux ``/proc/stat`` steal, summed over cores). On this VM the steal reaches seconds per round
when both cores are busy, and the same code then takes twice as long, so one figure alone says little.
"""
from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from machine import stolen_cpu_s

ROOT = Path(__file__).resolve().parents[1]
TARGET_S = 5.0


def _command(*args: str) -> list[str]:
    return [sys.executable, "-m", "cosim.cli", *args]


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--rounds", type=int, default=5)
    args = parser.parse_args()
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    with tempfile.TemporaryDirectory() as scratch:
        subprocess.run(_command("build", "--out", "build/fmus"), cwd=scratch, env=env, check=True,
                       stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        print(f"upfc-cosim run (FMUs built), {args.rounds} rounds, load average {os.getloadavg()[0]:.2f} at start")
        walls = []
        for k in range(args.rounds):
            stolen, started = stolen_cpu_s(), time.perf_counter()
            subprocess.run(_command("run"), cwd=scratch, env=env, check=True, stdout=subprocess.DEVNULL,
                           stderr=subprocess.DEVNULL)
            walls.append(time.perf_counter() - started)
            print(f"  round {k + 1}: {walls[-1]:.2f} s   (CPU stolen by the hypervisor: {stolen_cpu_s() - stolen:.2f} s)")
    for label, value in (("fastest", min(walls)), ("median", statistics.median(walls)), ("slowest", max(walls))):
        print(f"  {label:8s} {value:5.2f} s = {value / TARGET_S:.2f} x the {TARGET_S:g} s target")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
