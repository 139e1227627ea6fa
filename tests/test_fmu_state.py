"""FMU state (get/set and serialisation) restores everything; two instances of one FMU stay independent."""
import pytest

from controllers.definitions import available_sets
from fmus.components import components_for

FMUS = sorted(components_for(available_sets()))  # every FMU of every available set
PARAMS = {"upfc_plant": {"pm_step_time": 0.05, "pm_step_size": 0.02}}
CTRL_PARAMS = {"ref_step_time": 0.05, "ref_step_size": 0.1}


def _drive(inst, n, h=1e-3):
    """n steps with time-varying inputs; returns every output after every step."""
    outs = [v.name for v in inst.md.modelVariables if v.causality == "output"]
    ins = [v.name for v in inst.md.modelVariables if v.causality == "input"]
    rows = []
    for _ in range(n):
        inst.set(**{name: 0.01 * (1 + i) * (inst.time % 0.013) for i, name in enumerate(ins)})
        inst.step(h)
        rows.append(tuple(inst.get(*outs)))
    return rows


@pytest.mark.parametrize("name", FMUS)
def test_get_set_state_reruns_bit_identically(open_fmu, name):
    inst = open_fmu(name)
    inst.initialize(**PARAMS.get(name, CTRL_PARAMS))
    _drive(inst, 40)  # to t1 = 0.04 s (before the scenario event at 0.05 s)
    t1 = inst.time
    state = inst.fmu.getFMUstate()
    first = _drive(inst, 60)  # to t2, across the event
    inst.fmu.setFMUstate(state)
    inst.time = t1
    second = _drive(inst, 60)
    assert first == second  # bit-identical, every output at every step
    inst.fmu.freeFMUstate(state)


@pytest.mark.parametrize("name", ["upfc_plant", "upfc_published_kvdc", "upfc_damping"])
def test_serialized_state_restores_in_a_fresh_instance(open_fmu, name):
    a = open_fmu(name, "a")
    a.initialize(**PARAMS.get(name, CTRL_PARAMS))
    _drive(a, 30)
    blob = a.fmu.serializeFMUstate(a.fmu.getFMUstate())
    t_saved = a.time
    expected = _drive(a, 50)
    b = open_fmu(name, "b")
    b.initialize()  # default parameters: the state carries a's parameters and integrator state
    state = b.fmu.deSerializeFMUstate(blob)
    b.fmu.setFMUstate(state)
    b.time = t_saved
    assert _drive(b, 50) == expected


def test_two_plant_instances_are_independent(open_fmu):
    a, b = open_fmu("upfc_plant", "a"), open_fmu("upfc_plant", "b")
    a.initialize(pm_step_time=0.01, pm_step_size=0.05)
    b.initialize(load=1)
    ya, yb = [], []
    for _ in range(200):
        a.step(1e-3)
        b.step(1e-3)
        ya.append(a.get("dw", "Pe"))
        yb.append(b.get("dw", "Pe"))
    assert ya[-1][0] > 1e-4  # a accelerates after its Pm step
    # b sits at the heavy steady state: dw stays at the operating point's rounding, Pe at the solve's xtol 1e-13
    # times O(1) sensitivities (test_plant) plus its drift over the run
    assert abs(yb[-1][0]) < 1e-12 and abs(yb[-1][1] - 1.125) < 1e-9
    alone = open_fmu("upfc_plant", "c")
    alone.initialize(pm_step_time=0.01, pm_step_size=0.05)
    for _ in range(200):
        alone.step(1e-3)
    assert alone.get("dw", "Pe") == ya[-1]  # b's presence changed nothing in a


def test_two_controller_instances_are_independent(open_fmu):
    a, b = open_fmu("upfc_pi_kpe2", "a"), open_fmu("upfc_pi_kpe2", "b")
    a.initialize(ref_step_time=0.0, ref_step_size=0.1)
    b.initialize(ref_step_time=0.0, ref_step_size=-0.3)
    for _ in range(100):
        a.step(1e-3)
        b.step(1e-3)
    ya, yb = a.get("y"), b.get("y")
    # K = -(0.5385 + 1.8259/s) on a constant error r: y(t) = -(0.5385 + 1.8259 t) r; the integrator sums 100
    # exact-ZOH steps of h r: ~100 eps relative, 1e-12 bounds it
    assert ya == pytest.approx(-(0.5385 + 1.8259 * 0.1) * 0.1, rel=1e-12)
    assert yb == pytest.approx(-(0.5385 + 1.8259 * 0.1) * -0.3, rel=1e-12)
