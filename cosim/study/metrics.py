"""Performance indices of one run: pure functions over sampled signals (time in s, signals in pu).

Definitions (t0 = the disturbance instant; only samples with t >= t0 enter the integrals and the settling time):

* Pe2 tracking error ``e(t) = r(t) - dPe2(t)`` with ``r(t) = A`` for t >= t0 (A = the reference step, pu); for a
  scenario without a Pe2 reference step (A = 0) the error is the deviation itself, ``e = -dPe2``.
* ``IAE = int_t0^T |e| dt`` (pu s), ``ITAE = int_t0^T (t - t0) |e| dt`` (pu s^2), by the trapezoidal rule on the
  samples as recorded (non-uniform steps allowed). For a first-order response ``dPe2 = A (1 - exp(-(t-t0)/tau))``
  they tend to ``tau |A|`` and ``tau^2 |A|`` as T grows.
* Settling time (s after t0): the earliest time after which ``|dPe2 - target|`` stays within ``band`` until the end
  of the record; target = the reference after the step (A, or 0 without a reference step), band = 2 % of the step
  size (see :attr:`cosim.study.scenarios.Case.settling_band`). The crossing is interpolated linearly between the last
  sample outside the band and the next one. ``None`` if the last sample is outside the band (it never settles
  within the record) -- e.g. a loop without integral action on Pe2 after a Pm step. First order: ``tau ln 50``.
* Overshoot (%): ``100 max(0, max sign(A)(dPe2 - A)) / |A|`` over t >= t0, for reference steps; ``None`` for
  scenarios without a reference step (there is nothing to overshoot; IAE and ITAE then measure the deviation).
* Peak ``|dVdc|``, peak ``|dw|`` (pu) over the whole record (a deviation before t0 means a wrong initial point and
  is not hidden); ``ITAE_dw = int_t0^T (t - t0) |dw| dt`` (pu s^2).
* ``stable``: finite, and no growth seen both in the tail's envelope and in the modes identified from the free
  response after the last event; see :func:`stability`.

Non-finite results are reported as ``None`` (JSON ``null``), never as NaN or Infinity.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Mapping, Sequence

import numpy as np

from cosim.master.errors import CosimError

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
"""The per-set keys of ``summary.json`` (docs/contracts.md), in order."""

TAIL_FRACTION = 0.4
"""Share of the post-disturbance record the stability judgement looks at (two equal windows)."""

GROWTH_TOLERANCE = 1e-3
"""Largest relative growth of the envelope between the two tail windows still judged not growing."""

SETTLED_FLOOR_REL = 1e-3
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


@dataclass(frozen=True)
class Stability:
    """Verdict of :func:`stability`.

    ``growth``: envelope ratio late/early of the tail per signal (None if settled, inf if not finite);
    ``growing_modes``: identified modes growing faster than :data:`GROWTH_RATE_TOLERANCE` (1/s, complex), only
    computed when an envelope grows; ``slowest_mode``: the identified mode with the largest real part (1/s), or None
    when no identification was needed.
    """

    stable: bool
    reason: str
    growth: Mapping[str, float | None]
    growing_modes: tuple = ()
    slowest_mode: complex | None = None

    def __bool__(self) -> bool:
        return self.stable


def envelope_growth(time, y, t0: float, tail_fraction: float = TAIL_FRACTION) -> float | None:
    """Envelope ratio of the last two windows of the post-disturbance record; ``None`` if the tail has settled.

    The tail is the last ``tail_fraction`` of the record after ``t0``, cut into an early and a late window of equal
    duration; each window's envelope is ``max |y - median(tail)|``. A decaying response gives a ratio below 1, a
    growing one above 1 -- for oscillations whose period is short beside a window. A slow mode (period or time
    constant comparable to the record) can give any ratio; :func:`stability` settles those by identification.
    The tail counts as settled when its envelope is below ``SETTLED_FLOOR_ABS + SETTLED_FLOOR_REL * max|y|`` (pu).
    Raises :class:`CosimError` if a window holds fewer than two samples.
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


MODAL_BINS = 400
"""Samples the identification works on (bin averages of the record; averaging keeps every mode's e^(lambda t))."""

MODAL_REL_TOL = 1e-7
MODAL_MAX_ORDER = 40
"""Model order: singular values of the data matrix above ``MODAL_REL_TOL`` times the largest, at most this many."""

MODAL_MIN_SHARE = 0.1
"""A growing mode counts if, at the end of the record, it makes at least this share of the tail's envelope."""

MODAL_SKIP = 0.1
"""Share of the record after the last event left out of the identification (the most nonlinear part)."""

GROWTH_RATE_TOLERANCE = 1e-3
"""Largest real part (1/s) of an identified mode still judged not growing: e^(15 s * 1e-3) = 1.015 over a run."""


def identified_modes(time, y, t_start: float):
    """Modes of a free response after ``t_start``: ``(lambda (1/s, complex), amplitude at the end (pu))``.

    Matrix-pencil identification (Hua & Sarkar 1990): the signal is resampled uniformly, bin-averaged to
    :data:`MODAL_BINS` samples (which keeps each mode's e^(lambda t)), differenced (which removes the constant
    final value); the Hankel matrix's pencil gives the poles z = e^(lambda dt), a least-squares fit their
    amplitudes, reported as each mode's contribution to ``y`` at the last sample (pu). ``None`` if fewer than 64
    samples follow ``t_start``.
    """
    t, v = _arrays(time, y)
    keep = t >= t_start
    if np.count_nonzero(keep) < 64:
        return None
    ts = t[keep]
    step = float(np.median(np.diff(ts)))
    n_fine = int((ts[-1] - ts[0]) / step + 1e-9) + 1
    per_bin = max(1, n_fine // MODAL_BINS)
    n_bins = n_fine // per_bin
    if n_bins < 32:
        return None
    grid = ts[0] + step * np.arange(n_bins * per_bin)
    d = np.diff(np.interp(grid, ts, v[keep]).reshape(n_bins, per_bin).mean(axis=1))
    scale = float(np.max(np.abs(d)))
    if scale == 0:
        return np.array([], dtype=complex), np.array([])
    d = d / scale
    n = d.size
    rows = n // 3
    hankel = np.lib.stride_tricks.sliding_window_view(d, n - rows + 1)
    u, sv, vt = np.linalg.svd(hankel[:, :-1], full_matrices=False)
    order = int(min(MODAL_MAX_ORDER, np.count_nonzero(sv > MODAL_REL_TOL * sv[0])))
    pencil = (u[:, :order].T @ hankel[:, 1:] @ vt[:order].T) / sv[:order]
    z = np.linalg.eigvals(pencil).astype(complex)
    z = z[(np.abs(z) > 1e-12) & (np.abs(z - 1) > 1e-12)]
    coef, *_ = np.linalg.lstsq(z[None, :] ** np.arange(n)[:, None], d, rcond=None)
    # d_k = c z^k  <=>  y_k = c z^k / (z - 1) + constant: the mode's part of y at the last bin, carried on to
    # the last sample (a bin mean equals the value at the bin's centre to (lambda dt)^2 / 24)
    lam = np.log(z) / (step * per_bin)
    beyond = ts[-1] - grid[-per_bin:].mean()
    amplitude = scale * np.abs(coef) / np.abs(z - 1) * np.abs(z) ** n * np.exp(lam.real * beyond)
    return lam, amplitude


def _tail_envelope(time, y, t0: float) -> float:
    t, v = _after(*_arrays(time, y), t0)
    tail = t >= t[-1] - 0.5 * TAIL_FRACTION * (t[-1] - t0)
    return float(np.max(np.abs(v[tail] - np.median(v[t >= t[-1] - TAIL_FRACTION * (t[-1] - t0)]))))


OSCILLATION_MIN_CROSSINGS = 4
"""Sign changes of the detrended tail that make it an oscillation (two full swings)."""


def _peak_in_late_window(time, y, t0: float) -> bool:
    """True when the last tail window reaches the signal's largest |value| since ``t0`` (to 0.1 %): a drift
    away from the operating point makes new peaks, a drift back after a larger first excursion does not."""
    t, v = _after(*_arrays(time, y), t0)
    late = t >= t[-1] - 0.5 * TAIL_FRACTION * (t[-1] - t0)
    return float(np.max(np.abs(v[late]))) >= 0.999 * float(np.max(np.abs(v)))


def _grows_beyond_drift(time, y, t0: float) -> bool:
    """True when the envelope still grows after a straight line is taken out of the tail.

    A slow transient that drifts back monotonically (the mu set's DC voltage recovers with a 29 s time constant)
    has a flat envelope ratio near 1 and can fool the identification; without its linear trend it has settled.
    Oscillatory growth, however slow, survives the detrending.
    """
    t, v = _after(*_arrays(time, y), t0)
    tail = t >= t[-1] - TAIL_FRACTION * (t[-1] - t0)
    trend = np.polyval(np.polyfit(t[tail] - t[-1], v[tail], 1), t - t[-1])
    residual = v[tail] - trend[tail]
    # oscillatory growth: the residual swings about the trend (a slow curve left by the line fit crosses it twice)
    if np.count_nonzero(np.diff(np.signbit(residual))) < OSCILLATION_MIN_CROSSINGS:
        return False
    growth = envelope_growth(t, np.where(tail, v - trend, 0.0), t0)
    return growth is not None and growth > 1.0 + GROWTH_TOLERANCE


def _fmt_mode(lam: complex) -> str:
    return f"{lam.real:+.3g}{lam.imag:+.3g}j 1/s"


def stability(time, signals: Mapping[str, np.ndarray], t0: float, t_last: float | None = None) -> Stability:
    """Judge a run stable: every signal finite, and no growth that both a signal's envelope and its modes show.

    1. Every signal finite, else unstable.
    2. Envelope test (:func:`envelope_growth`): a signal whose tail has settled (below 1e-3 of its peak), whose
       envelope grows by at most ``GROWTH_TOLERANCE`` between the two tail windows, or whose growth
       disappears with the tail's linear trend while its last window makes no new peak (a monotone drift back
       after a larger first excursion), is not growing. If none grows: stable.
    3. A rising envelope may be real growth or the look of a slow mode (periods of 15-25 s occur here, longer
       than a window). Each rising signal's free response after the last event ``t_last`` (default ``t0``; the
       fault clearing) is identified (:func:`identified_modes`): unstable if a mode with real part above
       :data:`GROWTH_RATE_TOLERANCE` makes at least :data:`MODAL_MIN_SHARE` of that signal's tail envelope at
       the end of the record; otherwise stable (a slow transient). If the record is too short to identify, the
       envelope decides.

    Both tests must see growth, because each alone errs: the envelope on slow modes, the identification on
    nonlinear responses and on numerical noise. A marginal response (undamped, or a mode slower than ~1e-3 1/s)
    is at the boundary of both; growth that stays below 1e-3 of a signal's peak within the run is not seen.
    """
    growth: dict[str, float | None] = {}
    for name, y in signals.items():
        if not np.all(np.isfinite(np.asarray(y, dtype=float))):
            return Stability(False, f"{name} is not finite", {**growth, name: math.inf})
        growth[name] = envelope_growth(time, y, t0)
    growing = [n for n, g in growth.items() if g is not None and g > 1.0 + GROWTH_TOLERANCE
               and (_grows_beyond_drift(time, signals[n], t0) or _peak_in_late_window(time, signals[n], t0))]
    if not growing:
        return Stability(True, "finite, envelope decaying or settled", growth)
    detail = ", ".join(f"{n} x{growth[n]:.4g}" for n in growing)
    t_last = t0 if t_last is None else t_last
    t_end = float(np.asarray(time, dtype=float)[-1])
    t_fit = t_last + MODAL_SKIP * (t_end - t_last)
    rising, slowest = [], None
    for name in growing:
        modes = identified_modes(time, signals[name], t_fit)
        if modes is None:
            return Stability(False, f"envelope growing over the tail ({detail}); record too short to identify modes",
                             growth)
        lam, amplitude = modes
        share = amplitude / max(_tail_envelope(time, signals[name], t0), 1e-300)
        significant = lam[share >= MODAL_MIN_SHARE]
        if significant.size:
            top = complex(significant[np.argmax(significant.real)])
            slowest = top if slowest is None or top.real > slowest.real else slowest
        rising += [complex(x) for x in significant if x.real > GROWTH_RATE_TOLERANCE]
    if rising:
        rising.sort(key=lambda x: -x.real)
        return Stability(False, f"envelope growing over the tail ({detail}) and a growing mode at "
                                f"{_fmt_mode(rising[0])}", growth, tuple(rising), slowest)
    slow = f" (slowest {_fmt_mode(slowest)})" if slowest is not None else ""
    return Stability(True, f"envelope not decaying over the tail ({detail}), but its modes decay{slow}: "
                           "a slow transient", growth, (), slowest)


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
        from cosim.study.scenarios import get_case, get_scenario

        return get_case(scenario) if "@" in scenario else get_scenario(scenario).cases[0]
    return scenario


def summarize(time, signals: Mapping[str, np.ndarray], scenario) -> dict:
    """The ``summary.json`` entry of one set for one run (keys :data:`SUMMARY_KEYS`).

    ``signals`` holds ``plant.dPe2``, ``plant.dVdc`` and ``plant.dw`` (or the bare names) sampled at ``time``;
    ``scenario`` is a :class:`cosim.study.scenarios.Case` (or its label, or a scenario name: then its first case, which
    shares event time, step sizes and band with the others). Values are floats (``None`` where undefined or not
    finite) and ``stable`` a bool.
    """
    case = _case(scenario)
    t0, step = case.event_time, case.pe2_ref_step
    t, dpe2 = _arrays(time, get_signal(signals, "dPe2"))
    dvdc, dw = get_signal(signals, "dVdc"), get_signal(signals, "dw")
    _arrays(t, dvdc), _arrays(t, dw)
    error = pe2_error(t, dpe2, t0, step)
    # the Pe2 loop is judged on its error (reference - ΔPe2), which decays to 0 when the loop is stable, rather
    # than on ΔPe2, which rises towards the new reference and makes new peaks on a short record
    verdict = stability(t, {"Pe2 error": error, "dVdc": dvdc, "dw": dw}, t0, case.clearing_time or t0)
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


def compare(time, signals: Mapping[str, np.ndarray], ref_time, ref_signals: Mapping[str, np.ndarray],
            events: Sequence[float] = (), window: int | None = None) -> dict:
    """Accuracy of a run against a reference (e.g. the monolithic solution), per signal of :data:`SIGNALS`, by
    the one definition of :func:`cosim.study.accuracy.trajectory_error`: both compared at the run's instants
    t_n (no interpolation; a finer reference must contain them), leaving out the ``window`` macro steps from each
    event instant (``events``, s; default :data:`~cosim.study.accuracy.SETTLE_STEPS`) where a zero-order-hold
    coupling shows the reference's algebraic jump one step late and then an alternating transient that decays
    per step. Returns ``{name: {"max_abs_error": pu (settled), "relative": max_abs_error / max|reference|,
    "at_events": pu (the max over every t_n, events included) or None without events}}``.
    """
    from cosim.study.accuracy import SETTLE_STEPS, trajectory_error

    t = np.asarray(time, dtype=float)
    rt = np.asarray(ref_time, dtype=float)
    k = np.clip(np.searchsorted(rt, t - 1e-9), 0, len(rt) - 1)
    if len(t) < 2 or np.max(np.abs(rt[k] - t)) > 1e-9:
        raise CosimError("compare: the reference is not sampled at the run's instants (a reference run at the "
                         "co-simulation's step, or at a whole fraction of it, is needed)")
    step = float(t[1] - t[0])
    out = {}
    for name in SIGNALS:
        y, ry = get_signal(signals, name), get_signal(ref_signals, name)[k]
        e = trajectory_error(t, y, ry, 1.0, step, events, SETTLE_STEPS if window is None else window)
        scale = float(np.max(np.abs(ry)))
        out[name] = {
            "max_abs_error": _finite_or_none(e.max_settled),
            "relative": _finite_or_none(e.max_settled / scale) if scale > 0 else None,
            "at_events": _finite_or_none(e.max) if len(events) else None,
        }
    return out


def summary_document(case, per_set: Mapping[str, Mapping], algorithm: str, step: float) -> dict:
    """The whole ``summary.json`` (docs/contracts.md): ``{<set>: summarize(...), ...}`` plus ``scenario``,
    ``load``, ``algorithm``, ``step`` (s), and ``case`` (the case label, which tells the fault durations apart).

    Raises :class:`CosimError` if a set label collides with one of those keys or an entry lacks a summary key.
    """
    meta = {"scenario": case.scenario, "load": case.load, "case": case.label, "algorithm": algorithm,
            "step": float(step)}
    document = {}
    for label, summary in per_set.items():
        if label in meta:
            raise CosimError(f"set label {label!r} collides with a summary.json key")
        missing = [k for k in SUMMARY_KEYS if k not in summary]
        if missing:
            raise CosimError(f"summary of set {label!r} lacks {', '.join(missing)}")
        document[label] = {k: _finite_or_none(summary[k]) for k in SUMMARY_KEYS}
    document.update(meta)
    return document
