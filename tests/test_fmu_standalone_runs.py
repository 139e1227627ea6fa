"""Each FMU alone: controllers equal the stepping kernel to 1e-12, the plant equals solve_ivp to 1e-6."""
import numpy as np
import pytest
from fmpy import simulate_fmu
from scipy.integrate import solve_ivp

from controllers.definitions import controller_set
from controllers.lti_kernel import LtiKernel, zoh_discretise

CONTROLLERS = [("published", "kpe2"), ("published", "kvdc"), ("pi", "kpe2"), ("pi", "kvdc"), ("pi", "damping")]


def _fmu(set_name, slot):
    return "upfc_damping" if slot == "damping" else f"upfc_{set_name}_{slot}"


def _assert_close(y, y_ref, tol):
    scale = max(1.0, float(np.max(np.abs(y_ref))))
    assert float(np.max(np.abs(np.asarray(y) - y_ref))) <= tol * scale


@pytest.mark.parametrize("set_name,slot", CONTROLLERS)
def test_controller_fmu_step_input_equals_kernel(built_fmus, set_name, slot):
    h, size, t_step = 1e-3, 0.02, 0.25
    inputs = np.array([(0.0, 0.0), (t_step, 0.0), (t_step, size), (2.0, size)], dtype=[("time", float), ("u", float)])
    res = simulate_fmu(str(built_fmus / f"{_fmu(set_name, slot)}.fmu"), stop_time=2.0, output_interval=h,
                       input=inputs, output=["y"])
    k = LtiKernel(*controller_set(set_name)[slot].matrices)
    y_ref = [k.output(0.0)]
    for t in res["time"][:-1]:
        e = -(size if t >= t_step - 1e-12 else 0.0)  # r = 0; u held over the step, read back before the next
        k.step(e, h)
        y_ref.append(k.output(e))
    assert len(res) == 2001
    _assert_close(res["y"], np.array(y_ref), 1e-12)


@pytest.mark.parametrize("set_name,slot", [("published", "kpe2"), ("pi", "kpe2")])
def test_reference_step_inside_a_step_is_split_exactly(built_fmus, set_name, slot):
    """ref_step_time between communication points: the FMU integrates each part exactly (closed form here)."""
    h, ts, size = 1e-2, 0.1234, 0.1
    res = simulate_fmu(str(built_fmus / f"{_fmu(set_name, slot)}.fmu"), stop_time=0.5, output_interval=h,
                       start_values={"ref_step_time": ts, "ref_step_size": size}, output=["y", "r"])
    A, B, C, D = controller_set(set_name)[slot].matrices
    x = np.zeros(A.shape[0])
    y_ref = []
    for t in res["time"]:
        r = size if t >= ts else 0.0
        y_ref.append((C @ x + D[:, 0] * r).item())
        if t < ts < t + h:  # the step interval that contains ts: two exact pieces
            Ad1, Bd1 = zoh_discretise(A, B, ts - t)
            Ad2, Bd2 = zoh_discretise(A, B, t + h - ts)
            x = Ad2 @ (Ad1 @ x) + Bd2[:, 0] * size
        else:
            Ad, Bd = zoh_discretise(A, B, h)
            x = Ad @ x + Bd[:, 0] * r
    _assert_close(res["y"], np.array(y_ref), 1e-12)
    assert res["r"][0] == 0.0 and res["r"][-1] == size


def _plant_reference(params, op, t_eval, Pm_step_time, Pm_step, u):
    from plant import PlantModel

    model = PlantModel(params, op)

    def rhs(t, x):
        Pm = op.Pm + (Pm_step if t >= Pm_step_time else 0.0)
        return model.derivatives(tuple(x), u, Pm, False)

    x0 = np.array(op.x0)
    before, after = t_eval[t_eval < Pm_step_time], t_eval[t_eval >= Pm_step_time]
    s1 = solve_ivp(rhs, (0.0, Pm_step_time), x0, method="DOP853", rtol=1e-12, atol=1e-14, dense_output=True)
    s2 = solve_ivp(rhs, (Pm_step_time, t_eval[-1]), s1.y[:, -1], method="DOP853", rtol=1e-12, atol=1e-14,
                   dense_output=True)
    X = np.hstack([s1.sol(before), s2.sol(after)])
    outs = [model.outputs(tuple(X[:, i]), u, False) for i in range(X.shape[1])]
    return X, outs


def test_plant_fmu_pm_step_equals_solve_ivp(built_fmus):
    from plant import PlantParams, operating_point

    h, t_step, step = 1e-3, 0.5, 0.05
    held = {"dmE": 0.002, "ddeltaE": -0.003, "dmB_kpe2": 0.004, "dmB_damping": -0.001, "ddeltaB": 0.002}
    inputs = np.array([(0.0, *held.values()), (3.0, *held.values())],
                      dtype=[("time", float)] + [(n, float) for n in held])
    res = simulate_fmu(str(built_fmus / "upfc_plant.fmu"), stop_time=3.0, output_interval=h, input=inputs,
                       start_values={"pm_step_time": t_step, "pm_step_size": step},
                       output=["delta", "dw", "Eqp", "Efd", "Vdc", "Pe2", "Pe", "Vt"])
    params = PlantParams()
    op = operating_point(params, load="nominal")
    mE, dE, mB, dB = op.u0
    u = (mE + held["dmE"], dE + held["ddeltaE"], mB + held["dmB_kpe2"] + held["dmB_damping"], dB + held["ddeltaB"])
    X, outs = _plant_reference(params, op, res["time"], t_step, step, u)
    for i, name in enumerate(("delta", "dw", "Eqp", "Efd", "Vdc")):
        ref = X[i]
        dev = ref - op.x0[i]
        # relative to the signal's own excursion, not to its (large) absolute level
        err = np.max(np.abs(res[name] - ref)) / np.max(np.abs(dev))
        # the FMU's RK4 at 1 ms against DOP853 at rtol 1e-12: ~3e-8 of the excursion (test_plant's estimate)
        assert err <= 1e-6, (name, err)
    for name in ("Pe2", "Pe", "Vt"):
        ref = np.array([getattr(o, name) for o in outs])
        err = np.max(np.abs(res[name] - ref)) / np.max(np.abs(ref - ref[0]))
        assert err <= 1e-6, (name, err)  # as above
    assert np.max(np.abs(res["dw"])) > 1e-4  # the step really moved the machine


def test_plant_fmu_linear_mode_and_custom_loading(built_fmus):
    from plant import LinearPlantModel, PlantParams, operating_point

    h = 1e-3
    res = simulate_fmu(str(built_fmus / "upfc_plant.fmu"), stop_time=1.0, output_interval=h,
                       start_values={"linear": True, "load": 3, "P": 1.0, "Q": 0.2, "Vt0": 1.032,
                                     "pm_step_time": 0.1, "pm_step_size": 0.01},
                       output=["dw", "Pe2"])
    params = PlantParams()
    op = operating_point(params, P=1.0, Q=0.2, Vt=1.032)
    lin = LinearPlantModel(params, op)
    sol = solve_ivp(lambda t, x: lin.derivatives(tuple(x), op.u0, op.Pm + (0.01 if t >= 0.1 else 0.0)),
                    (0.1, 1.0), np.array(op.x0), method="DOP853", rtol=1e-12, atol=1e-14,
                    t_eval=res["time"][res["time"] >= 0.1])
    dw = res["dw"][res["time"] >= 0.1]
    assert np.max(np.abs(dw - sol.y[1])) <= 1e-6 * np.max(np.abs(sol.y[1]))  # RK4 at 1 ms vs DOP853: ~3e-8


def test_plant_fmu_terminal_fault_runs_and_recovers(built_fmus):
    res = simulate_fmu(str(built_fmus / "upfc_plant.fmu"), stop_time=2.0, output_interval=1e-3,
                       start_values={"fault_start": 0.5, "fault_duration": 0.015}, output=["Vt", "Pe", "dw"])
    during = (res["time"] > 0.5) & (res["time"] < 0.515)
    assert np.all(res["Vt"][during] == 0.0) and np.all(res["Pe"][during] == 0.0)
    assert abs(res["Vt"][-1] - 1.032) < 0.05 and np.all(np.isfinite(res["dw"]))
