"""The FMI 3.0 native FMUs (the native-fmi3 kind: fmus/native/src/fmi3.c over the same model code as FMI 2.0).

Co-Simulation: each FMI 3.0 FMU equals its FMI 2.0 twin on the twin's cross-check inputs, both run by FMPy's
simulate_fmu (the same C model compiled by the same compiler: equal to rounding, 1e-12 of the signal's size), and
passes FMPy's validate_fmu. As a strict FMI 3.0 importer sees it: a call out of order, a communication point that
does not continue the last one, another FMU's (or the FMI 2.0 twin's) state and a NaN input are each fmi3Error with
a logged reason; fmi3DoStep answers eventHandlingNeeded / terminateSimulation / earlyReturn = false and the
lastSuccessfulTime it reached; several instances live side by side.
"""
import math

import numpy as np
import pytest
from fmpy.fmi1 import FMICallException

from controllers.definitions import available_sets
from fmus.native.build import native_components
from conftest import freed_after
from fmus_for_tests.native import Fmu3Instance, native_dir, open_native

NATIVE = sorted(native_components(available_sets()))
ERROR = 3
#: Equality of the twins: the same C model under two thin layers, compiled alike; rounding would show as a few ulps.
TWIN_RTOL = 1e-12


@pytest.fixture
def fmu3():
    yield from freed_after(Fmu3Instance)


def _refused(inst, call, *args, words=(), **kwargs):
    """``call`` raises fmi3Error, and the last error logged names each of ``words``."""
    with pytest.raises(FMICallException) as info:
        call(*args, **kwargs)
    assert info.value.status == ERROR
    errors = inst.errors()
    assert errors and all(w in errors[-1] for w in words), (words, errors[-1:])
    return errors[-1]


@pytest.mark.parametrize("name", NATIVE)
def test_fmi3_equals_its_fmi2_twin_on_the_cross_check_inputs(name):
    from fmpy.validation import validate_fmu

    from fmus.validation import run_cross_check

    fmi2, fmi3 = native_dir() / f"{name}.fmu", native_dir("3.0") / f"{name}.fmu"
    assert validate_fmu(str(fmi3)) == []
    r2, ref, _ = run_cross_check(fmi2)
    r3, _, _ = run_cross_check(fmi3, data=fmi2)
    assert len(r3) == len(r2) == len(ref) and np.array_equal(r3["time"], r2["time"])
    for signal in ref.dtype.names[1:]:
        scale = max(1.0, float(np.max(np.abs(r2[signal]))))
        assert np.max(np.abs(r3[signal] - r2[signal])) <= TWIN_RTOL * scale, signal


def test_model_description_is_the_fmi2_ones_plus_time():
    from fmpy import read_model_description

    for name in ("upfc_plant", "upfc_pi_kpe2"):
        md2 = read_model_description(str(native_dir() / f"{name}.fmu"))
        md3 = read_model_description(str(native_dir("3.0") / f"{name}.fmu"))
        types = {"Real": "Float64", "Integer": "Int32", "Boolean": "Boolean", "String": "String"}
        key2 = [(v.name, v.valueReference, types[v.type], v.causality, v.unit) for v in md2.modelVariables]
        key3 = [(v.name, v.valueReference, v.type, v.causality, v.unit) for v in md3.modelVariables]
        assert key3 == key2 + [("time", len(key2), "Float64", "independent", "s")]
        assert md3.coSimulation is not None and md3.modelExchange is not None
        assert md3.guid != md2.guid
        assert len(md3.derivatives) == len(md2.derivatives) > 0
        deps = lambda md: {u.variable.name: sorted(d.name for d in u.dependencies) for u in md.outputs}  # noqa
        assert deps(md3) == deps(md2)


def test_binaries_are_under_the_fmi3_platform_tuple():
    import zipfile

    from fmpy import platform_tuple

    names = zipfile.ZipFile(native_dir("3.0") / "upfc_plant.fmu").namelist()
    assert f"binaries/{platform_tuple}/upfc_plant.so" in names
    assert not any(n.startswith("binaries/linux64") for n in names)
    assert "sources/buildDescription.xml" in names and "sources/fmi3Functions.h" in names


def test_do_step_answers_its_flags_across_the_reference_step(fmu3):
    inst = fmu3("upfc_pi_kpe2")
    inst.initialize(ref_step_time=0.0505, ref_step_size=0.1)   # inside a step: split there, no event mode
    for k in range(100):
        event, terminate, early, last = inst.step(1e-3)
        assert (event, terminate, early) == (False, False, False)
        assert last == pytest.approx((k + 1) * 1e-3, abs=1e-15)
    assert inst.get("r") == 0.1 and inst.get("y") != 0.0


def test_calls_out_of_order_are_refused_with_a_reason(fmu3):
    inst = fmu3("upfc_pi_kvdc")
    _refused(inst, inst.get, "y", words=("fmi3GetFloat64", "Instantiated"))
    _refused(inst, inst.fmu.doStep, 0.0, 1e-3, words=("fmi3DoStep", "Instantiated"))
    inst.initialize()
    _refused(inst, inst.set, ref_step_time=2.0, words=("ref_step_time", "fixed parameter"))
    _refused(inst, inst.set, y=1.0, words=("y", "output"))
    _refused(inst, inst.fmu.fmi3EnterContinuousTimeMode, inst.fmu.component, words=("Co-Simulation",))
    _refused(inst, inst.fmu.getInt32, [0], words=("ref_step_time", "Float64", "not a Int32"))
    inst.step(1e-3)
    inst.fmu.terminate()
    _refused(inst, inst.fmu.doStep, 1e-3, 1e-3, words=("fmi3DoStep", "Terminated"))
    assert inst.get("y") == inst.get("y")   # getters stay allowed after terminate


def test_a_communication_point_that_does_not_continue_is_refused(fmu3):
    inst = fmu3("upfc_plant")
    inst.initialize(pm_step_time=0.0, pm_step_size=0.05)
    inst.step(1e-3)
    _refused(inst, inst.fmu.doStep, 0.5, 1e-3, words=("currentCommunicationPoint=0.5", "does not continue"))
    # the error state: no further step, but the outputs of the last good step are still there
    _refused(inst, inst.fmu.doStep, 1e-3, 1e-3, words=("fmi3DoStep", "error"))
    assert math.isfinite(inst.get("dw")) and inst.get("dw") > 0.0


@pytest.mark.parametrize("name,variable", [("upfc_plant", "dmE"), ("upfc_damping", "u")])
def test_nan_input_is_refused(fmu3, name, variable):
    inst = fmu3(name)
    inst.initialize()
    _refused(inst, inst.set, **{variable: float("nan")}, words=(variable, "not finite"))


def test_state_of_another_fmu_or_of_the_fmi2_twin_is_refused(fmu3):
    kpe2, kvdc = fmu3("upfc_pi_kpe2"), fmu3("upfc_pi_kvdc")
    for inst in (kpe2, kvdc):
        inst.initialize()
        inst.step(1e-3)
    other = kvdc.fmu.serializeFMUState(kvdc.fmu.getFMUState())
    _refused(kpe2, kpe2.fmu.deserializeFMUState, other, words=("state of FMU upfc_pi_kvdc", "not of upfc_pi_kpe2"))
    twin = open_native("upfc_pi_kpe2")     # the FMI 2.0 twin: the same model data, another FMI version
    try:
        twin.initialize()
        fmi2_state = twin.fmu.serializeFMUstate(twin.fmu.getFMUstate())
    finally:
        twin.free()
    _refused(kpe2, kpe2.fmu.deserializeFMUState, fmi2_state, words=("FMI 2.0 state", "FMI 3.0"))
    _refused(kpe2, kpe2.fmu.deserializeFMUState, fmi2_state[:100], words=("100 bytes",))


def test_several_instances_and_a_restored_state_run_bit_identically(fmu3):
    a, b, c = fmu3("upfc_plant", "a"), fmu3("upfc_plant", "b"), fmu3("upfc_plant", "c")
    a.initialize(pm_step_time=0.02, pm_step_size=0.05)
    b.initialize(fault_start=0.01, fault_duration=0.01)
    c.initialize(pm_step_time=0.02, pm_step_size=0.05)
    for _ in range(20):                 # a and b interleaved: nothing shared between instances
        a.step(1e-3)
        b.step(1e-3)
    saved, t_saved = a.fmu.serializeFMUState(a.fmu.getFMUState()), a.time
    for _ in range(20):
        a.step(1e-3)
    end_a = a.get("dw", "Pe2", "delta")
    for _ in range(40):
        c.step(1e-3)
    assert c.get("dw", "Pe2", "delta") == end_a        # a's run is c's, undisturbed by b
    assert b.get("dw") != end_a[0]
    b.fmu.setFMUState(b.fmu.deserializeFMUState(saved))   # a's state, restored in b: b continues as a did
    b.time = t_saved                    # the communication point a had (the sum of its steps)
    for _ in range(20):
        b.step(1e-3)
    assert b.get("dw", "Pe2", "delta") == end_a
