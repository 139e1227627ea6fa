"""A SISO state-space realisation as four float arrays, without python-control.

The controllers every command runs (the run, report, sweep and build paths) need only their matrices; importing
python-control for them costs about 2 s per process (it imports scipy.signal). :class:`Realisation` holds
``x' = A x + B e, y = C x + D e`` and does the two operations the controller definitions need (series connection,
sign change) with the same state order python-control's ``series`` gives, so the matrices are the ones it would
produce; :meth:`Realisation.to_control` gives the python-control object for the analysis tools.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True, eq=False)
class Realisation:
    """``x' = A x + B e``, ``y = C x + D e``: A (n x n), B (n x 1), C (1 x n), D (1 x 1), float arrays."""

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray

    @classmethod
    def of(cls, A, B, C, D) -> "Realisation":
        """From anything array-like (a state space with no states has A of shape (0, 0))."""
        D = np.asarray(D, float).reshape(1, 1)
        A = np.asarray(A, float)
        n = A.shape[0] if A.size else 0
        return cls(A.reshape(n, n), np.asarray(B, float).reshape(n, 1), np.asarray(C, float).reshape(1, n), D)

    @property
    def nstates(self) -> int:
        return self.A.shape[0]

    def __neg__(self) -> "Realisation":
        """The map -K: the output's sign changed (C and D negated, the state kept)."""
        return Realisation(self.A, self.B, -self.C, -self.D)

    def then(self, second: "Realisation") -> "Realisation":
        """``second`` fed by this one's output: y = second(self(e)); this one's states first (python-control's
        ``series(self, second)``)."""
        n1, n2 = self.nstates, second.nstates
        A = np.block([[self.A, np.zeros((n1, n2))], [second.B @ self.C, second.A]])
        B = np.vstack([self.B, second.B @ self.D])
        C = np.hstack([second.D @ self.C, second.C])
        return Realisation(A, B, C, second.D @ self.D)

    def to_control(self):
        """The same map as a ``control.StateSpace`` (imports python-control)."""
        import control

        return control.ss(self.A, self.B, self.C, self.D)


__all__ = ["Realisation"]
