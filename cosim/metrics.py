"""Performance indices of one run: pure functions over sampled signals (time in s, signals in pu).

Definitions (t0 = the disturbance instant; only samples with t >= t0 enter the integrals and the settling time):

* Pe2 tracking error ``e(t) = r(t) - dPe2(t)`` with ``r(t) = A`` for t >= t0 (A = the reference step, pu); for a
  scenario without a Pe2 reference step (A = 0) the error is the deviation itself, ``e = -dPe2``.
* ``IAE = int_t0^T |e| dt`` (pu s), ``ITAE = int_t0^T (t - t0) |e| dt`` (pu s^2), by the trapezoidal rule on the
  samples as recorded (non-uniform steps allowed). For a first-order response ``dPe2 = A (1 - exp(-(t-t0)/tau))``
  they tend to ``tau |A|`` and ``tau^2 |A|`` as T grows.
* Settling time (s after t0): the earliest time after which ``|dPe2 - target|`` stays within ``band`` until the end
  of the record; target = the reference after the step (A, or 0 without a reference step), band = 2 % of the step
  size (see :attr:`cosim.scenarios.Case.settling_band`). The crossing is interpolated linearly between the last
  sample outside the band and the next one. ``None`` if the last sample is outside the band (it never settles
  within the record) -- e.g. a loop without integral action on Pe2 after a Pm step. First order: ``tau ln 50``.
* Overshoot (%): ``100 max(0, max sign(A)(dPe2 - A)) / |A|`` over t >= t0, for reference steps; ``None`` for
  scenarios without a reference step (there is nothing to overshoot; IAE and ITAE then measure the deviation).
* Peak ``|dVdc|``, peak ``|dw|`` (pu) over the whole record (a deviation before t0 means a wrong initial point and
  is not hidden); ``ITAE_dw = int_t0^T (t - t0) |dw| dt`` (pu s^2).
* ``stable``: see :func:`stability`.

Non-finite results are reported as ``None`` (JSON ``null``), never as NaN or Infinity.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Mapping

import numpy as np

from cosim.errors import CosimError

SIGNALS = ("dPe2", "dVdc", "dw")
"""The plant outputs the indices read (deviations from the operating point, pu): ``plant.<name>`` in results."""

SUMMARY_KEYS = (
    "IAE_Pe2",
    "ITAE_Pe2",
    "settling_time_Pe2_s",
    "overshoot_Pe2_pct",
    "max_abs_dVdc",
    "max_abs_dw",
    "ITAE_dw",
    "stable",
)
"""The per-set keys of ``summary.json`` (docs/interface.md), in order."""

TAIL_FRACTION = 0.4
"""Share of the post-disturbance record the stability judgement looks at (two equal windows)."""

GROWTH_TOLERANCE = 1e-3
"""Largest relative growth of the envelope between the two tail windows still judged not growing."""

SETTLED_FLOOR_REL = 1e-6
SETTLED_FLOOR_ABS = 1e-9
"""A tail whose envelope is below ``SETTLED_FLOOR_ABS + SETTLED_FLOOR_REL * peak`` (pu) counts as settled."""


def _arrays(time, y) -> tuple[np.ndarray, np.ndarray]:
    t = np.asarray(time, dtype=float)
    v = np.asarray(y, dtype=float)
    if t.ndim != 1 or v.shape != t.shape:
        raise CosimError(f"time and signal must be 1-D arrays of one length, got shapes {t.shape} and {v.shape}")
    if t.size < 2 or np.any(np.diff(t) <= 0):
        raise CosimError("time must hold at least two strictly increasing samples")
    return t, v


def _after(t: np.ndarray, v: np.ndarray, t0: float) -> tuple[np.ndarray, np.ndarray]:
    """Samples with t >= t0 (a small tolerance absorbs rounding of the grid); the gap before the first is dropped."""
    keep = t >= t0 - 1e-9 * max(1.0, abs(t0))
    if np.count_nonzero(keep) < 2:
        raise CosimError(f"the record ends before the disturbance at t = {t0:g} s")
    return t[keep], v[keep]


def trapezoid(t: np.ndarray, f: np.ndarray) -> float:
    """Integral of samples ``f`` over ``t`` by the trapezoidal rule."""
    return float(np.sum(0.5 * (f[1:] + f[:-1]) * np.diff(t)))


def pe2_error(time, dpe2, t0: float, ref_step: float) -> np.ndarray:
    """Tracking error ``r - dPe2`` (pu) with the reference ``r = ref_step`` from ``t0`` on, 0 before."""
    t, y = _arrays(time, dpe2)
    return np.where(t >= t0 - 1e-9 * max(1.0, abs(t0)), ref_step, 0.0) - y


def iae(time, error, t0: float) -> float:
    """Integral of ``|error|`` from ``t0`` to the end (pu s)."""
    t, e = _after(*_arrays(time, error), t0)
    return trapezoid(t, np.abs(e))


def itae(time, error, t0: float) -> float:
    """Integral of ``(t - t0) |error|`` from ``t0`` to the end (pu s^2): time counted from the disturbance."""
    t, e = _after(*_arrays(time, error), t0)
    return trapezoid(t, (t - t0) * np.abs(e))


def settling_time(time, y, t0: float, target: float, band: float) -> float | None:
    """Seconds after ``t0`` from which ``|y - target| <= band`` holds to the end of the record; ``None`` if never.

    0 if the signal is within the band from ``t0`` on. The crossing is interpolated linearly between samples.
    """
    if not band > 0:
        raise CosimError(f"settling band must be positive, got {band!r}")
    t, v = _after(*_arrays(time, y), t0)
    excess = np.abs(v - target) - band
    if not np.all(np.isfinite(excess)):
        return None
    outside = np.flatnonzero(excess > 0)
    if outside.size == 0:
        return 0.0
    k = int(outside[-1])
    if k == t.size - 1:
        return None
    d0, d1 = excess[k], excess[k + 1]
    crossing = t[k] + (t[k + 1] - t[k]) * d0 / (d0 - d1)
    return float(crossing - t0)


def overshoot_pct(time, y, t0: float, step: float) -> float | None:
    """Overshoot beyond a reference step of size ``step`` (%), 0 if none; ``None`` when ``step`` is 0."""
    if step == 0:
        return None
    t, v = _after(*_arrays(time, y), t0)
    if not np.all(np.isfinite(v)):
        return None
    beyond = np.max(math.copysign(1.0, step) * (v - step))
    return float(100.0 * max(0.0, beyond) / abs(step))


def peak_abs(y) -> float:
    """Largest ``|y|`` over the record (pu); NaN if any sample is not finite."""
    v = np.asarray(y, dtype=float)
    return float(np.max(np.abs(v))) if np.all(np.isfinite(v)) else math.nan


def recovery_time(time, dw, t_clear: float, threshold: float = 1e-4) -> float | None:
    """Seconds after ``t_clear`` from which ``|dw| < threshold`` (pu) holds to the end; ``None`` if never."""
    return settling_time(time, dw, t_clear, 0.0, threshold)


@dataclass(frozen=True)
class Stability:
    """Verdict of :func:`stability`; ``growth`` is the envelope ratio late/early per signal (None if settled)."""

    stable: bool
    reason: str
    growth: Mapping[str, float | None]

    def __bool__(self) -> bool:
        return self.stable


def envelope_growth(time, y, t0: float, tail_fraction: float = TAIL_FRACTION) -> float | None:
    """Envelope ratio of the last two windows of the post-disturbance record; ``None`` if the tail has settled.

    The tail is the last ``tail_fraction`` of the record after ``t0``, cut into an early and a late window of equal
    duration; each window's envelope is ``max |y - median(tail)|``. A decaying response gives a ratio below 1, a
    growing one above 1 (for oscillations, as long as a window spans at least half a period). The tail counts as
    settled when its envelope is below ``SETTLED_FLOOR_ABS + SETTLED_FLOOR_REL * max|y|`` (pu). Raises
    :class:`CosimError` if a window holds fewer than two samples.
    """
    t, v = _after(*_arrays(time, y), t0)
    if not np.all(np.isfinite(v)):
        return math.inf
    start = t[-1] - tail_fraction * (t[-1] - t0)
    middle = t[-1] - 0.5 * tail_fraction * (t[-1] - t0)
    early = (t >= start) & (t < middle)
    late = t >= middle
    if np.count_nonzero(early) < 2 or np.count_nonzero(late) < 2:
        raise CosimError("the record after the disturbance is too short to judge stability")
    centre = np.median(v[t >= start])
    env_early = float(np.max(np.abs(v[early] - centre)))
    env_late = float(np.max(np.abs(v[late] - centre)))
    floor = SETTLED_FLOOR_ABS + SETTLED_FLOOR_REL * float(np.max(np.abs(v)))
    if max(env_early, env_late) <= floor:
        return None
    return env_late / env_early if env_early > 0 else math.inf


def stability(time, signals: Mapping[str, np.ndarray], t0: float) -> Stability:
    """Judge a run stable: every signal finite, and every tail settled or with an envelope not growing.

    "Not growing" means the late window's envelope is at most ``1 + GROWTH_TOLERANCE`` times the early one's
    (:func:`envelope_growth`). A decaying oscillation is stable, a growing one unstable. A finite record cannot
    tell a marginal response (an undamped oscillation, an integrator's ramp) from a very slow decay: those sit at
    the boundary and are judged by the tolerance; the ratios are returned so a report can show them.
    """
    growth: dict[str, float | None] = {}
    for name, y in signals.items():
        if not np.all(np.isfinite(np.asarray(y, dtype=float))):
            return Stability(False, f"{name} is not finite", {**growth, name: math.inf})
        growth[name] = envelope_growth(time, y, t0)
    growing = [n for n, g in growth.items() if g is not None and g > 1.0 + GROWTH_TOLERANCE]
    if growing:
        detail = ", ".join(f"{n} x{growth[n]:.4g}" for n in growing)
        return Stability(False, f"envelope growing over the tail: {detail}", growth)
    return Stability(True, "finite, envelope decaying or settled", growth)


def _finite_or_none(x):
    if x is None or isinstance(x, bool):
        return x
    return float(x) if math.isfinite(x) else None


def get_signal(signals: Mapping[str, np.ndarray], name: str) -> np.ndarray:
    """Signal ``name`` (e.g. ``dPe2``) from results keyed ``plant.<name>`` (results.csv columns) or bare names."""
    for key in (f"plant.{name}", name):
        if key in signals:
            return np.asarray(signals[key], dtype=float)
    raise CosimError(f"signal 'plant.{name}' missing from the results; have: {', '.join(signals) or 'none'}")


def _case(scenario):
    if isinstance(scenario, str):
        from cosim.scenarios import get_case, get_scenario

        return get_case(scenario) if "@" in scenario else get_scenario(scenario).cases[0]
    return scenario


def summarize(time, signals: Mapping[str, np.ndarray], scenario) -> dict:
    """The ``summary.json`` entry of one set for one run (keys :data:`SUMMARY_KEYS`).

    ``signals`` holds ``plant.dPe2``, ``plant.dVdc`` and ``plant.dw`` (or the bare names) sampled at ``time``;
    ``scenario`` is a :class:`cosim.scenarios.Case` (or its label, or a scenario name: then its first case, which
    shares event time, step sizes and band with the others). Values are floats (``None`` where undefined or not
    finite) and ``stable`` a bool.
    """
    case = _case(scenario)
    t0, step = case.event_time, case.pe2_ref_step
    t, dpe2 = _arrays(time, get_signal(signals, "dPe2"))
    dvdc, dw = get_signal(signals, "dVdc"), get_signal(signals, "dw")
    _arrays(t, dvdc), _arrays(t, dw)
    error = pe2_error(t, dpe2, t0, step)
    verdict = stability(t, {"dPe2": dpe2, "dVdc": dvdc, "dw": dw}, t0)
    values = {
        "IAE_Pe2": iae(t, error, t0),
        "ITAE_Pe2": itae(t, error, t0),
        "settling_time_Pe2_s": settling_time(t, dpe2, t0, step, case.settling_band),
        "overshoot_Pe2_pct": overshoot_pct(t, dpe2, t0, step),
        "max_abs_dVdc": peak_abs(dvdc),
        "max_abs_dw": peak_abs(dw),
        "ITAE_dw": itae(t, dw, t0),
        "stable": bool(verdict.stable),
    }
    return {k: _finite_or_none(values[k]) for k in SUMMARY_KEYS}


def compare(time, signals: Mapping[str, np.ndarray], ref_time, ref_signals: Mapping[str, np.ndarray]) -> dict:
    """Accuracy of a run against a reference (e.g. the monolithic solution), per signal of :data:`SIGNALS`.

    The reference is interpolated linearly onto ``time`` (it should be sampled at least as finely). Returns
    ``{name: {"max_abs_error": pu, "relative": max_abs_error / max|reference|}}``.
    """
    t = np.asarray(time, dtype=float)
    rt = np.asarray(ref_time, dtype=float)
    inside = (t >= rt[0] - 1e-12) & (t <= rt[-1] + 1e-12)
    out = {}
    for name in SIGNALS:
        y, ry = get_signal(signals, name), get_signal(ref_signals, name)
        err = float(np.max(np.abs(y[inside] - np.interp(t[inside], rt, ry))))
        scale = float(np.max(np.abs(ry)))
        out[name] = {
            "max_abs_error": _finite_or_none(err),
            "relative": _finite_or_none(err / scale) if scale > 0 else None,
        }
    return out
