"""plant/newton.py, the NumPy-only solver of the operating point, against SciPy's MINPACK hybrid method (an
independent implementation) on the plant's own equations, and on a closed form."""
import math

import numpy as np
import pytest
from scipy.optimize import root

from plant import PlantParams, operating_point
from plant import newton
from plant.operating_point import (NetworkCoefficients, converter_power, solve_network, source_phasors,
                                   stator_quantities)


def test_newton_finds_a_closed_form_root_to_rounding():
    # x² = 2, y = x·z, z = e^-x has the root x = √2; quadratic convergence ends at a few ulps of the unknowns
    def f(v):
        x, y, z = v
        return [x * x - 2.0, y - x * z, z - math.exp(-x)]

    z = newton.solve(f, [1.0, 0.0, 0.0])
    exact = [math.sqrt(2), math.sqrt(2) * math.exp(-math.sqrt(2)), math.exp(-math.sqrt(2))]
    assert np.allclose(z, exact, rtol=8 * np.finfo(float).eps, atol=0)


@pytest.mark.parametrize("P,Q,Vt", [(1.0, 0.2, None), (0.7, 0.1, 1.0), (1.15, 0.3, 1.05), (0.9, 0.0, 1.032),
                                    (1.4, 0.1, 1.0)])
def test_operating_point_equals_scipy_hybr(P, Q, Vt):
    """Both solve the same 3 equations to xtol 1e-13; the unknowns are O(1) and the Jacobian's condition number
    is below 1e2 here, so the two roots agree to ~1e-13 · cond ≈ 1e-11."""
    p = PlantParams()
    op = operating_point(p, P=P, Q=Q, Vt=Vt) if Vt else operating_point(p, load="nominal")
    nominal = operating_point(p, load="nominal")
    unknowns = ("delta", "mE", "deltaE") if Vt else ("delta", "Vb", "deltaE")
    fixed = ({"Vb": nominal.Vb, "mB": nominal.mB, "deltaB": nominal.deltaB} if Vt else
             {"mE": p.mE0, "mB": p.mB0, "deltaB": math.radians(p.deltaB0_deg)})
    Vt_dq, It_dq = stator_quantities(p, op.loading)
    Eqp = Vt_dq.imag + p.xdp * It_dq.real
    c = NetworkCoefficients(p)
    target = Vt_dq - 1j * c.X_sum * It_dq

    def residual(z):
        v = dict(fixed, **dict(zip(unknowns, z)))
        src = source_phasors(p, v["Vb"], v["delta"], p.Vdc0, v["mE"], v["deltaE"], v["mB"], v["deltaB"])
        err = c.cE * src.V_E + c.cW * (src.Vb - p.s * src.V_B) + c.cb * src.Vb - target
        return [err.real, err.imag, converter_power(p, src, solve_network(p, c, Eqp, *src))]

    guess = [nominal.delta, nominal.mE if Vt else nominal.Vb, nominal.deltaE]
    ref = root(residual, guess, method="hybr", options={"xtol": 1e-13}).x
    got = [op.delta, op.mE if Vt else op.Vb, op.deltaE]
    ref[2] = math.remainder(ref[2], 2 * math.pi)  # the operating point reports δE in (-π, π]
    assert np.allclose(got, ref, rtol=0, atol=1e-11)
