"""libcosim (a second, independent FMI engine) runs each set's SSP file; its plant outputs equal a plain Jacobi
loop over the same FMUs written here with FMPy, at the same macro step, to 1e-9."""
import numpy as np
import pytest

from controllers.definitions import available_sets
from fmus.components import set_fmu_names
from fmus.ssp import CONNECTIONS, DEFAULT_SCENARIO
from fmus.validation import run_libcosim

SECONDS, STEP = 2.0, 1e-3  # covers the 0.1 pu Pe2 reference step at t = 1 s
OUTPUTS = ("Pe2", "Vdc", "dw")


def _jacobi(open_fmu, set_name):
    """libcosim's fixed-step algorithm, written out: parameters, setup, N initial iterations, then per macro step
    set inputs -> doStep (all) -> get outputs (all) -> transfer."""
    insts = {slot: open_fmu(fmu, slot) for slot, fmu in set_fmu_names(set_name).items()}
    for slot, inst in insts.items():
        inst.set(**DEFAULT_SCENARIO.parameters.get(slot, {}))
        inst.fmu.setupExperiment(startTime=0.0)
        inst.fmu.enterInitializationMode()
    pending = {}

    def transfer():
        for a, ca, b, cb in CONNECTIONS:
            pending[(b, cb)] = insts[a].get(ca)

    def set_inputs():
        for (b, cb), value in pending.items():
            insts[b].set(**{cb: value})

    transfer()
    for _ in range(len(insts)):
        set_inputs()
        transfer()
    set_inputs()
    for inst in insts.values():
        inst.fmu.exitInitializationMode()
    transfer()
    rows = []
    for k in range(int(round(SECONDS / STEP))):
        set_inputs()
        for inst in insts.values():
            inst.fmu.doStep(currentCommunicationPoint=k * STEP, communicationStepSize=STEP)
        transfer()
        rows.append(insts["plant"].get(*OUTPUTS))
    return np.array(rows)


@pytest.mark.parametrize("set_name", available_sets())
def test_libcosim_equals_fmpy_jacobi(built_fmus, open_fmu, set_name):
    times, series = run_libcosim(built_fmus / f"{set_name}.ssp", SECONDS, STEP, OUTPUTS)
    reference = _jacobi(open_fmu, set_name)
    assert len(times) == len(reference) and times[-1] == pytest.approx(SECONDS, rel=4 * np.finfo(float).eps)
    for i, name in enumerate(OUTPUTS):
        scale = max(1.0, np.max(np.abs(reference[:, i])))
        # the same FMUs, Jacobi, same step: the engines differ only in last-bit time doubles (ns -> s), ~eps per
        # step, amplified by the closed loop's fastest growth over the run (|lam| ~ 20 1/s, well damped): 1e-9
        assert np.max(np.abs(series[name] - reference[:, i])) <= 1e-9 * scale, name
    # the scenario came from the SSP file: the Pe2 reference step at 1 s moved the loop
    dpe2 = reference[:, 0] - reference[0, 0]
    assert np.max(np.abs(dpe2[times > 1.0])) > (1e-5 if set_name == "published" else 1e-2)
    assert np.max(np.abs(dpe2[times < 1.0])) < 1e-12  # at rest before the step: rounding of the steady state


def test_libcosim_threads_keep_their_python_thread_state(built_fmus):
    """libcosim steps the FMUs from worker threads Python did not start; each slave keeps one thread state per such
    thread (instead of pythonfmu creating and destroying one per FMI call), registered on its first doStep.

    Checked in a fresh interpreter: in a long-lived one (a pytest-xdist worker) an earlier thread's identifier,
    reused by a new libcosim thread, is already in the slaves' set, and what this test reads would depend on the
    tests that ran before it."""
    import json
    import subprocess
    import sys

    code = f"""
import json, sys, threading
from fmus.validation import run_libcosim
run_libcosim({str(built_fmus / "pi.ssp")!r}, 0.05, {STEP!r}, {OUTPUTS!r})
kept = set()
for name, module in list(sys.modules.items()):
    if name.startswith("upfc_rt_") and name.endswith(".fmu_base"):
        kept |= getattr(module, "_KEPT_THREAD_STATES", set())
foreign = [i for i in kept if isinstance(threading._active.get(i), threading._DummyThread)]
print(json.dumps({{"kept": sorted(kept), "foreign": foreign, "main": threading.get_ident()}}))
"""
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    seen = json.loads(done.stdout.strip().splitlines()[-1])
    assert seen["foreign"], f"no libcosim worker thread kept its state (kept: {seen['kept']})"
    assert seen["main"] not in seen["foreign"]   # the (Python) main thread is not one of them
