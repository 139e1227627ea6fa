"""Exact zero-order-hold stepping of a continuous-time LTI system, cheap per step.

A continuous system ``dx/dt = A x + B u``, ``y = C x + D u`` whose input is held constant over a step of length
``h`` advances exactly as ``x(t+h) = Ad x(t) + Bd u`` with ``[[Ad, Bd], [0, I]] = expm([[A, B], [0, 0]] h)``.
That is exact (to rounding) for any ``h``, stiff poles included: Kpe2's pole at -10000 rad/s decays by e^-10 in one
1 ms step and by e^-100 in 10 ms, both represented exactly by ``Ad``. The matrix exponential is computed once
per distinct ``h`` (:func:`expm`, in the set-up path only) and cached.

The per-step path is plain Python on floats: for single-input single-output systems of modest order the update
and the output are generated as straight-line functions of the state tuple (no NumPy call, no allocation beyond
the new tuple), which is what an FMU calls every millisecond. Larger or multi-variable systems fall back to NumPy.

The state is an immutable tuple of floats, so :meth:`LtiKernel.get_state` / :meth:`LtiKernel.set_state`
continue a run bit-identically, and a state survives JSON (``repr`` of a float round-trips exactly).

This module and its sibling ``expm`` import NumPy only (never SciPy), so the two can be bundled into an FMU's
resources as they are: a SciPy loaded into a non-Python FMI host aborts it at exit (see ``fmus.runtime.fmu_base``).
"""
from __future__ import annotations

import math
from typing import Callable, Sequence

import numpy as np

from .expm import expm

#: Largest order for which the straight-line (generated) per-step code is used.
MAX_UNROLLED_ORDER = 16
#: Step lengths equal to within this relative difference share one discretisation. A master that computes its
#: communication points as t0 + k h hands steps that differ from h in the last bits; their state difference is
#: of the order of this tolerance times the state increment, far below any tolerance of interest.
STEP_MATCH_RTOL = 1e-12


def zoh_discretise(A, B, h: float) -> tuple[np.ndarray, np.ndarray]:
    """Return (Ad, Bd) of the exact ZOH discretisation of (A, B) over a step ``h`` (s)."""
    A = np.asarray(A, dtype=float)
    n = A.shape[0] if A.size else 0
    A = A.reshape(n, n)
    B = np.asarray(B, dtype=float)
    m = B.size // n if n else 0
    if n == 0:
        return np.zeros((0, 0)), np.zeros((0, m))
    B = B.reshape(n, m)
    aug = np.zeros((n + m, n + m))
    aug[:n, :n] = A * h
    aug[:n, n:] = B * h
    phi = expm(aug)
    return phi[:n, :n].copy(), phi[:n, n:].copy()


def _affine_function(name: str, M: np.ndarray, N: np.ndarray, n: int) -> Callable:
    """Build ``f(x, u) -> tuple(M @ x + N * u)`` as straight-line code (SISO input ``u``, state tuple ``x``).

    The coefficients are written with ``repr`` so the generated code uses exactly the doubles of M and N.
    """
    args = ", ".join(f"x{j}" for j in range(n))
    rows = []
    for i in range(M.shape[0]):
        terms = [f"{float(M[i, j])!r} * x{j}" for j in range(n) if M[i, j] != 0.0]
        if N[i] != 0.0:
            terms.append(f"{float(N[i])!r} * u")
        rows.append(" + ".join(terms) if terms else "0.0")
    unpack = f"    ({args},) = x\n" if n else ""
    body = f"({', '.join(rows)},)" if rows else "()"
    src = f"def {name}(x, u):\n{unpack}    return {body}\n"
    namespace: dict = {}
    exec(compile(src, f"<lti_kernel.{name}>", "exec"), namespace)  # noqa: S102 - generated from floats only
    return namespace[name]


class LtiKernel:
    """Exact ZOH stepper for ``dx/dt = A x + B u``, ``y = C x + D u``.

    Parameters
    ----------
    A, B, C, D : array_like
        Continuous-time state-space matrices (shapes n x n, n x m, p x n, p x m). Units are those of the system
        (for the controllers: pu or rad in and out, time in s).

    Notes
    -----
    Single-input single-output systems (``m = p = 1``) take scalar ``u`` and return scalar ``y``; others take and
    return sequences. The state starts at zero.
    """

    def __init__(self, A, B, C, D):
        A = np.atleast_2d(np.asarray(A, dtype=float)) if np.size(A) else np.zeros((0, 0))
        n = A.shape[0]
        D = np.atleast_2d(np.asarray(D, dtype=float))
        p, m = D.shape
        self.A = A.reshape(n, n)
        self.B = np.asarray(B, dtype=float).reshape(n, m)
        self.C = np.asarray(C, dtype=float).reshape(p, n)
        self.D = D
        if not (np.all(np.isfinite(self.A)) and np.all(np.isfinite(self.B))
                and np.all(np.isfinite(self.C)) and np.all(np.isfinite(self.D))):
            raise ValueError("LtiKernel: A, B, C, D must be finite")
        self.n_states, self.n_inputs, self.n_outputs = n, m, p
        self.siso = m == 1 and p == 1
        self._unrolled = self.siso and n <= MAX_UNROLLED_ORDER
        self._steppers: dict[float, Callable] = {}
        self._x: tuple = (0.0,) * n
        if self._unrolled:
            self._out = _affine_function("output", self.C, self.D[:, 0], n)
        self.direct_feedthrough = bool(np.any(self.D != 0.0))

    # ---- set-up path (matrix exponential) -------------------------------------------------------------------------
    def prepare(self, h: float) -> None:
        """Discretise for a step of ``h`` seconds (cached; call it ahead of time to keep steps cheap)."""
        self._stepper(h)

    def _stepper(self, h: float) -> Callable:
        step = self._steppers.get(h)
        if step is None:
            if not (isinstance(h, (int, float)) and math.isfinite(h) and h > 0.0):
                raise ValueError(f"LtiKernel: step length must be a positive finite number of seconds, got {h!r}")
            Ad, Bd = zoh_discretise(self.A, self.B, float(h))
            if self._unrolled:
                step = _affine_function("step", Ad, Bd[:, 0] if Bd.size else np.zeros(0), self.n_states)
            else:
                def step(x, u, Ad=Ad, Bd=Bd):
                    return tuple((Ad @ np.asarray(x, dtype=float) + Bd @ np.atleast_1d(u)).tolist())
            if len(self._steppers) > 64:  # bounded cache: variable-step hosts must not grow it forever
                self._steppers.clear()
            self._steppers[h] = step
        return step

    # ---- per-step path ----------------------------------------------------------------------------------------
    def step(self, u, h: float) -> None:
        """Advance the state by ``h`` seconds with the input held at ``u`` (zero-order hold)."""
        step = self._steppers.get(h)
        if step is None:
            step = self._matching_stepper(h)
        self._x = step(self._x, u)

    def _matching_stepper(self, h: float) -> Callable:
        for known, step in self._steppers.items():
            if abs(h - known) <= STEP_MATCH_RTOL * known:
                return step
        return self._stepper(h)

    def output(self, u):
        """Output ``C x + D u`` for the current state and the input ``u`` (direct feed-through included)."""
        if self._unrolled:
            return self._out(self._x, u)[0]
        y = self.C @ np.asarray(self._x, dtype=float) + self.D @ np.atleast_1d(np.asarray(u, dtype=float))
        return float(y[0]) if self.siso else tuple(y.tolist())

    def state_output(self) -> float:
        """The state part ``C x`` of a SISO output (add ``D u`` for the full output)."""
        return self._out(self._x, 0.0)[0] if self._unrolled else float(self.C[0] @ np.asarray(self._x))

    # ---- state ------------------------------------------------------------------------------------------------
    def get_state(self) -> tuple:
        """The whole internal state (tuple of floats; restoring it continues bit-identically)."""
        return self._x

    def set_state(self, x: Sequence[float]) -> None:
        """Restore a state from :meth:`get_state` (any sequence of ``n_states`` floats)."""
        x = tuple(float(v) for v in x)
        if len(x) != self.n_states:
            raise ValueError(f"LtiKernel: state must have {self.n_states} entries, got {len(x)}")
        self._x = x

    def reset(self) -> None:
        """Return to the zero state."""
        self._x = (0.0,) * self.n_states
