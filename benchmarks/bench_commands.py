"""Wall time of the user's commands with the native and the Python FMUs, side by side (issue 14's targets).

    PYTHONPATH=. python benchmarks/bench_commands.py [--rounds 5] [--skip build,run,report,sweep]

In a scratch folder, as a user runs them (a fresh ``python -m cosim.cli`` each time, FMUs built beforehand):

* ``build``  ``upfc-cosim build --kind native --force`` (every native FMU for this machine; target <= 10 s);
* ``run``    ``upfc-cosim run`` (the main job: mu and pi, 16 s at 1 ms), ``--kind native`` and ``--kind python``
             interleaved, ``--rounds`` each (target: native <= 1.5 s, median);
* ``report`` ``upfc-cosim report`` (the full report) with the native kind, once (target <= 60 s);
* ``sweep``  ``upfc-cosim sweep --step 1e-3`` (the default 10x10 grid x 2 sets, on the local Dask cluster) with
             the native kind, once (target <= 40 s on 2 cores).

Each line prints the wall time, its ratio to the target and the CPU seconds the hypervisor stole meanwhile
(Linux ``/proc/stat``, summed over cores), with the load average at the start.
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

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from benchmarks.machine import stolen_cpu_s  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
TARGETS_S = {"build": 10.0, "run": 1.5, "report": 60.0, "sweep": 40.0}


def timed(args: list[str], cwd: Path) -> tuple[float, float]:
    """(wall s, stolen CPU s) of ``python -m cosim.cli ARGS`` in ``cwd``; a failure stops the benchmark."""
    env = dict(os.environ, PYTHONPATH=str(ROOT), MPLBACKEND="Agg")
    steal, start = stolen_cpu_s(), time.perf_counter()
    done = subprocess.run([sys.executable, "-m", "cosim.cli", *args], cwd=cwd, env=env, capture_output=True, text=True)
    wall = time.perf_counter() - start
    if done.returncode != 0:
        sys.exit(f"bench_commands: {' '.join(args)} failed (exit {done.returncode}): {done.stderr.strip()[-500:]}")
    return wall, stolen_cpu_s() - steal


def line(what: str, wall: float, steal: float, target: str | None) -> None:
    ratio = f"  {wall / TARGETS_S[target]:5.2f}x of its {TARGETS_S[target]:g} s target" if target else ""
    print(f"{what:34s} {wall:7.2f} s{ratio}  (steal {steal:.2f} s)", flush=True)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=5)
    parser.add_argument("--skip", default="", help="comma-separated: build, run, report, sweep")
    args = parser.parse_args()
    skip = set(filter(None, args.skip.split(",")))
    print(f"load average {os.getloadavg()[0]:.2f}, {os.cpu_count()} cores")
    with tempfile.TemporaryDirectory(prefix="bench-commands-") as tmp:
        work = Path(tmp)
        print("building both kinds first ...", flush=True)
        timed(["build", "--quiet"], work)
        if "build" not in skip:
            line("build --kind native --force", *timed(["build", "--kind", "native", "--force", "--quiet"], work),
                 "build")
        if "run" not in skip:
            walls = {"native": [], "python": []}
            for r in range(args.rounds):
                for kind in walls:
                    wall, steal = timed(["run", "--kind", kind, "--out", f"runs/{kind}"], work)
                    walls[kind].append(wall)
                    line(f"run --kind {kind} (round {r + 1})", wall, steal, "run" if kind == "native" else None)
            med = {k: statistics.median(v) for k, v in walls.items()}
            print(f"run: median native {med['native']:.2f} s ({med['native'] / TARGETS_S['run']:.2f}x of target), "
                  f"python {med['python']:.2f} s; python / native = {med['python'] / med['native']:.2f}")
        if "report" not in skip:
            line("report --kind native", *timed(["report", "--kind", "native", "--out", "report"], work), "report")
        if "sweep" not in skip:
            line("sweep --kind native --step 1e-3", *timed(["sweep", "--kind", "native", "--step", "1e-3",
                                                            "--no-progress", "--out", "sweep/results.csv"], work),
                 "sweep")


if __name__ == "__main__":
    main()
