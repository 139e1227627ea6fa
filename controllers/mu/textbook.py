"""Skogestad & Postlethwaite's distillation column μ problem (Multivariable Feedback Control, 2nd ed., §8.12.4).

The textbook check of the toolchain. Plant G(s) = 1/(75s+1)·[[87.8, −86.4], [108.2, −109.6]]; input uncertainty
wI(s) = (s+0.2)/(0.5s+1) on each input (two 1×1 complex blocks); performance wP(s) = 0.5(10s+1)/(10s+1e-5) on
each output (one full 2×2 block). Book values: inverse-based controller μ_RP = 5.7726, μ_RS = 0.5242,
μ_NP = 0.500; D–K: first γ = 1.1798, final μ_RP = 0.9975 after 9 iterations (MATLAB).
"""
from __future__ import annotations

import numpy as np

from .lti import Lti, append, series, static, tf
from .structure import BlockStructure

G0 = np.array([[87.8, -86.4], [108.2, -109.6]])
BLOCKS = BlockStructure.complex([1, 1, 2])
OMEGA = np.logspace(-3, 3, 61)
RS_BLOCKS = BlockStructure.complex([1, 1])


def wI() -> Lti:
    return tf([1.0, 0.2], [0.5, 1.0])


def wP() -> Lti:
    return tf([5.0, 0.5], [10.0, 1e-5])


def plant() -> Lti:
    """G(s) with two states (one lag per input)."""
    lag = tf([1.0], [75.0, 1.0])
    return series(append(lag, lag), static(G0))


def generalized_plant() -> Lti:
    """Inputs [dI(2), w(2), u(2)]; outputs [wI·u (2), wP·(G(u+dI)+w) (2), y = −G(u+dI) − w (2)]."""
    G = plant()
    WI = append(wI(), wI())
    WP = append(wP(), wP())
    # Signals: v = [dI, w, u] (6). G input = u + dI. Outputs built from G's output and w.
    n_g, n_i, n_p = G.n, WI.n, WP.n
    n = n_g + n_i + n_p
    A = np.zeros((n, n))
    B = np.zeros((n, 6))
    C = np.zeros((6, n))
    D = np.zeros((6, 6))
    gi, ii, pi = slice(0, n_g), slice(n_g, n_g + n_i), slice(n_g + n_i, n)
    Sdi, Sw, Su = np.hstack([np.eye(2), np.zeros((2, 4))]), np.hstack([np.zeros((2, 2)), np.eye(2), np.zeros((2, 2))]), \
        np.hstack([np.zeros((2, 4)), np.eye(2)])
    # G: xg' = Ag xg + Bg (u + dI); yg = Cg xg + Dg (u + dI)
    A[gi, gi] = G.A
    B[gi] = G.B @ (Su + Sdi)
    yg_C = np.zeros((2, n))
    yg_C[:, gi] = G.C
    yg_D = G.D @ (Su + Sdi)
    # WI on u
    A[ii, ii] = WI.A
    B[ii] = WI.B @ Su
    C[0:2, ii] = WI.C
    D[0:2] = WI.D @ Su
    # WP on (yg + w)
    e_C, e_D = yg_C, yg_D + Sw
    A[pi] += WP.B @ e_C
    A[pi, pi] += WP.A
    B[pi] = WP.B @ e_D
    C[2:4] = WP.D @ e_C
    C[2:4, pi] += WP.C
    D[2:4] = WP.D @ e_D
    # y = −(yg + w)
    C[4:6] = -e_C
    D[4:6] = -e_D
    return Lti(A, B, C, D)


NMEAS = 2
NCON = 2


def inverse_based_controller() -> Lti:
    """K(s) = (0.7/s)·G(s)⁻¹ with s → s + 1e-5 in the integrator: 0.7(75s+1)/(s+1e-5)·G0⁻¹."""
    Gi = np.linalg.inv(G0)
    a = 1e-5
    # 0.7(75 s + 1)/(s + a) = 52.5 + 0.7(1 − 75a)/(s + a)
    return Lti(-a * np.eye(2), 0.7 * (1 - 75 * a) * Gi, np.eye(2), 52.5 * Gi)
