"""The sweep's points: where in the uncertainty region, and with which plant-parameter spreads.

A point is one loading (P, Q at the generator terminal, pu on machine base; Vt in pu) and one multiplier per
spread plant parameter (1.0 = the plant's nominal value). Two ways to place points:

* ``grid_points``: an nP x nQ grid, the region's corners included (``--grid 10x10``);
* ``sample_points``: N points drawn uniformly over the region (``--samples N --seed S``).

Spreads (``--spread M=0.1``: M uniform in [0.9, 1.1] x nominal) are drawn uniformly and independently for every
point; with a grid they come on top of it: ``--samples N`` then means N parameter draws at every grid node. The
same seed gives the same points on every machine (NumPy's PCG64 generator).

Each point's id is a hash of its inputs, so a rerun recognises finished points whatever order or plan produced
them, and two plans that share points (a 5x5 grid inside a 9x9) share their results.
"""
from __future__ import annotations

import hashlib
import json
import math
import re
from dataclasses import dataclass, field
from typing import Iterable, Mapping

import numpy as np

from cosim.master.errors import CosimError

REGION = {"P": (0.7, 1.15), "Q": (0.1, 0.3)}
"""The paper's uncertainty region (pu): 0.7 <= P <= 1.15, 0.1 <= Q <= 0.3 (the same as plant.params)."""

VT = 1.032
"""Terminal voltage of every loading of the paper's Table 2 (pu)."""

SPREAD_PARAMETERS = {
    "x_tl": "reactance of line 1, the line without the UPFC (pu)",
    "x_BV": "reactance of line 2, the UPFC line (pu)",
    "M": "inertia constant M = 2H (s)",
    "Tdo": "d-axis open-circuit transient time constant T'do (s)",
    "Cdc": "DC-link capacitance (pu)",
}
"""Plant parameters a sweep may spread, by their plant FMU parameter names (``plant.<name>``)."""

MAX_SPREAD = 0.9
"""Largest relative spread: a parameter must stay positive."""

MAX_RUNS = 100_000
"""Most runs (points x sets x scenarios) one sweep plans. Planning alone takes about 4 s per 100 000 runs on this
2-core machine (a grid of 1e12 points was a silent hang), and a run costs 0.3-2 s of CPU: 100 000 runs are hours
to days of work for one results file. Split a larger study over several ``--out`` files (``--P``/``--Q`` ranges)."""


@dataclass(frozen=True)
class Region:
    """A rectangle in the P-Q plane (pu); both ranges closed, ``lo <= hi``."""

    P: tuple[float, float] = REGION["P"]
    Q: tuple[float, float] = REGION["Q"]

    def __post_init__(self):
        for name in ("P", "Q"):
            lo, hi = getattr(self, name)
            if not (math.isfinite(lo) and math.isfinite(hi)):
                raise CosimError(f"{name} range {lo:g}..{hi:g}: expected finite numbers (pu)")
            if lo > hi:
                raise CosimError(f"{name} range {lo:g}..{hi:g} is inverted: expected low <= high (pu)")
        if self.P[0] <= 0:
            raise CosimError(f"P range {self.P[0]:g}..{self.P[1]:g}: the generator must deliver power, expected P > 0")


@dataclass(frozen=True)
class Point:
    """One sweep point: loading (pu) and the multipliers of the spread parameters (1.0 = nominal)."""

    P: float
    Q: float
    Vt: float = VT
    scales: Mapping[str, float] = field(default_factory=dict)

    @property
    def id(self) -> str:
        """12 hex digits identifying the inputs (P, Q, Vt and every multiplier other than 1)."""
        key = [repr(float(self.P)), repr(float(self.Q)), repr(float(self.Vt))]
        key += [f"{k}={float(v)!r}" for k, v in sorted(self.scales.items()) if float(v) != 1.0]
        return hashlib.sha1(json.dumps(key).encode()).hexdigest()[:12]

    def scale(self, name: str) -> float:
        """The multiplier of plant parameter ``name`` (1.0 if not spread)."""
        return float(self.scales.get(name, 1.0))

    def __hash__(self) -> int:          # ``scales`` is a dict: hash by the inputs' id instead
        return hash(self.id)


def parse_range(text: str, name: str) -> tuple[float, float]:
    """``"0.7:1.15"`` (or ``"0.7,1.15"``) -> (0.7, 1.15); one number gives a degenerate range."""
    parts = re.split(r"[:,]", text.strip())
    try:
        values = [float(p) for p in parts]
    except ValueError:
        raise CosimError(f"--{name} {text!r}: expected LOW:HIGH in pu, e.g. 0.7:1.15") from None
    if len(values) == 1:
        values *= 2
    if len(values) != 2:
        raise CosimError(f"--{name} {text!r}: expected LOW:HIGH in pu, e.g. 0.7:1.15")
    return values[0], values[1]


def parse_grid(text: str) -> tuple[int, int]:
    """``"10x10"`` -> (10, 10): points along P, then along Q; ``"10"`` means 10 x 10."""
    m = re.fullmatch(r"\s*(\d+)\s*(?:[xX*]\s*(\d+))?\s*", text or "")
    if not m:
        raise CosimError(f"--grid {text!r}: expected NPxNQ, e.g. 10x10")
    n_p, n_q = int(m.group(1)), int(m.group(2) or m.group(1))
    if n_p < 1 or n_q < 1:
        raise CosimError(f"--grid {text!r}: expected at least one point along P and along Q")
    return n_p, n_q


def grid_size(n_p: int, n_q: int, region: Region = Region(), draws: int = 1) -> int:
    """How many points :func:`grid_points` gives for these arguments (a degenerate range is one value), without
    making them."""
    return (1 if region.P[0] == region.P[1] else n_p) * (1 if region.Q[0] == region.Q[1] else n_q) * draws


def check_plan_size(points: int, sets: int = 1, scenarios: int = 1, what: str = "the plan") -> None:
    """Raise a one-line :class:`CosimError` (``what`` names the option) if ``points`` x ``sets`` x ``scenarios`` runs
    exceed :data:`MAX_RUNS`; checked before anything is planned."""
    runs = points * sets * scenarios
    if runs > MAX_RUNS:
        plan = f"{points:,} points" if sets == scenarios == 1 else \
            f"{points:,} points x {sets} sets x {scenarios} scenarios = {runs:,} runs"
        raise CosimError(f"{what}: {plan}; expected at most {MAX_RUNS:,} runs in one sweep (planning alone takes "
                         f"seconds per 100,000): split the region with --P/--Q over several --out files")


def parse_spreads(items: Iterable[str] | None) -> dict[str, float]:
    """``["M=0.1", "x_tl=5%"]`` -> {"M": 0.1, "x_tl": 0.05}: relative half-widths of uniform spreads."""
    out: dict[str, float] = {}
    for item in items or ():
        name, sep, value = (s.strip() for s in item.partition("="))
        if not sep:
            raise CosimError(f"--spread {item!r}: expected NAME=FRACTION, e.g. M=0.1 or M=10%")
        if name not in SPREAD_PARAMETERS:
            raise CosimError(f"--spread {item!r}: unknown plant parameter {name!r}; "
                             f"spreadable: {', '.join(SPREAD_PARAMETERS)}")
        try:
            frac = float(value[:-1]) / 100 if value.endswith("%") else float(value)
        except ValueError:
            raise CosimError(f"--spread {item!r}: expected a fraction (0.1) or a percentage (10%)") from None
        if not (0 <= frac <= MAX_SPREAD):
            raise CosimError(f"--spread {item!r}: expected a relative spread between 0 and {MAX_SPREAD:g}")
        if name in out:
            raise CosimError(f"--spread {name} given twice")
        out[name] = frac
    return out


def _draw_scales(rng: np.random.Generator, spreads: Mapping[str, float]) -> dict[str, float]:
    return {name: float(1.0 + spreads[name] * rng.uniform(-1.0, 1.0)) for name in sorted(spreads)}


def grid_points(n_p: int, n_q: int, region: Region = Region(), vt: float = VT,
                spreads: Mapping[str, float] | None = None, draws: int = 1, seed: int = 0) -> list[Point]:
    """The nP x nQ grid over ``region`` (P outer, Q inner), with ``draws`` spread draws per node if spreads given.

    A degenerate range (lo == hi) takes a single value whatever n says.
    """
    spreads = dict(spreads or {})
    if n_p < 1 or n_q < 1:
        raise CosimError("a grid needs at least one point along P and along Q")
    if draws < 1:
        raise CosimError(f"{draws} parameter draws per grid node: expected at least 1")
    check_plan_size(grid_size(n_p, n_q, region, draws), what=f"a {n_p}x{n_q} grid")
    ps = _axis(region.P, n_p)
    qs = _axis(region.Q, n_q)
    rng = np.random.default_rng(seed)
    points = []
    for p in ps:
        for q in qs:
            if spreads:
                points += [Point(p, q, vt, _draw_scales(rng, spreads)) for _ in range(draws)]
            else:
                points.append(Point(p, q, vt))
    return points


def _axis(bounds: tuple[float, float], n: int) -> list[float]:
    lo, hi = bounds
    if lo == hi:
        return [float(lo)]
    return [float(v) for v in np.linspace(lo, hi, n)]


def sample_points(n: int, seed: int, region: Region = Region(), vt: float = VT,
                  spreads: Mapping[str, float] | None = None) -> list[Point]:
    """``n`` points drawn uniformly over ``region``, each with its own spread draw; reproducible from ``seed``."""
    if n < 1:
        raise CosimError(f"--samples {n}: expected at least one sample")
    check_plan_size(n, what=f"--samples {n}")
    spreads = dict(spreads or {})
    rng = np.random.default_rng(seed)
    points = []
    for _ in range(n):
        p = float(rng.uniform(*region.P)) if region.P[0] < region.P[1] else float(region.P[0])
        q = float(rng.uniform(*region.Q)) if region.Q[0] < region.Q[1] else float(region.Q[0])
        points.append(Point(p, q, vt, _draw_scales(rng, spreads)))
    return points


def unique(points: Iterable[Point]) -> list[Point]:
    """The points in order, duplicates (same id) dropped."""
    seen, out = set(), []
    for pt in points:
        if pt.id not in seen:
            seen.add(pt.id)
            out.append(pt)
    return out
