"""What the benchmarks report about the machine beside their timings."""
from __future__ import annotations

import os
from pathlib import Path


def stolen_cpu_s() -> float:
    """CPU seconds the hypervisor stole since boot, summed over cores (Linux ``/proc/stat`` steal; 0 elsewhere).

    On this VM the steal reaches seconds per minute when both cores are busy, and the same code then runs up to
    twice as long: print the difference over a timed section beside its time."""
    try:
        fields = Path("/proc/stat").read_text().split("\n", 1)[0].split()
        return int(fields[8]) / os.sysconf("SC_CLK_TCK")
    except (OSError, IndexError, ValueError):
        return 0.0
