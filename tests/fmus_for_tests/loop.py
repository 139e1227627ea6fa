"""``PYTHONPATH=tests python -m fmus_for_tests.loop [FILE]`` (from a clone of the repository): build the test lag FMU
(``cosim_test_lag.py``, with pythonfmu) and write FILE (default ``loop.ssp``), the two-lag loop docs/master.md's
example runs. The FMU is built in a temporary folder beside FILE, removed afterwards (nothing goes to $TMPDIR)."""
from __future__ import annotations

import sys
import tempfile
from pathlib import Path

from fmus_for_tests.support import build_lag_fmu, write_loop_ssp


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    target = Path(argv[0] if argv else "loop.ssp").resolve()
    with tempfile.TemporaryDirectory(prefix=".loop-", dir=target.parent) as folder:
        write_loop_ssp(target, build_lag_fmu(Path(folder)))
    print(target)
    return 0


if __name__ == "__main__":
    sys.exit(main())
