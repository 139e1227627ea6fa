"""The library calls that run inside the guard's worker process (see :mod:`controllers.mu.guard`).

Each takes and returns plain numpy arrays / floats only.
"""
from __future__ import annotations

import numpy as np


def sb10ad(A, B, C, D, ncon, nmeas, gamma, gtol=1e-4, job=1):
    """H∞ controller with slycot's γ iteration; returns (gamma, Ak, Bk, Ck, Dk, rcond)."""
    import slycot

    n, m, p = A.shape[0], B.shape[1], C.shape[0]
    out = slycot.sb10ad(n, m, p, ncon, nmeas, gamma, A, B, C, D, job=job, gtol=gtol)
    gam, Ak, Bk, Ck, Dk = out[:5]
    return float(gam), Ak, Bk, Ck, Dk, np.asarray(out[-1])


def sb10fd(A, B, C, D, ncon, nmeas, gamma):
    """H∞ (sub)optimal controller for one γ; returns (Ak, Bk, Ck, Dk, rcond)."""
    import slycot

    n, m, p = A.shape[0], B.shape[1], C.shape[0]
    Ak, Bk, Ck, Dk, rcond = slycot.sb10fd(n, m, p, ncon, nmeas, gamma, A, B, C, D)
    return Ak, Bk, Ck, Dk, np.asarray(rcond)


def ab13dd(A, B, C, D, tol=1e-10):
    """L∞ norm and the frequency of its peak (rad/s)."""
    import slycot

    n, m, p = A.shape[0], B.shape[1], C.shape[0]
    gpeak, fpeak = slycot.ab13dd("C", "I", "N", "D", n, m, p, A, np.eye(n), B, C, D, tol)
    return float(gpeak), float(fpeak)


def sleep(seconds):
    """Test helper: a call that overruns any short limit."""
    import time

    time.sleep(seconds)
    return seconds


def ab13md_grid(F, nblock, itype):
    """μ upper bound of each matrix in a stack (nw, n, n); returns (bounds (nw,), d (nw, n)).

    The previous frequency's solution warm-starts the next.
    """
    import slycot

    nb = np.asarray(nblock, dtype=np.int64)
    it = np.asarray(itype, dtype=np.int64)
    mu = np.empty(F.shape[0])
    d = np.empty(F.shape[:2])
    x = None
    for i in range(F.shape[0]):
        Z = np.asarray(F[i], dtype=complex)
        try:
            bound, di, _, x = slycot.ab13md(Z, nb, it, x)
        except Exception:
            bound, di, _, x = slycot.ab13md(Z, nb, it)
        mu[i], d[i] = bound, di
    return mu, d
