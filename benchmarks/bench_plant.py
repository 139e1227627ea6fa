"""Cost of the plant's hot paths: one nonlinear right-hand side and one operating-point solve.

Run: ``python benchmarks/bench_plant.py``. Targets (issue 2): <= 20 µs per right-hand side (it runs four times
per RK4 step inside the plant FMU), <= 50 ms per operating point. The numpy-array version of the same
right-hand side is timed beside it, as the ratio that justifies the scalar code.
"""
from __future__ import annotations

import timeit

import numpy as np

from plant import PlantModel, PlantParams, operating_point
from plant.operating_point import nominal_operating_point


def numpy_rhs(model: PlantModel):
    """The same right-hand side written over numpy arrays (the naive way), for comparison only."""
    p, c = model.p, model.c

    def f(x, u, Pm):
        x = np.asarray(x, float)
        u = np.asarray(u, float)
        rot = np.exp(-1j * (x[0] - np.pi / 2))
        V_E = 0.5 * x[4] * u[0] * np.exp(1j * u[1]) * rot
        V_B = 0.5 * x[4] * u[2] * np.exp(1j * u[3]) * rot
        Vb = model.Vb * rot
        W = Vb - p.s * V_B
        V_th = c.cE * V_E + c.cW * W + c.cb * Vb
        It = np.array([(x[2] - V_th.imag) / (p.xdp + c.X_sum), V_th.real / (p.xq + c.X_sum)])
        Vt = np.array([p.xq * It[1], x[2] - p.xdp * It[0]])
        V_Et = c.kt * (Vt[0] + 1j * Vt[1]) + c.kE * (c.eE * V_E + c.eW * W + c.eb * Vb)
        i_E = (V_Et - V_E) / (1j * p.x_E)
        i_B = (V_Et - W) / (1j * p.x_BB)
        P_dc = np.real(V_E * np.conj(i_E)) - p.s * np.real(V_B * np.conj(i_B))
        return np.array([p.omega0 * x[1], (Pm - Vt @ It) / p.M,
                         (x[3] - x[2] - (p.xd - p.xdp) * It[0]) / p.Tdo,
                         (-x[3] + p.KA * (model.Vref - np.hypot(*Vt))) / p.TA,
                         p.dc_scale * P_dc / (p.Cdc * x[4])])
    return f


def best_of(fn, number, repeat=5) -> float:
    return min(timeit.repeat(fn, number=number, repeat=repeat)) / number


def main() -> None:
    params = PlantParams()
    op = operating_point(params)
    model = PlantModel(params, op)
    x = (op.x0[0] + 0.01, 1e-3, op.x0[2], op.x0[3], op.x0[4])
    f_np = numpy_rhs(model)
    assert np.allclose(f_np(x, op.u0, op.Pm), model.derivatives(x, op.u0, op.Pm), rtol=1e-12, atol=1e-14)
    t_rhs = best_of(lambda: model.derivatives(x, op.u0, op.Pm), 20000)
    t_np = best_of(lambda: f_np(x, op.u0, op.Pm), 2000)

    def fresh_point():
        nominal_operating_point.cache_clear()
        operating_point(params, load="heavy")       # solves nominal first, then heavy: two solves
    t_op = best_of(fresh_point, 20) / 2
    print(f"nonlinear right-hand side (scalar floats): {t_rhs * 1e6:8.2f} us   target <= 20 us   "
          f"{'OK' if t_rhs <= 20e-6 else 'MISSED'}")
    print(f"same right-hand side over numpy arrays:    {t_np * 1e6:8.2f} us   ratio numpy/scalar {t_np / t_rhs:.1f}x")
    print(f"operating-point solve:                     {t_op * 1e3:8.3f} ms   target <= 50 ms   "
          f"{'OK' if t_op <= 50e-3 else 'MISSED'}")


if __name__ == "__main__":
    main()
