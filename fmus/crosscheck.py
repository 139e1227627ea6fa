"""FMI cross-check data (fmi-cross-check layout) for every FMU, generated from the library, not from the FMU.

Beside ``<Model>.fmu`` the builder writes ``<Model>_in.csv`` (input signals), ``<Model>_ref.csv`` (reference
outputs) and ``<Model>_ref.opt`` (StartTime, StopTime, StepSize, RelTol). The reference is computed with the
same library objects the FMU wraps (the LTI kernel, the plant stepper), driven the way an FMI master such as
``fmpy.simulate_fmu`` drives a co-simulation FMU: inputs sampled at each communication point t_k (right limit
at a step) and held over [t_k, t_k+1]; outputs recorded at t_k+1 before the next inputs are set.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

START, STOP, STEP, REL_TOL = 0.0, 3.0, 1e-3, 1e-6
INPUT_STEP_TIME = 0.5

#: Input step of each kind of FMU's cross-check run: variable -> size (applied at INPUT_STEP_TIME).
CONTROLLER_INPUT_STEP = {"u": 0.05}
PLANT_INPUT_STEP = {"dmE": 0.0, "ddeltaE": -0.005, "dmB_kpe2": 0.01, "dmB_damping": 0.0, "ddeltaB": 0.0}
PLANT_OUTPUTS = ("Pe2", "Vdc", "dw", "delta", "Vt", "Pe", "dPe2", "dVdc", "Qe", "Eqp", "Efd", "Pm")


def _times() -> np.ndarray:
    n = int(round((STOP - START) / STEP))
    return START + np.arange(n + 1) * STEP


def _input_value(step: dict, name: str, t: float) -> float:
    return step.get(name, 0.0) if t >= INPUT_STEP_TIME else 0.0


def _structured(columns: dict) -> np.ndarray:
    names = list(columns)
    arr = np.zeros(len(next(iter(columns.values()))), dtype=[(n, np.float64) for n in names])
    for n in names:
        arr[n] = columns[n]
    return arr


def controller_reference(ctrl) -> tuple[np.ndarray, np.ndarray]:
    """(inputs, reference outputs) of a controller FMU with default parameters (r = 0) and a step in u."""
    from controllers.lti_kernel import LtiKernel

    k = LtiKernel(*ctrl.matrices)
    t = _times()
    y, e, r = np.empty(len(t)), np.empty(len(t)), np.zeros(len(t))
    u_held = _input_value(CONTROLLER_INPUT_STEP, "u", t[0])
    y[0], e[0] = k.output(-u_held), -u_held
    for i in range(len(t) - 1):
        u_held = _input_value(CONTROLLER_INPUT_STEP, "u", t[i])
        k.step(-u_held, STEP)
        y[i + 1], e[i + 1] = k.output(-u_held), -u_held
    inputs = _structured({"time": [START, INPUT_STEP_TIME, INPUT_STEP_TIME, STOP],
                          "u": [0.0, 0.0, CONTROLLER_INPUT_STEP["u"], CONTROLLER_INPUT_STEP["u"]]})
    return inputs, _structured({"time": t, "y": y, "r": r, "e": e})


def plant_reference() -> tuple[np.ndarray, np.ndarray]:
    """(inputs, reference outputs) of the plant FMU with default parameters and steps in dmB_kpe2, ddeltaE."""
    import math

    from plant import PlantModel, PlantParams, operating_point
    from plant.stepper import PlantStepper, Scenario

    params = PlantParams()
    op = operating_point(params, load="nominal")
    model = PlantModel(params, op)
    scenario = Scenario(1.0, 0.0, 1.0, 0.0)
    stepper = PlantStepper(model, scenario, substeps=1, t0=START)
    mE0, dE0, mB0, dB0 = op.u0

    def u_at(t):
        return (mE0, dE0 + _input_value(PLANT_INPUT_STEP, "ddeltaE", t),
                mB0 + _input_value(PLANT_INPUT_STEP, "dmB_kpe2", t), dB0)

    t = _times()
    rows = {name: np.empty(len(t)) for name in PLANT_OUTPUTS}

    def record(i, u):
        o = model.outputs(stepper.x, u, False)
        x = stepper.x
        vals = {"Pe2": o.Pe2, "Vdc": x[4], "dw": x[1], "delta": x[0], "Vt": o.Vt, "Pe": o.Pe,
                "dPe2": o.Pe2 - op.Pe2, "dVdc": x[4] - op.Vdc, "Qe": o.Qe, "Eqp": x[2], "Efd": x[3], "Pm": op.Pm}
        for name in PLANT_OUTPUTS:
            rows[name][i] = vals[name]

    record(0, u_at(t[0]))
    for i in range(len(t) - 1):
        u = u_at(t[i])
        stepper.t = t[i]
        stepper.substeps = max(1, math.ceil(STEP / 1e-3 - 1e-9))
        stepper.advance(STEP, u)
        record(i + 1, u)
    inputs = _structured({
        "time": [START, INPUT_STEP_TIME, INPUT_STEP_TIME, STOP],
        **{name: [0.0, 0.0, size, size] for name, size in PLANT_INPUT_STEP.items()},
    })
    return inputs, _structured({"time": t, **rows})


def write_cross_check(out_dir: Path, name: str, inputs: np.ndarray, reference: np.ndarray) -> list[Path]:
    """Write ``<name>_in.csv``, ``<name>_ref.csv``, ``<name>_ref.opt`` into ``out_dir``, each under a temporary
    name renamed into place when complete (a failed write leaves the old file as it was)."""
    from fmpy.util import write_csv

    from cosim.master.outputs import atomic_file, write_text

    out_dir = Path(out_dir)
    paths = [out_dir / f"{name}_in.csv", out_dir / f"{name}_ref.csv", out_dir / f"{name}_ref.opt"]
    for path, data in zip(paths, (inputs, reference)):
        with atomic_file(path) as tmp:
            write_csv(tmp, data)
    write_text(paths[2], f"StartTime,{START!r}\nStopTime,{STOP!r}\nStepSize,{STEP!r}\nRelTol,{REL_TOL!r}\n")
    return paths


def reference_for(component) -> tuple[np.ndarray, np.ndarray]:
    if component.kind == "plant":
        return plant_reference()
    return controller_reference(component.controller)
