"""Impossible parameters and bad communication steps: an error status with a logged reason, never a crash."""
import math

import pytest
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import fmi2Discard


def _step_fails(inst, h):
    with pytest.raises(FMICallException) as info:
        inst.fmu.doStep(currentCommunicationPoint=inst.time, communicationStepSize=h)
    return info.value.status


@pytest.mark.parametrize("params,reason", [
    ({"x_tl": -0.1}, "x_tl"),                                   # a negative reactance
    ({"load": 3, "P": 4.0, "Q": 0.2, "Vt0": 1.032}, "steady"),  # a loading with no steady state
    ({"load": 7}, "load=7"),
    ({"substeps": 0}, "substeps"),
    ({"substeps": 100_001}, "substeps"),                          # bounded, as in the native kind
    ({"max_internal_step": 1e-300}, "max_internal_step"),
    ({"linear": True, "fault_duration": 0.01}, "fault"),
    ({"fault_duration": -1.0}, "fault_duration"),
])
def test_impossible_plant_parameter_is_refused_with_reason(open_fmu, params, reason):
    inst = open_fmu("upfc_plant")
    inst.initialize(**params)  # the FMI calls themselves succeed; the reason is logged with status Error
    errors = inst.errors()
    assert errors and reason.lower() in errors[0].lower(), inst.messages
    assert _step_fails(inst, 1e-3) == fmi2Discard
    assert "refused" in inst.errors()[-1]
    assert math.isnan(inst.get("Pe2"))
    inst.free()  # and the host process is still alive to free it


def test_no_steady_state_reason_names_the_loading(open_fmu):
    inst = open_fmu("upfc_plant")
    inst.initialize(load=3, P=4.0, Q=0.2, Vt0=1.032)
    assert "P=4" in inst.errors()[0] or "4.0" in inst.errors()[0]


@pytest.mark.parametrize("name", ["upfc_plant", "upfc_pi_kpe2", "upfc_damping"])
@pytest.mark.parametrize("h", [0.0, -1e-3, float("nan"), float("inf")])
def test_bad_communication_step_is_refused_and_the_fmu_goes_on(open_fmu, name, h):
    inst = open_fmu(name)
    inst.initialize()
    inst.step(1e-3)
    assert _step_fails(inst, h) == fmi2Discard
    assert "communication step" in inst.errors()[-1]
    inst.fmu.doStep(currentCommunicationPoint=inst.time, communicationStepSize=1e-3)  # a good step still works
    assert all(math.isfinite(v) for v in inst.get(*[v.name for v in inst.md.modelVariables
                                                    if v.causality == "output"]))


def test_non_finite_controller_parameter_is_refused(open_fmu):
    inst = open_fmu("upfc_published_kpe2")
    inst.initialize(ref_step_size=float("nan"))
    assert "ref_step_size" in inst.errors()[0]
    assert _step_fails(inst, 1e-3) == fmi2Discard


def test_nan_input_fails_the_step_with_reason(open_fmu):
    inst = open_fmu("upfc_plant")
    inst.initialize()
    inst.set(dmB_kpe2=float("nan"))
    assert _step_fails(inst, 1e-3) == fmi2Discard
    assert "non-finite input" in inst.errors()[-1]


def test_fixed_parameter_set_after_initialisation_is_ignored_with_a_warning(open_fmu):
    inst = open_fmu("upfc_plant")
    inst.initialize()
    inst.set(x_tl=-5.0)
    assert any(s == 1 and "fixed after initialisation" in m for s, m in inst.messages)
    inst.step(1e-3)
    assert inst.get("x_tl") == 1.3 and inst.errors() == []
