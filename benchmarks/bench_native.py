"""Per-step cost of each native FMU in the bare ctypes loop (set the inputs, doStep, get the outputs), 1 ms steps.

Run: PYTHONPATH=. python benchmarks/bench_native.py [BUILD_DIR] [--python PYTHON_BUILD_DIR]
Builds the native FMUs into BUILD_DIR (default build/fmus/native) and their FMI 3.0 twins into BUILD_DIR-fmi3
unless up to date, and prints microseconds per FMU per macro step (median of 5 repeats of 20000 steps) against the
targets of issue 14 (controllers <= 1.5 us, plant <= 3 us nonlinear at 1 ms), FMI 2.0 and FMI 3.0 side by side
(issue 15: the same targets), with the hypervisor's steal over the run. With --python, the same loop over the
Python kind's FMUs in that folder (fmus.builder output) is printed beside, with the ratio.
"""
from __future__ import annotations

import argparse
import ctypes
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from benchmarks.machine import stolen_cpu_s  # noqa: E402
from cosim.study.runner import DEFAULT_FMU_DIR  # noqa: E402

H = 1e-3
N = 20000
REPEATS = 5
TARGETS_US = {"controller": 1.5, "plant": 3.0}
PLANT_IO = (["dmB_kpe2", "dmB_damping", "ddeltaE"], ["Pe2", "dPe2", "dVdc", "dw"])
CTRL_IO = (["u"], ["y"])


def step_us(path: Path, inputs, outputs, start_values=None) -> float:
    """Median microseconds per (set the inputs, doStep, get the outputs) over REPEATS runs of N steps, raw ctypes
    calls of the FMI version the FMU declares (fmi2SetReal... or fmi3SetFloat64...). ``start_values``: parameters
    set during initialisation (bool values through setBoolean)."""
    from fmpy import extract, read_model_description

    md = read_model_description(str(path))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    unzip = extract(str(path))
    loop = _loop_fmi3 if md.fmiVersion.startswith("3") else _loop
    times = []
    for _ in range(REPEATS):
        fmu = _initialised(md, unzip, {vr[name]: value for name, value in (start_values or {}).items()}, "bench")
        times.append(loop(fmu, [vr[n] for n in inputs], [vr[n] for n in outputs], path.name))
        fmu.terminate()
        fmu.freeInstance()
    return statistics.median(times)


def _initialised(md, unzip, start_values: dict, name: str):
    """An FMPy instance of the FMU (FMU2Slave or FMU3Slave, as it declares), initialised at t = 0 with
    ``start_values`` ({value reference: value}) set."""
    from fmpy.fmi2 import FMU2Slave
    from fmpy.fmi3 import FMU3Slave

    fmi3 = md.fmiVersion.startswith("3")
    fmu = (FMU3Slave if fmi3 else FMU2Slave)(guid=md.guid, unzipDirectory=unzip,
                                             modelIdentifier=md.coSimulation.modelIdentifier, instanceName=name)
    fmu.instantiate()
    if fmi3:
        fmu.enterInitializationMode(startTime=0.0)
    else:
        fmu.setupExperiment(startTime=0.0)
    for ref, value in start_values.items():
        (fmu.setBoolean if isinstance(value, bool) else fmu.setFloat64 if fmi3 else fmu.setReal)([ref], [value])
    if not fmi3:
        fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    return fmu


def _loop(fmu, in_vr, out_vr, label, floor=False) -> float:
    """Microseconds per step of the bare loop: pre-built ctypes arguments, no argtypes conversion. ``floor``: the
    same three calls with nvr = 0 instead of set/doStep/get (what ctypes itself costs per step here)."""
    lib = ctypes.CDLL(fmu.dll._name)  # fresh function objects, no argtypes: the cheapest ctypes calls
    set_real, get_real, do_step = lib.fmi2SetReal, lib.fmi2GetReal, lib.fmi2DoStep
    c = ctypes.c_void_p(fmu.component)
    ivr, ovr = (ctypes.c_uint * len(in_vr))(*in_vr), (ctypes.c_uint * len(out_vr))(*out_vr)
    ival, oval = (ctypes.c_double * len(in_vr))(*([1e-3] * len(in_vr))), (ctypes.c_double * len(out_vr))()
    n_in, n_out = ctypes.c_size_t(0 if floor else len(in_vr)), ctypes.c_size_t(0 if floor else len(out_vr))
    t, h, yes = ctypes.c_double(0.0), ctypes.c_double(H), ctypes.c_int(1)
    t0 = time.perf_counter()
    if floor:
        for k in range(N):
            set_real(c, ivr, n_in, ival)
            t.value = k * H
            get_real(c, ovr, n_in, oval)
            get_real(c, ovr, n_out, oval)
    else:
        for k in range(N):
            set_real(c, ivr, n_in, ival)
            t.value = k * H
            if do_step(c, t, h, yes):
                raise RuntimeError(f"{label}: doStep failed at step {k}")
            get_real(c, ovr, n_out, oval)
    return (time.perf_counter() - t0) / N * 1e6


def _loop_fmi3(fmu, in_vr, out_vr, label) -> float:
    """Microseconds per step of the bare FMI 3.0 loop (pre-built ctypes arguments, no argtypes conversion)."""
    lib = ctypes.CDLL(fmu.dll._name)
    set_f64, get_f64, do_step = lib.fmi3SetFloat64, lib.fmi3GetFloat64, lib.fmi3DoStep
    c = ctypes.c_void_p(fmu.component)
    ivr, ovr = (ctypes.c_uint * len(in_vr))(*in_vr), (ctypes.c_uint * len(out_vr))(*out_vr)
    ival, oval = (ctypes.c_double * len(in_vr))(*([1e-3] * len(in_vr))), (ctypes.c_double * len(out_vr))()
    n_in, n_out = ctypes.c_size_t(len(in_vr)), ctypes.c_size_t(len(out_vr))
    t, h, yes = ctypes.c_double(0.0), ctypes.c_double(H), ctypes.c_int(1)
    event, terminate, early, last = ctypes.c_int(0), ctypes.c_int(0), ctypes.c_int(0), ctypes.c_double(0.0)
    flags = (ctypes.byref(event), ctypes.byref(terminate), ctypes.byref(early), ctypes.byref(last))
    t0 = time.perf_counter()
    for k in range(N):
        set_f64(c, ivr, n_in, ival, n_in)
        t.value = k * H
        if do_step(c, t, h, yes, *flags):
            raise RuntimeError(f"{label}: fmi3DoStep failed at step {k}")
        get_f64(c, ovr, n_out, oval, n_out)
    return (time.perf_counter() - t0) / N * 1e6


def floor_us(path: Path) -> float:
    """The ctypes floor: three calls per step that return at once, through the same loop."""
    from fmpy import extract, read_model_description

    md = read_model_description(str(path))
    fmu = _initialised(md, extract(str(path)), {}, "floor")
    us = statistics.median(_loop(fmu, [2], [3], "floor", floor=True) for _ in range(REPEATS))
    fmu.terminate()
    fmu.freeInstance()
    return us


def c_host_us(path: Path, inputs, outputs) -> float | None:
    """Microseconds per step measured inside the C host (tests/native_host/host.c), None without a compiler."""
    import subprocess
    import tempfile

    from fmpy import extract, read_model_description

    from fmus.native.compiler import host_compiler
    from fmus.native.generate import fmi_headers_dir

    cc = host_compiler()
    if cc is None:
        return None
    root = Path(__file__).resolve().parent.parent
    with tempfile.TemporaryDirectory() as tmp:
        exe = Path(tmp) / "host"
        subprocess.run([*cc.command, "-std=c99", "-D_POSIX_C_SOURCE=200809L", "-O2", f"-I{fmi_headers_dir()}",
                        str(root / "tests" / "native_host" / "host.c"), "-o", str(exe), "-ldl", "-lm"], check=True)
        md = read_model_description(str(path))
        vr = {v.name: v.valueReference for v in md.modelVariables}
        unzip = Path(extract(str(path), unzipdir=str(Path(tmp) / "fmu")))
        lib = unzip / "binaries" / cc.platform / f"{md.coSimulation.modelIdentifier}{cc.suffix}"
        runs = []
        for _ in range(REPEATS):
            out = subprocess.run([str(exe), str(lib), md.guid, "100000", repr(H), str(vr[inputs[0]]),
                                  str(vr[outputs[0]]), "time"], capture_output=True, text=True, check=True)
            runs.append(float(out.stdout.split()[1]))
        return statistics.median(runs)


def engines_us(native_dir: Path, set_name: str, stop: float = 15.0, libcosim: bool = True) -> dict[str, float]:
    """Microseconds per FMU per macro step of the study's SSP (4 FMUs, 1 ms, the default scenario) run by our
    master (its default coupling: FMUs loaded once, and loading included; Jacobi) and by libcosim (loading included,
    if libcosimpy is installed): median of 3."""
    import tempfile

    from cosim.master import Master, cosimulate
    from fmus.ssp import DEFAULT_SCENARIO, SspScenario, write_ssp

    steps = int(round(stop / H))
    out = {}
    with tempfile.TemporaryDirectory() as tmp:
        scenario = SspScenario(parameters=DEFAULT_SCENARIO.parameters, stop_time=stop, step_size=H)
        ssp = write_ssp(Path(tmp) / f"{set_name}.ssp", set_name, native_dir, scenario)
        loaded = Master(ssp)
        runs = {"master, loaded once": lambda: loaded.run(),
                "master incl. loading": lambda: cosimulate(ssp),
                "master jacobi incl.": lambda: cosimulate(ssp, algorithm="jacobi")}
        try:
            from fmus.validation import run_libcosim

            if libcosim:
                runs["libcosim"] = lambda: run_libcosim(ssp, seconds=stop)
        except ImportError:
            pass
        for label, run in runs.items():
            times = []
            for _ in range(3):
                t0 = time.perf_counter()
                run()
                times.append(time.perf_counter() - t0)
            out[label] = statistics.median(times) / (steps * 4) * 1e6
        loaded.close()
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("build_dir", nargs="?", default=str(DEFAULT_FMU_DIR / "native"))
    ap.add_argument("--python", dest="python_dir", default=None, help="folder with the Python kind's FMUs")
    args = ap.parse_args()
    from controllers.definitions import available_sets
    from fmus.native.build import build_native_fmus

    out = Path(args.build_dir)
    out3 = out.with_name(out.name + "-fmi3")
    t0 = time.perf_counter()
    paths = build_native_fmus(out, sets=available_sets())
    paths3 = build_native_fmus(out3, sets=available_sets(), fmi_version="3.0", cross_check=False)
    print(f"build (or up-to-date check) of {len(paths)} native FMUs and their FMI 3.0 twins: "
          f"{time.perf_counter() - t0:.2f} s")
    cases = [("upfc_plant", "plant", PLANT_IO, None),
             ("upfc_plant (linear)", "plant", PLANT_IO, {"linear": True}),
             ("upfc_plant (fault 0.1-0.2 s)", "plant", PLANT_IO, {"fault_start": 0.1, "fault_duration": 0.1})]
    cases += [(name, "controller", CTRL_IO, None) for name in sorted(paths) if name != "upfc_plant"]
    steal0 = stolen_cpu_s()
    wall0 = time.perf_counter()
    floor = floor_us(paths["upfc_pi_kpe2"])
    print(f"ctypes floor (3 calls per step that return at once): {floor:.2f} us per step")
    print(f"{'FMU':30s} {'native us':>10s} {'target':>7s} {'ok':>3s} {'in C us':>8s} {'FMI 3 us':>9s} {'ok':>3s}"
          + ("  python us   ratio" if args.python_dir else ""))
    for label, kind, (ins, outs), start in cases:
        name = label.split()[0]
        us = step_us(paths[name], ins, outs, start)
        us3 = step_us(paths3[name], ins, outs, start)
        target = TARGETS_US[kind]
        in_c = c_host_us(paths[name], ins, outs) if label == name else None
        line = (f"{label:30s} {us:10.2f} {target:7.1f} {'yes' if us <= target else 'NO':>3s} "
                f"{'' if in_c is None else f'{in_c:8.3f}':>8s} {us3:9.2f} {'yes' if us3 <= target else 'NO':>3s}")
        if args.python_dir and label == name:
            py = step_us(Path(args.python_dir) / f"{name}.fmu", ins, outs)
            line += f"  {py:9.2f} {py / us:6.1f}x"
        print(line)
    bare = statistics.mean([step_us(paths["upfc_plant"], *PLANT_IO)] + [
        step_us(paths[n], *CTRL_IO) for n in ("upfc_pi_kpe2", "upfc_pi_kvdc", "upfc_damping")])
    print(f"pi set, 15 s at 1 ms, us per FMU per macro step (the bare loop's mean over its 4 FMUs: {bare:.2f} us):")
    for label, us in engines_us(out, "pi").items():
        print(f"  {label:20s} {us:6.2f} us  ({us / bare:4.2f}x the bare loop)")
    bare3 = statistics.mean([step_us(paths3["upfc_plant"], *PLANT_IO)] + [
        step_us(paths3[n], *CTRL_IO) for n in ("upfc_pi_kpe2", "upfc_pi_kvdc", "upfc_damping")])
    print(f"the same with the FMI 3.0 twins (bare FMI 3.0 loop's mean: {bare3:.2f} us; libcosim reads FMI 2.0 only):")
    for label, us in engines_us(out3, "pi", libcosim=False).items():
        print(f"  {label:20s} {us:6.2f} us  ({us / bare3:4.2f}x the bare FMI 3.0 loop, {us / bare:4.2f}x FMI 2.0's)")
    wall = time.perf_counter() - wall0
    print(f"hypervisor steal during the timed loops: {stolen_cpu_s() - steal0:.2f} CPU s over {wall:.1f} s wall")


if __name__ == "__main__":
    main()
