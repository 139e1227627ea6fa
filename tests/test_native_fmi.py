"""The native FMUs as a strict FMI 2.0 importer sees them: valid model descriptions, runs in FMPy, a refused call
for every kind of bad input (status fmi2Error and a logged reason, never a crash), the state machine, FMU state
restored bit-identically (also in another instance) and a state of another FMU refused."""
import math

import numpy as np
import pytest
from fmpy.fmi1 import FMICallException

from controllers.definitions import available_sets
from fmus.native.build import native_components
from conftest import freed_after
from fmus_for_tests.native import native_dir, open_native

NATIVE = sorted(native_components(available_sets()))
ERROR = 3


@pytest.fixture
def fmu():
    yield from freed_after(open_native)


def _error_logged(inst, *words):
    """The last message has status Error, category logStatusError, and names each of ``words`` (variable names)."""
    errors = [m for s, m in inst.messages if s == ERROR]
    assert errors, inst.messages
    assert all(w in errors[-1] for w in words), errors[-1]
    return errors[-1]


def _refused(inst, call, *args, **kwargs):
    with pytest.raises(FMICallException) as info:
        call(*args, **kwargs)
    assert info.value.status == ERROR
    return info.value


@pytest.mark.parametrize("name", NATIVE)
def test_fmpy_validates_and_simulates(name):
    from fmpy import simulate_fmu
    from fmpy.validation import validate_fmu

    path = native_dir() / f"{name}.fmu"
    assert validate_fmu(str(path)) == []
    params = {"pm_step_time": 0.05, "pm_step_size": 0.05} if name == "upfc_plant" else \
        {"ref_step_time": 0.05, "ref_step_size": 0.1}
    out = simulate_fmu(str(path), stop_time=0.2, output_interval=1e-3, start_values=params)
    assert len(out) == 201
    assert all(np.all(np.isfinite(out[n])) for n in out.dtype.names)
    if name == "upfc_plant":
        assert out["Pm"][-1] - out["Pm"][0] == pytest.approx(0.05, abs=1e-15)
        assert out["dw"][-1] > 0  # the rotor accelerates after the Pm step
    else:
        assert out["r"][-1] == 0.1 and out["r"][0] == 0.0


def test_model_description_matches_the_python_kind(built_fmus):
    from fmpy import read_model_description

    for name in NATIVE:
        native = read_model_description(str(native_dir() / f"{name}.fmu"))
        python = read_model_description(str(built_fmus / f"{name}.fmu"))
        assert native.coSimulation.needsExecutionTool is False
        def key(v):
            start = float(v.start) if v.type == "Real" and v.start is not None else v.start
            return v.name, v.valueReference, v.type, v.causality, v.variability, v.unit, start, v.description

        # the Python kind's variables, then only Model Exchange's locals (der(...), a controller's states x[i])
        n = len(python.modelVariables)
        assert [key(v) for v in native.modelVariables[:n]] == [key(v) for v in python.modelVariables]
        assert all(v.causality == "local" for v in native.modelVariables[n:])
        states = {v.name for v in native.modelVariables if v.derivative is not None} | \
            {v.derivative.name for v in native.modelVariables if v.derivative is not None}
        # the same feed-through; under Model Exchange the outputs also name the states they are computed from
        deps = lambda md: [(u.variable.name, sorted(d.name for d in u.dependencies if d.name not in states  # noqa
                                                    or d.causality == "input")) for u in md.outputs]
        assert deps(native) == deps(python)


# ---- bad input ---------------------------------------------------------------------------------------------

@pytest.mark.parametrize("params,words", [
    ({"M": -1.0}, ("M=",)),
    ({"xdp": 1.5}, ("xdp=", "xd=")),
    ({"KA": 0.0}, ("KA",)),
    ({"topology": "ring"}, ("topology", "ring")),
    ({"load": 7}, ("load=7",)),
    ({"load": 3, "P": 5.0, "Q": 0.2}, ("P=5", "no steady state")),
    ({"load": 3, "Vt0": -1.0}, ("Vt=",)),
    ({"fault_duration": -0.1}, ("fault_duration",)),
    ({"linear": True, "fault_duration": 0.1}, ("linear",)),
    ({"substeps": 0}, ("substeps=0",)),
    ({"substeps": 2_000_000_000}, ("substeps=2000000000",)),  # each step would run for hours
    ({"substeps": 100_001}, ("substeps=100001",)),
    ({"max_internal_step": 0.0}, ("max_internal_step",)),
    ({"max_internal_step": 1e-300}, ("max_internal_step",)),  # no step would fit the 1e7 sub-steps per step
    ({"Cdc": 1e-300}, ("Cdc",)),   # finite, but dVdc/dt ~ 1e288 at the operating point: refused before any step
    ({"f0": 1e308}, ("f0",)),      # omega0 = 2 pi f0 overflows
    ({"topology": "t" * 63}, ("topology",)),  # the longest string a parameter holds: set, then checked as usual
    ({"pm_step_time": math.nan}, ("pm_step_time",)),
])
def test_bad_plant_parameter_is_refused_at_initialisation(fmu, params, words):
    inst = fmu("upfc_plant")
    inst.fmu.setupExperiment(startTime=0.0)
    inst.set(**params)
    inst.fmu.enterInitializationMode()
    _refused(inst, inst.fmu.exitInitializationMode)
    _error_logged(inst, *words)
    _refused(inst, inst.fmu.doStep, 0.0, 1e-3)  # the instance stays in the error state
    inst.fmu.reset()  # ... until reset: then it runs with good parameters
    inst.initialize()
    inst.step(1e-3)
    assert inst.get("dw") == 0.0


def test_largest_substeps_runs_and_a_step_needing_too_many_sub_steps_is_refused(fmu):
    inst = fmu("upfc_plant")
    inst.initialize(substeps=100_000)
    inst.step(1e-3)
    inst.fmu.reset()
    inst.initialize(max_internal_step=1e-9)
    _refused(inst, inst.fmu.doStep, 0.0, 1.0)  # 1e9 sub-steps
    _error_logged(inst, "sub-steps")


def test_too_long_string_parameter_is_refused_when_set(fmu):
    inst = fmu("upfc_plant")
    _refused(inst, inst.set, topology="x" * 99_999)
    _error_logged(inst, "topology", "63")
    inst.fmu.reset()
    inst.initialize(topology="bus-e")  # the instance works after a reset
    inst.step(1e-3)


def test_bad_controller_parameter_and_input(fmu):
    inst = fmu("upfc_pi_kpe2")
    inst.fmu.setupExperiment(startTime=0.0)
    inst.set(ref_step_time=math.inf)
    inst.fmu.enterInitializationMode()
    _refused(inst, inst.fmu.exitInitializationMode)
    _error_logged(inst, "ref_step_time")
    ok = fmu("upfc_pi_kpe2", "ok")
    ok.initialize()
    _refused(ok, ok.set, u=math.nan)
    _error_logged(ok, "u=")
    _refused(ok, ok.fmu.doStep, 0.0, 1e-3)


@pytest.mark.parametrize("name,variable", [("upfc_plant", "dmB_kpe2"), ("upfc_plant", "ddeltaE"),
                                           ("upfc_published_kvdc", "u")])
def test_nan_input_is_refused(fmu, name, variable):
    inst = fmu(name)
    inst.initialize()
    _refused(inst, inst.set, **{variable: math.nan})
    _error_logged(inst, variable)


def test_non_finite_state_is_an_error_not_a_crash(fmu):
    inst = fmu("upfc_plant")
    inst.initialize()
    inst.set(dmE=1e300)
    _refused(inst, inst.fmu.doStep, 0.0, 1e-3)
    _error_logged(inst, "non-finite")
    assert inst.fmu.getReal([inst.vars["dw"].valueReference])[0] == 0.0  # getters still answer with the last state
    inst.fmu.terminate()  # allowed after an error (libcosim terminates every instance on the way out)
    _refused(inst, inst.fmu.doStep, 0.0, 1e-3)


@pytest.mark.parametrize("h", [0.0, -1e-3, math.nan, math.inf])
def test_non_positive_step_is_refused(fmu, h):
    inst = fmu("upfc_damping")
    inst.initialize()
    _refused(inst, inst.fmu.doStep, 0.0, h)
    _error_logged(inst, "h=")


def test_communication_point_must_continue_the_last_one(fmu):
    inst = fmu("upfc_plant")
    inst.initialize()
    inst.step(1e-3)
    _refused(inst, inst.fmu.doStep, 0.5, 1e-3)
    _error_logged(inst, "currentCommunicationPoint")


def test_a_jump_in_time_is_refused_also_late_in_a_run(fmu):
    """The tolerance scales with the step, not with t alone: at t = 1e9 s a master's t0 + k h continues (rounding of
    a few ulps), half a second ahead does not."""
    t0, h = 1e9, 1e-3
    inst = fmu("upfc_damping")
    inst.initialize(start_time=t0)
    for k in range(100):
        inst.fmu.doStep(currentCommunicationPoint=t0 + k * h, communicationStepSize=h)
    _refused(inst, inst.fmu.doStep, t0 + 100 * h + 0.5, h)
    _error_logged(inst, "currentCommunicationPoint")


def test_state_machine_refuses_calls_out_of_order(fmu):
    inst = fmu("upfc_plant")
    vr = inst.vars["Pe2"].valueReference
    _refused(inst, inst.fmu.getReal, [vr])  # instantiated: outputs cannot be read
    _error_logged(inst, "fmi2GetReal")
    _refused(inst, inst.fmu.doStep, 0.0, 1e-3)  # not initialised
    _refused(inst, inst.fmu.exitInitializationMode)
    inst.initialize()
    _refused(inst, inst.fmu.setupExperiment, startTime=0.0)
    _refused(inst, inst.set, M=9.0)  # a fixed parameter after initialisation
    _error_logged(inst, "M", "fixed parameter")
    _refused(inst, inst.set, Pe2=1.0)  # an output
    _refused(inst, inst.fmu.setInteger, [inst.vars["M"].valueReference], [1])  # wrong type
    _refused(inst, inst.fmu.getReal, [999])
    _error_logged(inst, "999")
    inst.step(1e-3)  # none of the refused calls changed the instance
    inst.fmu.terminate()
    _refused(inst, inst.fmu.doStep, inst.time, 1e-3)
    assert inst.get("dw") == 0.0


def _instantiate_raw(name, guid=None, fmu_type=1):
    """fmi2Instantiate called directly: (component pointer or None, logged messages)."""
    from ctypes import c_void_p

    from fmpy.fmi1 import calloc, free
    from fmpy.fmi2 import (FMU2Slave, fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE,
                           fmi2CallbackFunctions, fmi2CallbackLoggerTYPE)
    from fmus_for_tests.native import extracted

    md, unzip = extracted(name)
    messages = []
    logger = fmi2CallbackLoggerTYPE(lambda env, inst, status, cat, msg: messages.append((status, msg.decode())))
    cb = fmi2CallbackFunctions(logger=logger, allocateMemory=fmi2CallbackAllocateMemoryTYPE(calloc),
                               freeMemory=fmi2CallbackFreeMemoryTYPE(free))
    slave = FMU2Slave(guid=md.guid, unzipDirectory=unzip, modelIdentifier=name, instanceName="raw")
    f = slave.dll.fmi2Instantiate
    f.restype = c_void_p
    component = f(b"raw", fmu_type, (guid or md.guid).encode(), b"file:///", cb, 0, 0)
    if component:
        slave.dll.fmi2FreeInstance.argtypes = [c_void_p]
        slave.dll.fmi2FreeInstance(component)
    return component, messages


def test_wrong_guid_and_unknown_fmu_type_are_refused():
    component, messages = _instantiate_raw("upfc_pi_kvdc", guid="{00000000-0000-0000-0000-000000000000}")
    assert component is None and messages[-1][0] == ERROR and "GUID" in messages[-1][1]
    component, messages = _instantiate_raw("upfc_plant", fmu_type=2)  # neither ME (0) nor CS (1)
    assert component is None and messages[-1][0] == ERROR and "fmuType=2" in messages[-1][1]
    component, messages = _instantiate_raw("upfc_plant", fmu_type=0)  # fmi2ModelExchange: provided now
    assert component is not None and not messages
    component, messages = _instantiate_raw("upfc_plant")
    assert component is not None and messages == []


def test_unknown_log_category_is_refused(fmu):
    inst = fmu("upfc_pi_kvdc")
    inst.fmu.setDebugLogging(True, ["logEvents", "logStatusError"])
    _refused(inst, inst.fmu.setDebugLogging, True, ["logNothing"])
    _error_logged(inst, "logNothing")


def test_events_are_logged_only_when_asked(fmu):
    quiet = fmu("upfc_plant", "quiet")
    quiet.fmu.setDebugLogging(False, ["logEvents"])
    quiet.initialize()
    assert quiet.messages == []
    loud = fmu("upfc_plant", "loud")
    loud.initialize()  # conftest's FmuInstance instantiates with loggingOn=True
    assert [s for s, _ in loud.messages] == [0]


# ---- FMU state ---------------------------------------------------------------------------------------------

def _drive(inst, n, h=1e-3):
    outs = [v.name for v in inst.md.modelVariables if v.causality == "output"]
    ins = [v.name for v in inst.md.modelVariables if v.causality == "input"]
    rows = []
    for _ in range(n):
        inst.set(**{name: 0.01 * (1 + i) * (inst.time % 0.013) for i, name in enumerate(ins)})
        inst.step(h)
        rows.append(tuple(inst.get(*outs)))
    return rows


PARAMS = {"upfc_plant": {"pm_step_time": 0.05, "pm_step_size": 0.02, "fault_start": 0.0605,
                         "fault_duration": 0.01}}
CTRL_PARAMS = {"ref_step_time": 0.0505, "ref_step_size": 0.1}


@pytest.mark.parametrize("name", NATIVE)
def test_state_restore_is_bit_identical_also_in_another_instance(fmu, name):
    a = fmu(name, "a")
    a.initialize(**PARAMS.get(name, CTRL_PARAMS))
    _drive(a, 40)
    t1 = a.time
    state = a.fmu.getFMUstate()
    blob = a.fmu.serializeFMUstate(state)
    first = _drive(a, 60)  # across the events
    a.fmu.setFMUstate(state)
    a.time = t1
    assert _drive(a, 60) == first
    a.fmu.freeFMUstate(state)
    b = fmu(name, "b")
    b.initialize()  # default parameters: the state carries a's parameters, inputs, time and integrator state
    restored = b.fmu.deSerializeFMUstate(blob)
    b.fmu.setFMUstate(restored)
    b.time = t1
    assert _drive(b, 60) == first
    b.fmu.freeFMUstate(restored)


def test_state_of_another_fmu_is_refused(fmu):
    plant = fmu("upfc_plant")
    plant.initialize()
    blob = plant.fmu.serializeFMUstate(plant.fmu.getFMUstate())
    ctrl = fmu("upfc_pi_kvdc")
    ctrl.initialize()
    _refused(ctrl, ctrl.fmu.deSerializeFMUstate, blob)
    _error_logged(ctrl, "upfc_plant", "upfc_pi_kvdc")
    _refused(ctrl, ctrl.fmu.deSerializeFMUstate, bytes(16))
    ctrl.step(1e-3)  # still usable


def test_in_memory_state_of_another_fmu_of_the_same_size_is_refused(fmu):
    """Every PI controller has the same data size: the state names its FMU, so kvdc refuses kpe2's."""
    kpe2 = fmu("upfc_pi_kpe2")
    kpe2.initialize()
    kpe2.step(1e-3)
    kvdc = fmu("upfc_pi_kvdc")
    kvdc.initialize()
    kvdc.step(1e-3)
    state = kpe2.fmu.getFMUstate()
    try:
        _refused(kvdc, kvdc.fmu.setFMUstate, state)
        _error_logged(kvdc, "upfc_pi_kpe2", "upfc_pi_kvdc")
    finally:
        kpe2.fmu.freeFMUstate(state)
    kvdc.step(1e-3)  # still usable, with its own state


#: The state block's layout (fmus/native/src/fmi2_cs.c FmuState; in memory and serialised alike): a 184-byte header
#: with the FNV-1a checksum at byte 8 and the phase at byte 168, then the model's data.
HEADER, CHECKSUM_AT, PHASE_AT = 184, 8, 168


def _reseal(block: bytearray) -> bytes:
    """The block with its checksum recomputed (FNV-1a 64 of all bytes, the checksum's own counted as zero), as a
    crafted state would carry it."""
    import sys

    block[CHECKSUM_AT:CHECKSUM_AT + 8] = bytes(8)
    h = 0xCBF29CE484222325
    for b in block:
        h = ((h ^ b) * 0x100000001B3) & 0xFFFFFFFFFFFFFFFF
    block[CHECKSUM_AT:CHECKSUM_AT + 8] = h.to_bytes(8, sys.byteorder)
    return bytes(block)


def test_corrupt_or_crafted_state_is_refused_with_a_reason(fmu):
    """A state whose discretisation-cache counters are out of range (it crashed the next doStep), whose phase is no
    phase, or that is truncated: refused by fmi2DeSerializeFMUstate and, in memory, by fmi2SetFMUstate."""
    import ctypes
    import struct

    ctrl = fmu("upfc_pi_kvdc")
    ctrl.initialize()
    ctrl.step(1e-3)
    blob = ctrl.fmu.serializeFMUstate(ctrl.fmu.getFMUstate())
    order = np.atleast_2d(native_components(("pi",))["upfc_pi_kvdc"].matrices[0]).shape[0]
    at = HEADER + 8 * (4 + max(order, 1))  # controller_model.c ModelData: 4 doubles, x[n], then n_cached, next_slot
    assert struct.unpack_from("ii", blob, at) == (1, 0)  # one discretisation cached: the layout is as assumed
    crafted = bytearray(blob)
    struct.pack_into("ii", crafted, at, 100_000_000, 100_000_000)
    _refused(ctrl, ctrl.fmu.deSerializeFMUstate, bytes(crafted))
    _error_logged(ctrl, "checksum")
    _refused(ctrl, ctrl.fmu.deSerializeFMUstate, _reseal(crafted))
    _error_logged(ctrl, "cache")
    phase = bytearray(blob)
    struct.pack_into("i", phase, PHASE_AT, 12345)
    _refused(ctrl, ctrl.fmu.deSerializeFMUstate, _reseal(phase))
    _error_logged(ctrl, "phase")
    _refused(ctrl, ctrl.fmu.deSerializeFMUstate, blob[:-1])
    _error_logged(ctrl, "bytes")
    state = ctrl.fmu.getFMUstate()
    try:
        ctypes.memmove(state.value, _reseal(bytearray(crafted)), len(blob))
        _refused(ctrl, ctrl.fmu.setFMUstate, state)
        _error_logged(ctrl, "cache")
    finally:
        ctrl.fmu.freeFMUstate(state)
    restored = ctrl.fmu.deSerializeFMUstate(blob)  # the intact state still restores
    ctrl.fmu.setFMUstate(restored)
    ctrl.fmu.freeFMUstate(restored)
    ctrl.step(1e-3)


def test_state_restore_leaves_the_error_state(fmu):
    inst = fmu("upfc_plant")
    inst.initialize()
    state = inst.fmu.getFMUstate()
    inst.set(dmE=1e300)
    _refused(inst, inst.fmu.doStep, 0.0, 1e-3)
    inst.fmu.setFMUstate(state)  # back to before the failure: the run continues
    inst.step(1e-3)
    assert inst.get("dw") == 0.0


def test_null_arguments_are_errors_not_crashes(fmu):
    """Raw calls with NULL pointers (what a careless C master may pass) return fmi2Error and log why."""
    import ctypes

    inst = fmu("upfc_plant")
    inst.initialize()
    lib = ctypes.CDLL(inst.fmu.dll._name)  # own function objects: argtypes as declared here
    c, P, D = ctypes.c_void_p(inst.fmu.component), ctypes.c_void_p, ctypes.c_double
    vr = (ctypes.c_uint * 1)(inst.vars["topology"].valueReference)
    calls = [
        ("fmi2DoStep", [P, D, D, ctypes.c_int], (None, 0.0, 1e-3, 1)),
        ("fmi2GetReal", [P, P, ctypes.c_size_t, P], (c, None, 1, None)),
        ("fmi2SetReal", [P, P, ctypes.c_size_t, P], (c, None, 2, None)),
        ("fmi2SetString", [P, P, ctypes.c_size_t, P], (c, vr, 1, (ctypes.c_char_p * 1)(None))),
        ("fmi2GetFMUstate", [P, P], (c, None)),
        ("fmi2SetFMUstate", [P, P], (c, None)),
        ("fmi2SerializedFMUstateSize", [P, P, P], (c, None, None)),
        ("fmi2DeSerializeFMUstate", [P, P, ctypes.c_size_t, P], (c, None, 10, None)),
        ("fmi2SetDebugLogging", [P, ctypes.c_int, ctypes.c_size_t, P], (c, 1, 2, None)),
        ("fmi2GetRealStatus", [P, ctypes.c_int, P], (c, 2, None)),
    ]
    for name, argtypes, args in calls:
        f = getattr(lib, name)
        f.argtypes, f.restype = argtypes, ctypes.c_int
        n_logged = len(inst.messages)
        assert f(*args) == ERROR, name
        if args[0] is not None:
            assert len(inst.messages) > n_logged and inst.messages[-1][0] == ERROR, name
    lib.fmi2FreeInstance.argtypes = [P]
    lib.fmi2FreeInstance(None)  # a no-op
    inst.step(1e-3)  # the instance was never harmed
    assert inst.get("dw") == 0.0
