"""Every FMU passes FMPy's full validation and declares units, descriptions and feed-through honestly."""
import pytest
from fmpy import read_model_description
from fmpy.validation import validate_fmu

from controllers.definitions import controller_set

from controllers.definitions import available_sets
from fmus.components import components_for

FMUS = sorted(components_for(available_sets()))  # every FMU of every available set


@pytest.mark.parametrize("name", FMUS)
def test_fmpy_validation_finds_no_problem(built_fmus, name):
    assert validate_fmu(str(built_fmus / f"{name}.fmu")) == []


@pytest.mark.parametrize("name", FMUS)
def test_every_variable_has_description_and_every_real_a_unit(built_fmus, name):
    md = read_model_description(str(built_fmus / f"{name}.fmu"))
    assert md.description and md.defaultExperiment is not None
    assert md.coSimulation.canGetAndSetFMUstate and md.coSimulation.canSerializeFMUstate
    for v in md.modelVariables:
        assert v.description, v.name
        if v.type == "Real":
            assert v.unit in {u.name for u in md.unitDefinitions}, v.name


def _deps(md):
    return {u.variable.name: sorted(d.name for d in u.dependencies) for u in md.outputs}


@pytest.mark.parametrize("set_name,slot", [("published", "kpe2"), ("published", "kvdc"), ("pi", "kpe2"),
                                           ("pi", "kvdc"), ("pi", "damping")])
def test_controller_feedthrough_matches_its_d_term(built_fmus, set_name, slot):
    name = "upfc_damping" if slot == "damping" else f"upfc_{set_name}_{slot}"
    md = read_model_description(str(built_fmus / f"{name}.fmu"))
    biproper = controller_set(set_name)[slot].biproper
    assert _deps(md)["y"] == (["u"] if biproper else [])
    assert slot != "kvdc" or set_name != "published" or not biproper  # Kvdc printed is strictly proper


def test_plant_feedthrough_pe2_depends_on_inputs_states_do_not(built_fmus):
    md = read_model_description(str(built_fmus / "upfc_plant.fmu"))
    deps = _deps(md)
    inputs = sorted(["dmE", "ddeltaE", "dmB_kpe2", "dmB_damping", "ddeltaB"])
    for name in ("Pe2", "dPe2", "Pe", "Vt"):
        assert deps[name] == inputs
    for name in ("dw", "delta", "Vdc", "dVdc"):
        assert deps[name] == []
    assert {v.name for v in md.modelVariables if v.causality == "input"} == set(inputs)
    units = {v.name: v.unit for v in md.modelVariables}
    assert units["ddeltaE"] == "rad" and units["delta"] == "rad" and units["fault_start"] == "s"


@pytest.mark.parametrize("name", ["upfc_plant", "upfc_pi_kpe2"])
def test_fmu_carries_its_documentation(built_fmus, name):
    import zipfile

    with zipfile.ZipFile(built_fmus / f"{name}.fmu") as zf:
        page = zf.read("documentation/index.html").decode()
        names = set(zf.namelist())
    assert "<code>Pe2</code>" in page or "<code>y</code>" in page
    scripts = [n for n in names if n.startswith(f"resources/{name}_") and n.endswith(".py")]
    packages = {n.split("/")[1] for n in names if n.startswith("resources/upfc_rt_")}
    assert len(scripts) == 1 and len(packages) == 1
    pkg = packages.pop()
    assert f"resources/{pkg}/fmu_base.py" in names
    assert (f"resources/{pkg}/physics/model.py" in names) == (name == "upfc_plant")
    assert (f"resources/{pkg}/lti_kernel.py" in names) == (name != "upfc_plant")
