"""Native FMUs equal their Python twins: the plant to 1e-10 of each signal's excursion (every loading, scenario and
assumption option), its operating point to 1e-12, every controller to the accuracy of the exact ZOH."""
import math

import numpy as np
import pytest

from controllers.definitions import available_sets
from fmus.native.build import native_components
from fmus_for_tests.native import (PLANT_OUTPUTS, augmented, expm_probe, native_dir, native_plant_run, open_native,
                                   python_plant_run, zoh_entry_error)

NATIVE = sorted(native_components(available_sets()))
CONTROLLERS = [n for n in NATIVE if n != "upfc_plant"]

#: Plant signals agree to this fraction of their excursion. Both kinds run the same RK4 with the same operations in
#: the same order; they differ only by the operating point (Newton in C, MINPACK hybr in Python, both converged to
#: ~1e-15) and libm rounding, which a stable trajectory of a few thousand steps does not amplify beyond ~1e-12
#: (measured 8e-13). 1e-10 is the issue's bound.
PLANT_EXCURSION_TOL = 1e-10
#: The operating point: both solvers stop at a residual near 1e-16; the Jacobian of the three conditions is well
#: conditioned at these loadings (the printed point's delta, Vb, deltaE move O(1) per unit residual), so the
#: solutions agree to ~1e-14. 1e-12 is the issue's bound.
OP_TOL = 1e-12


def _assert_close_to_excursion(native: dict, python: dict, names, tol: float):
    for k in names:
        a, b = np.asarray(native[k]), np.asarray(python[k])
        # a signal that does not move (Qe of the linear model, Pm without a step) is held to the operating point's
        # accuracy instead, relative to its size
        bound = max(tol * float(np.ptp(b)), OP_TOL * max(1.0, float(np.max(np.abs(b)))))
        assert np.max(np.abs(a - b)) <= bound, (k, float(np.max(np.abs(a - b))), float(np.ptp(b)))


def _simulate(path, ref_dir, name):
    from fmpy import simulate_fmu
    from fmpy.util import read_csv

    ref = read_csv(str(ref_dir / f"{name}_ref.csv"))
    inputs = read_csv(str(ref_dir / f"{name}_in.csv"))
    out = simulate_fmu(str(path), start_time=0.0, stop_time=3.0, output_interval=1e-3, input=inputs,
                       output=list(ref.dtype.names[1:]))
    return out, list(ref.dtype.names[1:])


def test_native_plant_equals_python_plant_fmu_on_cross_check_inputs(built_fmus):
    native, names = _simulate(native_dir() / "upfc_plant.fmu", built_fmus, "upfc_plant")
    python, _ = _simulate(built_fmus / "upfc_plant.fmu", built_fmus, "upfc_plant")
    assert len(native) == len(python) == 3001
    _assert_close_to_excursion(native, python, names, PLANT_EXCURSION_TOL)


PLANT_CASES = {
    "nominal-fault-and-pm-step": {"fault_start": 0.1005, "fault_duration": 0.0502, "pm_step_time": 0.0503,
                                  "pm_step_size": 0.05},
    "heavy": {"load": 1, "pm_step_time": 0.05, "pm_step_size": 0.02},
    "very-heavy": {"load": 2},
    "custom-loading": {"load": 3, "P": 1.0, "Q": 0.2, "Vt0": 1.0},
    "linear": {"linear": True, "pm_step_time": 0.0305, "pm_step_size": 0.05},
    "linear-heavy": {"linear": True, "load": 1},
    "bus-e-drop-rotor-sending": {"topology": "bus-e", "series": "drop", "angle_reference": "rotor",
                                 "pe2_location": "sending"},
    "single-line-fix-mE-60Hz": {"topology": "single", "off_nominal": "fix-mE", "load": 1, "f0": 60.0},
    "substeps": {"substeps": 3, "max_internal_step": 4e-4, "pm_step_time": 0.0517, "pm_step_size": 0.03},
    "machine-data": {"M": 7.0, "D": 0.5, "KA": 20.0, "TA": 0.02, "xd": 1.1, "Cdc": 2.0, "dc_scale": 1.0},
}


@pytest.mark.parametrize("case", list(PLANT_CASES))
def test_native_plant_equals_python_plant(case):
    params = PLANT_CASES[case]
    h = 2e-3 if case == "substeps" else 1e-3
    python = python_plant_run(params, 250, h)
    native = native_plant_run(params, 250, h)
    _assert_close_to_excursion(native, python, PLANT_OUTPUTS, PLANT_EXCURSION_TOL)


@pytest.mark.parametrize("load,custom", [(0, None), (1, None), (2, None), (3, (0.9, 0.25, 1.02)),
                                         (3, (0.8, 0.15, 1.032))])
def test_native_operating_point_equals_python(load, custom):
    from plant import PlantModel, PlantParams, operating_point

    params = {"load": load}
    if custom:
        params.update(P=custom[0], Q=custom[1], Vt0=custom[2])
        op = operating_point(PlantParams(), P=custom[0], Q=custom[1], Vt=custom[2])
    else:
        op = operating_point(PlantParams(), load=("nominal", "heavy", "very-heavy")[load])
    y = PlantModel(PlantParams(), op).outputs(op.x0, op.u0)
    inst = open_native("upfc_plant")
    try:
        inst.initialize(**params)
        got = dict(zip(("delta", "Eqp", "Efd", "Vdc", "Pe2", "Pe", "Qe", "Vt", "dw", "Pm"),
                       inst.get("delta", "Eqp", "Efd", "Vdc", "Pe2", "Pe", "Qe", "Vt", "dw", "Pm")))
    finally:
        inst.free()
    expected = {"delta": op.delta, "Eqp": op.Eqp, "Efd": op.Efd, "Vdc": op.Vdc, "Pe2": op.Pe2, "Pe": y.Pe,
                "Qe": y.Qe, "Vt": y.Vt, "dw": 0.0, "Pm": op.Pm}
    for k, v in expected.items():
        assert abs(got[k] - v) <= OP_TOL, (k, got[k], v)
    assert abs(got["Pe"] - op.loading.P) < 1e-12 and abs(got["Qe"] - op.loading.Q) < 1e-12


# ---- controllers -------------------------------------------------------------------------------------------

def _controller(name):
    from controllers.definitions import controller_set

    if name == "upfc_damping":
        return controller_set("pi")["damping"]
    set_name, slot = name.split("_")[1:]
    return controller_set(set_name)[slot]


def _native_controller_run(name, n, h, u_of_t, params):
    inst = open_native(name)
    try:
        inst.initialize(**params)
        y = np.empty(n)
        for i in range(n):
            inst.set(u=u_of_t(inst.time))
            inst.step(h)
            y[i] = inst.get("y")
        return y
    finally:
        inst.free()


def _python_controller_run(kernel, n, h, u_of_t, ts, size):
    """controller_slave.py's stepping over the kernel (r = size for t >= ts, exact split inside a step)."""
    tol = 1e-10
    ref = lambda t: size if t >= ts - tol else 0.0  # noqa: E731
    y, t = np.empty(n), 0.0
    for i in range(n):
        u = u_of_t(t)
        if size != 0.0 and t + tol < ts < t + h - tol:
            kernel.step(ref(t) - u, ts - t)
            kernel.step(ref(ts) - u, t + h - ts)
        else:
            kernel.step(ref(t) - u, h)
        t = t + h
        y[i] = kernel.output(ref(t) - u)
    return y


def _u(t):
    return 0.05 * math.sin(5.0 * t) + 0.01


@pytest.mark.parametrize("name", CONTROLLERS)
def test_native_controller_is_the_python_kernel_on_the_same_discretisation(name):
    """With the ZOH matrices of the C matrix exponential put into the Python kernel, the two step identically: same
    terms, same order, same rounding (the reference step split inside a step included)."""
    from controllers.lti_kernel import LtiKernel, _affine_function

    A, B, C, D = _controller(name).matrices
    n = A.shape[0]
    kernel = LtiKernel(A, B, C, D)
    h, ts = 1e-3, 0.1234
    t = 0.0
    while t + h < ts:  # the communication point before the reference step, accumulated as both runs do
        t = t + h
    for step in (h, ts - t, t + h - ts):  # the regular step and the two pieces of the split step
        phi = expm_probe(augmented(A, B, step))
        kernel._steppers[step] = _affine_function("step", phi[:n, :n], phi[:n, n], n)
    python = _python_controller_run(kernel, 300, h, _u, ts, 0.1)
    native = _native_controller_run(name, 300, h, _u, {"ref_step_time": ts, "ref_step_size": 0.1})
    assert np.array_equal(native, python), float(np.max(np.abs(native - python)))


@pytest.mark.parametrize("name", CONTROLLERS)
def test_native_controller_equals_python_controller_fmu(name, built_fmus):
    """On the cross-check inputs (3000 steps of 1 ms) the two kinds agree to the accuracy of their discretisations:
    each step's ZOH matrices carry an entrywise relative error eps (scipy's and the C's, measured against a 50-digit
    reference in this session); through a marginally stable Ad (an integrator) the state errors add up over the
    steps, so |y_native - y_python| <= N (eps_scipy + eps_C) max|y|, and never worse than 1e-12 relative when both are
    exact to rounding."""
    native, names = _simulate(native_dir() / f"{name}.fmu", built_fmus, name)
    python, _ = _simulate(built_fmus / f"{name}.fmu", built_fmus, name)
    eps = zoh_entry_error(_controller(name), 1e-3)
    for k in names:
        a, b = native[k], python[k]
        scale = max(float(np.max(np.abs(b))), 1e-300)
        tol = max(1e-12, 3000 * eps) * scale
        assert np.max(np.abs(a - b)) <= tol, (k, float(np.max(np.abs(a - b))) / scale, tol / scale)


@pytest.mark.parametrize("options", [{}, {"off_nominal": "fix-mE"}])
def test_native_operating_point_over_the_uncertainty_region_and_beyond(options):
    """The sweep's 10 x 10 grid of the uncertainty region (0.7 <= P <= 1.15, 0.1 <= Q <= 0.3) and loadings outside
    it that need the continuation from the nominal point: the same steady state as plant.operating_point (OP_TOL);
    where Python finds none (P = 2 with fix-Vb), the native FMU refuses the loading too."""
    from fmpy.fmi1 import FMICallException

    from plant import PlantParams, operating_point
    from plant.errors import UserInputError

    grid = [(float(P), float(Q), 1.032) for P in np.linspace(0.7, 1.15, 10) for Q in np.linspace(0.1, 0.3, 10)]
    beyond = [(1.3, 0.3, 1.032), (1.5, 0.5, 1.0), (0.3, 0.0, 1.05), (1.25, 0.1, 0.98), (2.0, 0.4, 1.032)]
    for P, Q, Vt in grid + beyond:
        try:
            op = operating_point(PlantParams(**options), P=P, Q=Q, Vt=Vt)
        except UserInputError:
            op = None
        inst = open_native("upfc_plant")
        try:
            if op is None:
                with pytest.raises(FMICallException):
                    inst.initialize(load=3, P=P, Q=Q, Vt0=Vt, **options)
                assert "steady state" in inst.errors()[-1]
                continue
            inst.initialize(load=3, P=P, Q=Q, Vt0=Vt, **options)
            got = inst.get("delta", "Pe2", "Eqp", "Efd")
        finally:
            inst.free()
        for a, b in zip(got, (op.delta, op.Pe2, op.Eqp, op.Efd)):
            assert abs(a - b) <= OP_TOL, (P, Q, Vt, a, b)
    if not options:  # with fix-Vb the last loading (P = 2) has no steady state: the refusal was exercised
        assert op is None
