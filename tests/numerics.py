"""Error estimates the tests derive their tolerances from (float64 rounding, unit roundoff u = eps / 2)."""
from __future__ import annotations

import numpy as np

EPS = float(np.finfo(float).eps)  # 2.2e-16, the spacing of doubles at 1


def response_with_bound(system, w: float) -> tuple[complex, float]:
    """G(jw) = C (jwI - A)^-1 B + D of a SISO state space by one LU solve, with a bound on its rounding error.

    Bound: LU with partial pivoting is componentwise backward stable, |dM| <= ~n u |M| (growth ~1 for these small
    matrices), so |dx| <= n eps |M^-1| |M| |x| to first order; the realisation's own rounded entries
    (|dA| <= eps |A| <= eps |M| componentwise) add as much again; the product C x adds n eps |C| |x|. Hence
    |dG| <= 2 n eps |C| |M^-1| |M| |x| + eps |D| (Skeel's componentwise condition number, not the normwise
    cond(M), which overstates the error by 1e3-1e5 for Kpe2's integrator and 1e4 rad/s pole).
    """
    A, B, C, D = (np.asarray(m, float) for m in (system.A, system.B, system.C, system.D))
    n = A.shape[0]
    M = 1j * w * np.eye(n) - A
    x = np.linalg.solve(M, B[:, 0])
    g = complex(C[0] @ x + D[0, 0])
    skeel = np.abs(C[0]) @ (np.abs(np.linalg.inv(M)) @ (np.abs(M) @ np.abs(x)))
    return g, float(2 * n * EPS * skeel + EPS * abs(D[0, 0]))


def factored_bound(value: complex, operations: int) -> float:
    """Rounding bound of a product/quotient of ``operations`` exactly-formed factors (s + a with s = jw is exact
    in each part up to one rounding): each complex multiply or divide adds at most ~4 eps relative error."""
    return 4 * operations * EPS * abs(value)
