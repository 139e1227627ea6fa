"""A damped Newton solver for the small square systems of the plant (the operating point), in NumPy only.

The plant FMUs bundle ``plant/`` and must not import SciPy (SciPy's compiled libraries misbehave at the exit of
C hosts), so the operating point is solved here instead of with ``scipy.optimize.root``. The Jacobian is taken by
central differences (truncation error ~h², with h ≈ 6e-6·max(1, |z|) that is ~1e-11 relative, far below what
Newton needs), each step is damped by halving until the residual's norm decreases, and the iteration stops when
the step is below ``xtol`` relative to the unknowns.
"""
from __future__ import annotations

import math
from typing import Callable, Sequence

import numpy as np

Residual = Callable[[Sequence[float]], Sequence[float]]


def _norm(r) -> float:
    return float(np.max(np.abs(r))) if np.all(np.isfinite(r)) else math.inf


def _jacobian(residual: Residual, z: np.ndarray) -> np.ndarray:
    n = z.size
    J = np.empty((n, n))
    for j in range(n):
        h = 6e-6 * max(1.0, abs(z[j]))   # ≈ cbrt(machine eps): balances truncation h² against rounding eps/h
        zp, zm = z.copy(), z.copy()
        zp[j] += h
        zm[j] -= h
        J[:, j] = (np.asarray(residual(zp), dtype=float) - np.asarray(residual(zm), dtype=float)) / (2 * h)
    return J


def solve(residual: Residual, guess: Sequence[float], xtol: float = 1e-13, max_iterations: int = 60) -> np.ndarray:
    """Solve ``residual(z) = 0`` from ``guess``; returns the last iterate (the caller judges its residual).

    Stops when a full or damped step changes no unknown by more than ``xtol·(1 + |z|)``, when the residual is
    exactly zero, or after ``max_iterations``; a singular Jacobian or a step that cannot reduce the residual ends
    the iteration early with the best iterate so far.
    """
    z = np.array(guess, dtype=float)
    r = np.asarray(residual(z), dtype=float)
    f = _norm(r)
    for _ in range(max_iterations):
        if f == 0.0 or not math.isfinite(f):
            break
        try:
            dz = np.linalg.solve(_jacobian(residual, z), -r)
        except np.linalg.LinAlgError:
            break
        if not np.all(np.isfinite(dz)):
            break
        lam = 1.0
        while lam > 1e-6:
            trial = z + lam * dz
            r_trial = np.asarray(residual(trial), dtype=float)
            f_trial = _norm(r_trial)
            if f_trial < f or (f_trial == f and lam == 1.0):
                break
            lam *= 0.5
        else:
            break  # no decrease along the Newton direction: a minimum of |r| that is not a root, or a fold
        small = bool(np.all(np.abs(lam * dz) <= xtol * (1.0 + np.abs(z))))
        z, r, f = trial, r_trial, f_trial
        if small:
            break
    return z
