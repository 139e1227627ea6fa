"""What the docs say a host needs for the FMUs is what the FMUs import: no FMU imports SciPy (the plant's operating
point is plant/newton.py, the controllers' matrix exponential controllers/expm.py; tests/test_fmu_portable.py runs
them where only NumPy is installed), so no page, docstring or comment may say the FMUs need it."""
from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
NEEDS_SCIPY = re.compile(r"numpy\s*(?:and|/|,)\s*scipy", re.IGNORECASE)
"""How the stale claims were written: "NumPy and SciPy for the FMUs", "NumPy/SciPy", "(NumPy, SciPy)"."""

NOT_ABOUT_THE_FMUS = {"docs/mu.md"}
"""The mu design toolchain (upfc-cosim design), which does use SciPy and slycot; it never runs inside an FMU."""


def _texts():
    yield ROOT / "README.md"
    yield from sorted((ROOT / "docs").glob("*.md"))
    for package in ("fmus", "cosim", "plant", "controllers"):
        yield from sorted((ROOT / package).rglob("*.py"))


def test_no_text_says_the_fmus_need_scipy():
    stale = [f"{path.relative_to(ROOT)}:{n}: {line.strip()}" for path in _texts()
             if str(path.relative_to(ROOT)) not in NOT_ABOUT_THE_FMUS
             for n, line in enumerate(path.read_text(encoding="utf-8").splitlines(), 1) if NEEDS_SCIPY.search(line)]
    assert stale == []
