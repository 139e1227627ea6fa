"""How far a co-simulated trajectory is from the monolithic reference, sampled at the same instants.

Both records are compared at the communication points t_n = n h (no interpolation). Errors are fractions of the
disturbance size (the 0.1 pu Pe2-reference step): 0.01 is "1 % of the step".

Three numbers per signal, because a zero-order-hold coupling treats the instant of a step differently from the rest:

``max``           max over every t_n of |cosim - reference|. At the event instant t_e the reference already holds
                  the algebraic (direct feed-through) jump of the controllers' D terms, while a Jacobi or
                  Gauss-Seidel co-simulation shows it one macro step later, so for those two this number is the
                  jump itself and does not shrink with h.
``max_settled``   the same max, leaving out the ``window`` macro steps starting at each event (t_e <= t_n <
                  t_e + window h): the lag excites an alternating transient in the algebraic loop (controller D term
                  times the plant's dPe2/dmB feed-through) that decays per step, not per second.
``mean``          the time average of |cosim - reference| over the run: the integral error, which includes the event
                  transient (its area is of order h) and so shows the order of the coupling.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Iterable

import numpy as np

SETTLE_STEPS = 10
"""Macro steps after an event that ``max_settled`` leaves out."""


@dataclass(frozen=True)
class TrajectoryError:
    """Errors of one signal as fractions of ``scale`` (see the module docstring); ``worst_time`` is where
    ``max`` occurs (s)."""

    max: float
    max_settled: float
    mean: float
    worst_time: float


def trajectory_error(time: np.ndarray, cosim: np.ndarray, reference: np.ndarray, scale: float, step: float,
                     events: Iterable[float] = (), window: int = SETTLE_STEPS) -> TrajectoryError:
    """Compare ``cosim`` with ``reference`` (same instants ``time``, s); ``scale`` in the signals' unit,
    ``step`` the macro step (s), ``events`` the disturbance times (s)."""
    time = np.asarray(time, float)
    cosim, reference = np.asarray(cosim, float), np.asarray(reference, float)
    if cosim.shape != reference.shape or cosim.shape != time.shape:
        raise ValueError(f"shapes differ: time {time.shape}, cosim {cosim.shape}, reference {reference.shape}")
    if np.max(np.abs(np.diff(time) - step), initial=0.0) > 1e-9:
        raise ValueError(f"the records are not sampled every {step:g} s")
    e = np.abs(cosim - reference) / scale
    keep = np.ones(e.shape, bool)
    for t_e in events:
        k = (time - t_e) / step
        keep &= ~((k > -1e-9) & (k < window - 1e-9))
    i = int(np.argmax(e))
    return TrajectoryError(float(e[i]), float(e[keep].max()), float(e.mean()), float(time[i]))


def observed_order(errors: dict[float, float]) -> dict[float, float]:
    """log(e(h_prev) / e(h)) / log(h_prev / h) for each step h after the largest (steps in any order)."""
    hs = sorted(errors, reverse=True)
    return {h: float(np.log(errors[a] / errors[h]) / np.log(a / h)) for a, h in zip(hs, hs[1:])}
