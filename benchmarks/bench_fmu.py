"""Per-step cost of each FMU through FMPy's FMU2Slave and through raw ctypes calls, beside the library alone.

Run: PYTHONPATH=. python benchmarks/bench_fmu.py [BUILD_DIR]   (builds into BUILD_DIR, default build/fmus)
One macro step = set the inputs, doStep, get the outputs; 1 ms steps. Prints microseconds per step, the library
alone (no FMI) and the ratio to a trivial pythonfmu FMU measured side by side (the floor of any pythonfmu FMU).
"""
from __future__ import annotations

import ctypes
import sys
import tempfile
import time
from pathlib import Path

from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave

from cosim.study.runner import DEFAULT_FMU_DIR
from fmus.builder import build

H = 1e-3
N = 3000
CASES = {  # FMU -> (inputs, outputs)
    "upfc_pi_kpe2": (["u"], ["y"]),
    "upfc_published_kvdc": (["u"], ["y"]),
    "upfc_damping": (["u"], ["y"]),
    "upfc_plant": (["dmB_kpe2", "dmB_damping", "ddeltaE"], ["Pe2", "dPe2", "dVdc", "dw"]),
}


def library_step_us(name: str) -> float:
    """The same work without FMI: the kernel or the plant stepper called directly."""
    if name == "upfc_plant":
        from plant import PlantModel, PlantParams, operating_point
        from plant.stepper import PlantStepper, Scenario

        op = operating_point(PlantParams(), load="nominal")
        model = PlantModel(PlantParams(), op)
        st = PlantStepper(model, Scenario(), substeps=1)
        u = op.u0
        t0 = time.perf_counter()
        for _ in range(N):
            st.advance(H, u)
            model.outputs(st.x, u)
        return (time.perf_counter() - t0) / N * 1e6
    from controllers.definitions import controller_set
    from controllers.lti_kernel import LtiKernel

    set_name, slot = ("pi", "damping") if name == "upfc_damping" else name.split("_")[1:]
    k = LtiKernel(*controller_set(set_name)[slot].matrices)
    t0 = time.perf_counter()
    for _ in range(N):
        k.step(0.01, H)
        k.output(0.01)
    return (time.perf_counter() - t0) / N * 1e6


def fmu_step_us(path: Path, inputs, outputs, raw: bool) -> float:
    md = read_model_description(str(path))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=extract(str(path)),
                    modelIdentifier=md.coSimulation.modelIdentifier, instanceName="bench")
    fmu.instantiate()
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    in_vr, out_vr = [vr[n] for n in inputs], [vr[n] for n in outputs]
    if raw:
        n_in, n_out = len(in_vr), len(out_vr)
        ivr, ovr = (ctypes.c_uint * n_in)(*in_vr), (ctypes.c_uint * n_out)(*out_vr)
        ival, oval = (ctypes.c_double * n_in)(*([0.001] * n_in)), (ctypes.c_double * n_out)()
        set_real, get_real, do_step = fmu.dll.fmi2SetReal, fmu.dll.fmi2GetReal, fmu.dll.fmi2DoStep
        for f in (set_real, get_real):
            f.argtypes = [ctypes.c_void_p, ctypes.POINTER(ctypes.c_uint), ctypes.c_size_t,
                          ctypes.POINTER(ctypes.c_double)]
        do_step.argtypes = [ctypes.c_void_p, ctypes.c_double, ctypes.c_double, ctypes.c_int]
        c = fmu.component
        t0 = time.perf_counter()
        for k in range(N):
            set_real(c, ivr, n_in, ival)
            do_step(c, k * H, H, 1)
            get_real(c, ovr, n_out, oval)
    else:
        values = [0.001] * len(in_vr)
        t0 = time.perf_counter()
        for k in range(N):
            fmu.setReal(in_vr, values)
            fmu.doStep(currentCommunicationPoint=k * H, communicationStepSize=H)
            fmu.getReal(out_vr)
    us = (time.perf_counter() - t0) / N * 1e6
    fmu.terminate()
    fmu.freeInstance()
    return us


TRIVIAL = """
from pythonfmu import Fmi2Causality, Fmi2Slave, Real


class BenchTrivial(Fmi2Slave):
    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.u, self.y = 0.0, 0.0
        self.register_variable(Real("u", causality=Fmi2Causality.input, start=0.0))
        self.register_variable(Real("y", causality=Fmi2Causality.output))

    def do_step(self, t, h):
        self.y = self.u
        return True
"""


def trivial_fmu(folder: Path) -> Path:
    """A pythonfmu FMU that does nothing: the floor of any pythonfmu FMU's per-step cost on this machine."""
    from pythonfmu import FmuBuilder

    script = folder / "bench_trivial.py"
    script.write_text(TRIVIAL)
    return FmuBuilder.build_FMU(script, dest=folder)


def main() -> None:
    out = Path(sys.argv[1]) if len(sys.argv) > 1 else DEFAULT_FMU_DIR
    build(out, sets=("published", "pi"))
    with tempfile.TemporaryDirectory() as tmp:
        floor = fmu_step_us(trivial_fmu(Path(tmp)), ["u"], ["y"], raw=True)
    print(f"pythonfmu floor (trivial FMU, set u + doStep + get y through ctypes): {floor:.1f} us per step")
    print(f"{'FMU':22s} {'library us':>10s} {'ctypes us':>10s} {'FMU2Slave us':>12s} {'ctypes/floor':>12s}")
    for name, (ins, outs) in CASES.items():
        lib = library_step_us(name)
        raw = fmu_step_us(out / f"{name}.fmu", ins, outs, raw=True)
        fm = fmu_step_us(out / f"{name}.fmu", ins, outs, raw=False)
        print(f"{name:22s} {lib:10.1f} {raw:10.1f} {fm:12.1f} {raw / floor:11.1f}x")


if __name__ == "__main__":
    main()
