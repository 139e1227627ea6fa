"""Cost of the co-simulation master per FMU per macro step, side by side with its limit and with libcosim.

    PYTHONPATH=. python benchmarks/bench_master.py [--ssp FILE] [--stop 15] [--step 0.001] [--rounds 3]

Engines, all on the same SSP file, the same step and the same Jacobi coupling (libcosim's algorithm):

(a) ``bare``      a hand-written loop of exactly the FMI calls the master makes (one fmi2SetReal, fmi2DoStep,
                  fmi2GetReal per FMU per step) through ctypes with preallocated arrays: the limit for a Python
                  master.
(b) ``libcosim``  libcosimpy running the SSP file, in this process (it needs libpython's symbols global: this
                  Python is built with a shared libpython, so they are).
(c) ``master``    cosim's Execution with the Jacobi and the Gauss-Seidel algorithms, without observers (the
                  connected variables only, the same FMI calls as (a)), and with a recorder of every output of
                  every FMU at every step (more values per fmi2GetReal).

Rounds are interleaved (a, b, c, a, b, c, ...) and the fastest round of each engine is kept, so a busy machine
slows all engines alike. Two systems are measured: the study's ``pi`` set (built into a temporary folder unless
``--ssp`` names an SSP file) and two trivial pythonfmu FMUs (the first-order lags of the master's tests), where
the FMI calls are nearly all there is. Prints µs per FMU per macro step and the ratios the targets are stated in:
master/bare (target <= 1.3) and libcosim/master (target >= 3).
"""
from __future__ import annotations

import argparse
import ctypes
import os
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from cosim.master.algorithms import make_algorithm  # noqa: E402
from cosim.master.execution import Execution  # noqa: E402
from cosim.master.master import DEFAULT_STEP  # noqa: E402
from cosim.master.observers import Observer, TimeSeriesRecorder  # noqa: E402
from cosim.master.ssp import read_system  # noqa: E402


def bare_loop(system, step: float, n_steps: int) -> float:
    """Jacobi by hand: FMU2Slave for set-up, then raw ctypes calls on preallocated arrays. Returns seconds."""
    from fmpy import extract
    from fmpy.fmi2 import FMU2Slave

    fmus, plan, keep = {}, [], []
    for comp in system.structure.components:
        itf = system.interfaces[comp.name]
        fmu = FMU2Slave(guid=itf.guid, unzipDirectory=extract(str(itf.path)),
                        modelIdentifier=itf.model_identifier, instanceName=comp.name)
        fmu.instantiate()
        fmu.setupExperiment(startTime=0.0, stopTime=n_steps * step)
        for var, value in system.start_values[comp.name].items():
            v = itf.variables[var]
            {"Real": fmu.setReal, "Integer": fmu.setInteger, "Boolean": fmu.setBoolean}[v.type](
                [v.value_reference], [value])
        fmu.enterInitializationMode()
        fmu.exitInitializationMode()
        fmus[comp.name] = fmu
    ins = {n: [c for c in system.connections if c.end_element == n] for n in fmus}
    outs = {n: sorted({c.start_connector for c in system.connections if c.start_element == n}) for n in fmus}
    arrays = {}
    for n, fmu in fmus.items():
        itf = system.interfaces[n]
        in_vr = (ctypes.c_uint * len(ins[n]))(*[itf.variables[c.end_connector].value_reference for c in ins[n]])
        out_vr = (ctypes.c_uint * len(outs[n]))(*[itf.variables[v].value_reference for v in outs[n]])
        arrays[n] = (in_vr, (ctypes.c_double * len(ins[n]))(), out_vr, (ctypes.c_double * len(outs[n]))())
    copies = []
    for n in fmus:
        for k, c in enumerate(ins[n]):
            copies.append((arrays[n][1], k, arrays[c.start_element][3], outs[c.start_element].index(c.start_connector)))
    for n, fmu in fmus.items():
        lib = ctypes.CDLL(fmu.dll._name)
        keep.append(lib)
        in_vr, in_v, out_vr, out_v = arrays[n]
        plan.append((ctypes.c_void_p(fmu.component), lib.fmi2SetReal, lib.fmi2DoStep, lib.fmi2GetReal,
                     in_vr, len(in_vr), in_v, out_vr, len(out_vr), out_v))
    h = ctypes.c_double(step)
    for c, sr, ds, gr, in_vr, ni, in_v, out_vr, no, out_v in plan:
        gr(c, out_vr, no, out_v)
    for dst, i, src, j in copies:
        dst[i] = src[j]
    start = time.perf_counter()
    for n in range(n_steps):
        t = ctypes.c_double(n * step)
        for c, sr, ds, gr, in_vr, ni, in_v, out_vr, no, out_v in plan:
            if sr(c, in_vr, ni, in_v) > 1 or ds(c, t, h, 1) > 1:
                raise RuntimeError("FMI call failed")
        for c, sr, ds, gr, in_vr, ni, in_v, out_vr, no, out_v in plan:
            if gr(c, out_vr, no, out_v) > 1:
                raise RuntimeError("FMI call failed")
        for dst, i, src, j in copies:
            dst[i] = src[j]
    elapsed = time.perf_counter() - start
    for fmu in fmus.values():
        fmu.terminate()
        fmu.freeInstance()
    return elapsed


def libcosim_loop(system, ssp: Path, step: float, n_steps: int) -> float:
    from cosim.master.compat.pythonfmu07 import before_foreign_instantiation
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level

    log_output_level(CosimLogLevel.ERROR)
    step_ns = round(step * 1e9)
    before_foreign_instantiation(system)  # PythonFMU 0.7.0 in a shared process, see cosim.master.compat
    ex = CosimExecution.from_ssp_file(str(ssp), step_size=step_ns)
    ex.step(1)  # initialization and the first step outside the timing
    start = time.perf_counter()
    ex.step(n_steps - 1)
    elapsed = (time.perf_counter() - start) * n_steps / (n_steps - 1)
    del ex
    return elapsed


class Stopwatch(Observer):
    """Times the stepping only: from after initialisation (start) to after the last step (finish)."""

    def start(self, execution, clock):
        self.t0 = time.perf_counter()

    def finish(self, n, error):
        self.elapsed = time.perf_counter() - self.t0


def master_loop(execution, algorithm: str, step: float, n_steps: int, record: bool) -> float:
    """Seconds the master spends in its ``n_steps`` macro steps (initialisation excluded, as in (a) and (b))."""
    watch = Stopwatch()
    observers = [watch]
    if record:
        observers.append(TimeSeriesRecorder(list(execution.recorded)))
    execution.run(make_algorithm(algorithm), step=step, stop=n_steps * step, observers=observers)
    return watch.elapsed


def default_ssp(folder: Path) -> Path:
    from fmus.builder import build

    build(folder, sets=("pi",))
    return folder / "pi.ssp"


def trivial_ssp(folder: Path) -> Path:
    """The two-lag loop of the master's tests (tests/fmus_for_tests): FMUs that do almost nothing per step."""
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
    from fmus_for_tests.support import LAG_CONNECTORS, LOOP, LOOP_CONNECTIONS, build_lag_fmu, ssd_text, write_ssp

    fmu = build_lag_fmu(folder / "lag")
    ssd = ssd_text({"a": "resources/lag.fmu", "b": "resources/lag.fmu"}, LOOP_CONNECTIONS, parameters=LOOP,
                   connectors=LAG_CONNECTORS)
    return write_ssp(folder / "lags.ssp", ssd, {"resources/lag.fmu": fmu})


def measure(ssp: Path, step: float, stop: float, rounds: int, with_libcosim: bool) -> dict[str, float]:
    """µs per FMU per macro step of each engine (fastest of ``rounds`` interleaved rounds)."""
    system = read_system(ssp)
    n_fmus = len(system.component_names)
    n_steps = round(stop / step)
    outputs = [f"{c}.{v.name}" for c in system.component_names
               for v in system.interfaces[c].variables.values() if v.causality == "output"]
    execution = Execution(system)  # the bus holds the connected variables only: the same FMI calls as (a)
    recording = Execution(system, observe=outputs)  # also every output of every FMU, every step
    recording.recorded = outputs
    engines = {
        "bare ctypes loop (a)": lambda: bare_loop(system, step, n_steps),
        "master jacobi": lambda: master_loop(execution, "jacobi", step, n_steps, False),
        "master gauss-seidel": lambda: master_loop(execution, "gauss-seidel", step, n_steps, False),
        "master gauss-seidel + recorder": lambda: master_loop(recording, "gauss-seidel", step, n_steps, True),
    }
    if with_libcosim:
        engines["libcosim (b)"] = lambda: libcosim_loop(system, ssp, step, n_steps)
    best = {name: float("inf") for name in engines}
    for _ in range(rounds):
        for name, run in engines.items():
            best[name] = min(best[name], run())
    execution.close()
    recording.close()
    return {name: t / (n_steps * n_fmus) * 1e6 for name, t in best.items()}


def report(title: str, per: dict[str, float]) -> None:
    print(title)
    print(f"  {'engine':34s} {'us/FMU/step':>12s}")
    for name, v in per.items():
        print(f"  {name:34s} {v:12.2f}")
    bare = per["bare ctypes loop (a)"]
    print(f"  master jacobi / bare loop        = {per['master jacobi'] / bare:.3f}   (target <= 1.3)")
    print(f"  master gauss-seidel / bare loop  = {per['master gauss-seidel'] / bare:.3f}")
    if "libcosim (b)" in per:
        print(f"  libcosim / master jacobi         = {per['libcosim (b)'] / per['master jacobi']:.2f}    "
              f"(target >= 3)")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--ssp", type=Path, help="SSP file of the study system (default: build the pi set)")
    ap.add_argument("--stop", type=float, default=1.0, help="simulated time per round (s)")
    ap.add_argument("--step", type=float, default=DEFAULT_STEP, help="macro step (s)")
    ap.add_argument("--rounds", type=int, default=15)
    ap.add_argument("--no-libcosim", action="store_true")
    args = ap.parse_args(argv)

    tmp = tempfile.TemporaryDirectory(prefix="bench-master-")
    folder = Path(tmp.name)
    ssp = args.ssp or default_ssp(folder)
    lags = trivial_ssp(folder)  # build before any FMU runs: pythonfmu puts FMU resources first on sys.path
    load = os.getloadavg()[0]
    study = measure(ssp, args.step, args.stop, args.rounds, not args.no_libcosim)
    trivial = measure(lags, args.step, args.stop, args.rounds, not args.no_libcosim)
    print(f"{round(args.stop / args.step)} macro steps of {args.step:g} s, fastest of {args.rounds} interleaved "
          f"rounds, load average {load:.2f} at start")
    report(f"study system {ssp.name} (plant + 3 controllers)", study)
    report("trivial system (two first-order lags)", trivial)
    return 0


if __name__ == "__main__":
    sys.exit(main())
