"""Model Exchange of the native FMUs, FMI 2.0 and FMI 3.0: FMPy's simulate_fmu(fmi_type="ModelExchange") with
CVode integrates the plant alone (Pm step, then a fault) and each controller alone (reference step), the FMU
announcing each step and fault instant as a time event, and the results equal independent references:

* the plant: plant/'s own right-hand side (plant.PlantModel.derivatives) integrated by SciPy's DOP853 at rtol
  1e-12, piece by piece between the events (nothing of the C code in it);
* a controller: the closed form of its step response, x(t) = int_0^(t-ts) exp(A s) ds B r, y = C x + D r, from the
  matrix exponential of [[A, B], [0, 0]] (t - ts) (SciPy's expm) and controllers/' matrices.

Tolerance from the solver's: FMPy gives CVode rtol and atol = rtol * nominal (nominals 1), so each step's local
error is below rtol (|x| + 1) per state. A BDF code's global error is not bounded by its local tolerance: measured
here (FMI 3.0 plant, 2 s) it is 33, 60, 79 and 94 rtol (1 + max|x|) for delta at rtol 1e-7 ... 1e-10 (the rotor
angle integrates dw's error; the other states stay below 23), and up to 51 for a controller's states. So a state
may differ by GLOBAL_FACTOR = 1000 rtol (1 + max|x|): an order of magnitude above what was measured, for other
platforms' libm and SUNDIALS builds, and still far below what a misplaced event does; the plant test checks that
(a fault lasting 11 ms instead of 10 is told apart). An output may differ by that times the sum of |C|
(controllers).
"""
from functools import lru_cache

import numpy as np
import pytest

from controllers.definitions import available_sets
from fmus.native.build import native_components
from fmus_for_tests.native import native_dir

RTOL = 1e-9
GLOBAL_FACTOR = 1000.0
VERSIONS = ("2.0", "3.0")
COMPONENTS = lru_cache(maxsize=None)(lambda: native_components(available_sets()))
CONTROLLERS = sorted(n for n in COMPONENTS() if n != "upfc_plant")
PLANT_EVENTS = {"pm_step_time": 0.5, "pm_step_size": 0.05, "fault_start": 1.0, "fault_duration": 0.01}
STATES = ("delta", "dw", "Eqp", "Efd", "Vdc")


def _me_run(fmi_version, name, stop, start_values, outputs):
    from fmpy import simulate_fmu

    return simulate_fmu(str(native_dir(fmi_version) / f"{name}.fmu"), fmi_type="ModelExchange", solver="CVode",
                        relative_tolerance=RTOL, stop_time=stop, output_interval=1e-2, start_values=start_values,
                        output=list(outputs))


@lru_cache(maxsize=None)
def _plant_solution(stop: float, fault_duration: float = PLANT_EVENTS["fault_duration"]):
    """plant/ from its nominal operating point, inputs held there, PLANT_EVENTS' Pm step and fault: SciPy DOP853
    (rtol 1e-12, atol 1e-14) between the event instants; returns (model, u, [(a, b, dense solution, faulted)])."""
    from scipy.integrate import solve_ivp

    from plant import PlantModel, PlantParams, operating_point
    from plant.stepper import Scenario

    pp = PlantParams()
    op = operating_point(pp, load="nominal")
    model, sc = PlantModel(pp, op), Scenario(**{**PLANT_EVENTS, "fault_duration": fault_duration})
    u = op.u0
    cuts = [0.0, *sc.events(), stop]
    x = np.array(op.x0, float)
    pieces = []
    for a, b in zip(cuts[:-1], cuts[1:]):
        mid = 0.5 * (a + b)
        Pm, faulted = sc.Pm(mid, op.Pm), sc.faulted(mid)
        sol = solve_ivp(lambda t, y: model.derivatives(tuple(y), u, Pm, faulted), (a, b), x, method="DOP853",
                        rtol=1e-12, atol=1e-14, dense_output=True)
        assert sol.success, sol.message
        pieces.append((a, b, sol.sol, faulted))
        x = sol.y[:, -1]
    return model, u, pieces


def plant_reference(times, fault_duration: float = PLANT_EVENTS["fault_duration"]):
    """(states, Pe2) of plant/ at ``times`` (s) (:func:`_plant_solution`)."""
    model, u, pieces = _plant_solution(float(times[-1]), fault_duration)
    states = np.empty((len(times), 5))
    pe2 = np.empty(len(times))
    for a, b, sol, faulted in pieces:
        for i in np.flatnonzero((times >= a) & (times <= b)):
            states[i] = sol(times[i])
            pe2[i] = model.outputs(tuple(states[i]), u, faulted).Pe2
    return states, pe2


@pytest.mark.parametrize("fmi_version", VERSIONS)
def test_plant_under_model_exchange_equals_the_plant_package(fmi_version):
    res = _me_run(fmi_version, "upfc_plant", 2.0, PLANT_EVENTS, STATES + ("Pe2",))
    t = res["time"]
    for instant in (0.5, 1.0, 1.01):     # each event instant is a row: CVode stopped there
        assert np.any(np.abs(t - instant) < 1e-12), instant
    ref, ref_pe2 = plant_reference(t)
    tol = GLOBAL_FACTOR * RTOL * (1.0 + np.max(np.abs(ref), axis=0))
    for k, name in enumerate(STATES):
        assert np.max(np.abs(res[name] - ref[:, k])) <= tol[k], name
    # the tolerance tells a 1 ms longer fault apart (the test can fail on a misplaced event)
    other, _ = plant_reference(t, PLANT_EVENTS["fault_duration"] + 1e-3)
    assert any(np.max(np.abs(res[name] - other[:, k])) > 10 * tol[k] for k, name in enumerate(STATES))
    # Pe2 jumps at the fault instants: compare away from them (the rows at an event are its left and right limits).
    # Its error follows the states' through its gradient (plant/linear.py's Pe2 row), twice that for the faulted
    # network's other partials and second-order terms
    from plant import PlantParams, operating_point
    from plant.linear import linearise

    gradient = np.abs(linearise(PlantParams(), operating_point(PlantParams(), load="nominal")).C[0])
    away = np.min(np.abs(t[:, None] - np.array([1.0, 1.01])[None, :]), axis=1) > 1e-9
    assert np.max(np.abs(res["Pe2"] - ref_pe2)[away]) <= 2.0 * gradient @ tol
    assert np.ptp(res["dw"]) > 1e-4        # the events did move the rotor


def controller_step_response(ctrl, times, ts: float, size: float):
    """(x, y) of K's closed form for r = size from ts on, u = 0: x(t) = int_0^(t-ts) exp(A s) ds B size."""
    from scipy.linalg import expm

    A, B, C, D = (np.atleast_2d(np.asarray(m, float)) for m in ctrl.matrices)
    n = A.shape[0]
    aug = np.zeros((n + 1, n + 1))
    aug[:n, :n], aug[:n, n:] = A, B
    x = np.zeros((len(times), n))
    for i, t in enumerate(times):
        if t >= ts:
            x[i] = expm(aug * (t - ts))[:n, n] * size
    r = np.where(times >= ts, size, 0.0)
    return x, x @ C.ravel() + D.ravel()[0] * r


@pytest.mark.parametrize("fmi_version", VERSIONS)
@pytest.mark.parametrize("name", CONTROLLERS)
def test_controller_under_model_exchange_equals_its_closed_form(fmi_version, name):
    comp = COMPONENTS()[name]
    ts, size = 0.2, 0.1
    n = comp.info.states
    res = _me_run(fmi_version, name, 3.0, {"ref_step_time": ts, "ref_step_size": size}, ("y", "r") + n)
    t = res["time"]
    x_ref, y_ref = controller_step_response(comp.controller, t, ts, size)
    assert np.array_equal(res["r"], np.where(t >= ts, size, 0.0))
    scale = 1.0 + np.max(np.abs(x_ref), initial=0.0)
    for k, state in enumerate(n):
        assert np.max(np.abs(res[state] - x_ref[:, k])) <= GLOBAL_FACTOR * RTOL * scale, state
    C = np.asarray(comp.controller.matrices[2], float)
    tol = GLOBAL_FACTOR * RTOL * scale * max(1.0, float(np.sum(np.abs(C))))
    assert np.max(np.abs(res["y"] - y_ref)) <= tol
    assert np.max(np.abs(y_ref)) > 1e-6      # the step did reach y
