"""Helpers for the native-FMU tests: the native FMUs built once per test process, FMPy instances of them, and the
Python plant driven the way the plant FMU drives it (the reference the native plant is compared with)."""
from __future__ import annotations

import atexit
import math
import os
import shutil
import tempfile
from functools import lru_cache
from pathlib import Path

import numpy as np


@lru_cache(maxsize=None)
def native_dir(fmi_version: str = "2.0") -> Path:
    """Folder with the native FMUs of every available set: FMI 2.0 (``UPFC_NATIVE_FMU_DIR`` to reuse a fixed
    folder) or, ``fmi_version="3.0"``, their FMI 3.0 twins (the native-fmi3 kind; no cross-check data: the FMI 2.0
    folder's serves both)."""
    from controllers.definitions import available_sets
    from fmus.native.build import build_native_fmus

    fixed = os.environ.get("UPFC_NATIVE_FMU_DIR") if fmi_version == "2.0" else None
    out = Path(fixed) if fixed else Path(tempfile.mkdtemp(prefix=f"native_fmus_{fmi_version}_"))
    if not fixed:
        atexit.register(shutil.rmtree, out, True)
    build_native_fmus(out, sets=available_sets(), fmi_version=fmi_version, cross_check=fmi_version == "2.0")
    return out


@lru_cache(maxsize=None)
def extracted(name: str, fmi_version: str = "2.0"):
    """(model description, unzip folder) of the native FMU ``name``."""
    from fmpy import extract, read_model_description

    path = native_dir(fmi_version) / f"{name}.fmu"
    unzip = extract(str(path))
    atexit.register(shutil.rmtree, unzip, True)
    return read_model_description(str(path)), unzip


def open_native(name: str, instance: str | None = None):
    """An FMPy instance (tests/conftest.py's FmuInstance: name-based access, captured log) of a native FMU."""
    from conftest import FmuInstance

    md, unzip = extracted(name)
    return FmuInstance(md, unzip, instance or name)


def _fmu_instance_class():
    from conftest import FmuInstance

    return FmuInstance


class Fmu3Instance(_fmu_instance_class()):
    """One FMI 3.0 co-simulation instance of a native-fmi3 FMU (FMPy's FMU3Slave) with name-based access and
    captured log messages: tests/conftest.py's FmuInstance over FMI 3.0."""

    SETTERS = {"Float64": "setFloat64", "Int32": "setInt32", "Boolean": "setBoolean", "String": "setString"}
    GETTERS = {"Float64": "getFloat64", "Int32": "getInt32", "Boolean": "getBoolean"}

    def __init__(self, name: str, instance: str | None = None):  # noqa: D107 - FMI 3.0's instantiation
        from fmpy.fmi3 import FMU3Slave

        self.md, unzip = extracted(name, "3.0")
        self.vars = {v.name: v for v in self.md.modelVariables}
        self.messages: list[tuple[int, str]] = []

        def log(env, status, category, message):
            self.messages.append((status, message.decode(errors="replace") if message else ""))

        self.fmu = FMU3Slave(guid=self.md.guid, unzipDirectory=unzip,
                             modelIdentifier=self.md.coSimulation.modelIdentifier, instanceName=instance or name)
        self.fmu.instantiate(loggingOn=True, logMessage=log)
        self.time = 0.0
        self._freed = False

    def initialize(self, start_time=0.0, **parameters):
        self.set(**parameters)
        self.fmu.enterInitializationMode(startTime=start_time)
        self.fmu.exitInitializationMode()
        self.time = start_time

    def step(self, h):
        """One fmi3DoStep from the current time; returns (eventHandlingNeeded, terminateSimulation, earlyReturn,
        lastSuccessfulTime)."""
        flags = self.fmu.doStep(currentCommunicationPoint=self.time, communicationStepSize=h)
        self.time += h
        return flags


def plant_inputs(t: float) -> dict:
    """Time-varying deviation inputs (pu, rad) for the plant comparisons."""
    return {"dmE": 0.002 * math.sin(3.0 * t), "ddeltaE": -0.005 * math.tanh(5.0 * t),
            "dmB_kpe2": 0.01 * math.sin(7.0 * t), "dmB_damping": 0.002 * math.cos(11.0 * t),
            "ddeltaB": 0.001 * math.sin(2.0 * t)}


PLANT_OUTPUTS = ("Pe2", "Vdc", "dw", "delta", "Vt", "Pe", "dPe2", "dVdc", "Qe", "Eqp", "Efd", "Pm")
_EVENT_TOLERANCE = 1e-10


def python_plant_run(params: dict, n: int, h: float) -> dict[str, np.ndarray]:
    """The Python plant (plant/) driven exactly as fmus/runtime/plant_slave.py drives it: ``n`` steps of ``h``
    with :func:`plant_inputs` sampled at each communication point; outputs after each step."""
    import dataclasses

    from plant import LinearPlantModel, PlantModel, PlantParams, operating_point
    from plant.stepper import PlantStepper, Scenario

    names = {f.name for f in dataclasses.fields(PlantParams)}
    pp = PlantParams(**{k: v for k, v in params.items() if k in names})
    load = params.get("load", 0)
    op = (operating_point(pp, load=("nominal", "heavy", "very-heavy")[load]) if load < 3 else
          operating_point(pp, P=params["P"], Q=params["Q"], Vt=params["Vt0"]))
    sc = Scenario(params.get("pm_step_time", 1.0), params.get("pm_step_size", 0.0), params.get("fault_start", 1.0),
                  params.get("fault_duration", 0.0))
    model = LinearPlantModel(pp, op) if params.get("linear") else PlantModel(pp, op)
    substeps, max_step = params.get("substeps", 1), params.get("max_internal_step", 1e-3)
    st = PlantStepper(model, sc, substeps=substeps, t0=0.0)
    rows = {k: np.empty(n) for k in PLANT_OUTPUTS}
    t = 0.0
    for i in range(n):
        d = plant_inputs(t)
        u = (op.mE + d["dmE"], op.deltaE + d["ddeltaE"], op.mB + d["dmB_kpe2"] + d["dmB_damping"],
             op.deltaB + d["ddeltaB"])
        st.t = t
        st.substeps = max(substeps, math.ceil(h / max_step - 1e-9))
        x = st.advance(h, u)
        t = t + h
        o = model.outputs(x, u, sc.faulted(t + _EVENT_TOLERANCE))
        vals = {"Pe2": o.Pe2, "Vdc": x[4], "dw": x[1], "delta": x[0], "Vt": o.Vt, "Pe": o.Pe, "dPe2": o.Pe2 - op.Pe2,
                "dVdc": x[4] - op.Vdc, "Qe": o.Qe, "Eqp": x[2], "Efd": x[3], "Pm": sc.Pm(t + _EVENT_TOLERANCE, op.Pm)}
        for k in PLANT_OUTPUTS:
            rows[k][i] = vals[k]
    return rows


def native_plant_run(params: dict, n: int, h: float) -> dict[str, np.ndarray]:
    """The native plant FMU through FMPy, driven as :func:`python_plant_run` drives the Python plant."""
    inst = open_native("upfc_plant")
    try:
        inst.initialize(**params)
        rows = {k: np.empty(n) for k in PLANT_OUTPUTS}
        for i in range(n):
            inst.set(**plant_inputs(inst.time))
            inst.step(h)
            for k, v in zip(PLANT_OUTPUTS, inst.get(*PLANT_OUTPUTS)):
                rows[k][i] = v
        return rows
    finally:
        inst.free()


PROBE_SOURCE = Path(__file__).resolve().parent.parent / "native_host" / "expm_probe.c"


@lru_cache(maxsize=None)
def _probe_library():
    """The native FMUs' matrix exponential (fmus/native/src/expm.c) compiled into a probe library."""
    import ctypes
    import subprocess

    from fmus.native.compiler import host_compiler
    from fmus.native.generate import SRC

    cc = host_compiler()
    if cc is None:
        return None
    out = Path(tempfile.mkdtemp(prefix="expm_probe_"))
    atexit.register(shutil.rmtree, out, True)
    lib = out / f"expm_probe{cc.suffix}"
    subprocess.run([*cc.command, "-std=c99", "-O2", "-fPIC", "-shared", f"-I{SRC}", str(PROBE_SOURCE), "-o",
                    str(lib), "-lm"], check=True, capture_output=True)
    return ctypes.CDLL(str(lib))


def expm_probe(M: np.ndarray) -> np.ndarray:
    """exp(M) computed by the native FMUs' C code."""
    import ctypes

    lib = _probe_library()
    a = np.ascontiguousarray(M, dtype=float)
    out = np.zeros_like(a)
    ok = lib.upfc_probe_expm(a.ctypes.data_as(ctypes.c_void_p), ctypes.c_int(a.shape[0]),
                             out.ctypes.data_as(ctypes.c_void_p))
    assert ok == 1
    return out


def decimal_expm(M: np.ndarray, digits: int = 50) -> np.ndarray:
    """exp(M) to ``digits`` decimal digits (scaling to norm <= 1/4, 60 Taylor terms, squaring): an independent
    reference for both matrix exponentials, in Python's decimal arithmetic."""
    from decimal import Decimal, localcontext

    n = M.shape[0]
    with localcontext() as ctx:
        ctx.prec = digits
        A = [[Decimal(float(v)) for v in row] for row in M]
        norm = max((sum(abs(A[i][j]) for i in range(n)) for j in range(n)), default=Decimal(0))
        s = 0
        while norm > Decimal("0.25"):
            norm /= 2
            s += 1
        A = [[v / (Decimal(2) ** s) for v in row] for row in A]
        E = [[Decimal(int(i == j)) for j in range(n)] for i in range(n)]
        T = [row[:] for row in E]
        for k in range(1, 60):
            T = [[sum(T[i][m] * A[m][j] for m in range(n)) / k for j in range(n)] for i in range(n)]
            E = [[E[i][j] + T[i][j] for j in range(n)] for i in range(n)]
        for _ in range(s):
            E = [[sum(E[i][m] * E[m][j] for m in range(n)) for j in range(n)] for i in range(n)]
        return np.array([[float(v) for v in row] for row in E])


def augmented(A, B, h: float) -> np.ndarray:
    """[[A h, B h], [0, 0]]: its exponential holds the ZOH discretisation (Ad, Bd) of a step h."""
    n = A.shape[0]
    aug = np.zeros((n + 1, n + 1))
    aug[:n, :n], aug[:n, n:] = A * h, B * h
    return aug


def zoh_entry_error(ctrl, h: float) -> float:
    """Largest entrywise relative error of scipy's plus the C's ZOH matrices for a step h, against the decimal
    reference (the entries that matter: non-zero ones)."""
    from scipy.linalg import expm

    A, B, _, _ = ctrl.matrices
    aug = augmented(A, B, h)
    ref = decimal_expm(aug)
    nz = np.abs(ref) > 1e-200
    err = 0.0
    for got in (expm(aug), expm_probe(aug)):
        err += float(np.max(np.abs(got - ref)[nz] / np.abs(ref[nz]), initial=0.0))
    return err
