"""SSP 1.0 reading and the validated system structure: what is read, and every bad input refused in one line
naming the file, the component and the variable."""
import shutil
import zipfile

import pytest

from cosim.master.errors import CosimError
from cosim.master.ssp import read_structure, read_system
from fmus_for_tests.support import (LAG_CONNECTORS, LOOP, LOOP_CONNECTIONS, lag_fmu, loop_ssp,  # noqa: F401
                                    ssd_text, write_ssd_folder, write_ssp)


def _ssp(tmp_path, lag_fmu, name="x.ssp", components=None, connections=LOOP_CONNECTIONS, parameters=LOOP, **kw):
    components = components or {"a": "resources/lag.fmu", "b": "resources/lag.fmu"}
    return write_ssp(tmp_path / name, ssd_text(components, connections, parameters=parameters, **kw),
                     {"resources/lag.fmu": lag_fmu})


def _error(path) -> str:
    with pytest.raises(CosimError) as info:
        read_system(path)
    message = str(info.value)
    assert "\n" not in message
    return message


def test_reads_components_connections_bindings_and_experiment(loop_ssp):
    system = read_system(loop_ssp)
    assert system.component_names == ("a", "b")
    assert [str(c) for c in system.connections] == ["a.y -> b.u", "b.y -> a.u"]
    assert dict(system.start_values["a"]) == {**LOOP["a"]}
    assert isinstance(system.start_values["a"]["mode"], int) and isinstance(system.start_values["a"]["T"], float)
    st = system.structure
    assert (st.start_time, st.stop_time, st.step_size) == (0.0, 2.0, 0.01)
    assert system.interfaces["a"].feedthrough["y"] == {"u", "mode"}  # no dependencies declared: all inputs
    assert system.interfaces["a"].can_get_and_set_state


def test_folder_ssd_file_and_archive_read_alike(tmp_path, lag_fmu):
    ssd = ssd_text({"a": "lag.fmu", "b": "lag.fmu"}, LOOP_CONNECTIONS, parameters=LOOP)
    folder = write_ssd_folder(tmp_path / "unpacked", ssd, {"lag.fmu": lag_fmu})
    archive = write_ssp(tmp_path / "packed.ssp", ssd, {"lag.fmu": lag_fmu})
    a, b, c = read_system(folder), read_system(folder / "SystemStructure.ssd"), read_system(archive)
    assert a.start_values == b.start_values == c.start_values
    assert a.connections == b.connections == c.connections


def test_archive_may_reference_fmus_beside_it(tmp_path, lag_fmu):
    shutil.copy(lag_fmu, tmp_path / "lag.fmu")
    ssp = write_ssp(tmp_path / "ref.ssp", ssd_text({"a": "lag.fmu", "b": "lag.fmu"}, LOOP_CONNECTIONS,
                                                    parameters=LOOP), {})
    assert read_system(ssp).interfaces["a"].path == (tmp_path / "lag.fmu").resolve()


def test_parameter_file_and_system_level_bindings(tmp_path, lag_fmu):
    ssv = ('<?xml version="1.0"?><ssv:ParameterSet xmlns:ssv="http://ssp-standard.org/SSP1/'
           'SystemStructureParameterValues" version="1.0" name="p"><ssv:Parameters>'
           '<ssv:Parameter name="T"><ssv:Real value="0.25"/></ssv:Parameter></ssv:Parameters></ssv:ParameterSet>')
    ssd = ssd_text({"a": "lag.fmu", "b": "lag.fmu"}, LOOP_CONNECTIONS, parameters=LOOP)
    head, tail = ssd.split('<ssd:Component name="b"', 1)
    tail = tail.replace("</ssd:ParameterBinding></ssd:ParameterBindings>",
                        '</ssd:ParameterBinding><ssd:ParameterBinding source="b.ssv"/></ssd:ParameterBindings>', 1)
    ssd = head + '<ssd:Component name="b"' + tail
    system_binding = ('<ssd:ParameterBindings><ssd:ParameterBinding><ssd:ParameterValues><ssv:ParameterSet '
                      'version="1.0" name="s"><ssv:Parameters><ssv:Parameter name="a.K"><ssv:Real value="3.5"/>'
                      '</ssv:Parameter></ssv:Parameters></ssv:ParameterSet></ssd:ParameterValues>'
                      '</ssd:ParameterBinding></ssd:ParameterBindings>')
    ssd = ssd.replace('<ssd:System name="test">', '<ssd:System name="test">' + system_binding, 1)
    folder = write_ssd_folder(tmp_path / "f", ssd, {"lag.fmu": lag_fmu})
    (folder / "b.ssv").write_text(ssv)
    system = read_system(folder)
    assert system.start_values["a"]["K"] == 3.5
    assert system.start_values["b"]["T"] == 0.25


def test_malformed_xml(tmp_path, lag_fmu):
    ssp = tmp_path / "broken.ssp"
    with zipfile.ZipFile(ssp, "w") as zf:
        zf.writestr("SystemStructure.ssd", "<ssd:SystemStructureDescription version='1.0'><unclosed>")
    message = _error(ssp)
    assert str(ssp) in message and "malformed" in message


def test_schema_violation_names_the_line(tmp_path, lag_fmu):
    ssd = ssd_text({"a": "lag.fmu", "b": "lag.fmu"}, LOOP_CONNECTIONS, parameters=LOOP)
    ssd = ssd.replace('startConnector="y" endElement="b"', 'endElement="b"', 1)  # startConnector is required
    folder = write_ssd_folder(tmp_path / "f", ssd, {"lag.fmu": lag_fmu})
    message = _error(folder)
    assert "SSP 1.0 schema" in message and "line" in message and "startConnector" in message


def test_not_an_archive_and_missing_file(tmp_path):
    bad = tmp_path / "x.ssp"
    bad.write_text("not a zip")
    assert "not an SSP archive" in _error(bad)
    assert "not found" in _error(tmp_path / "missing.ssp")


def test_missing_fmu(tmp_path, lag_fmu):
    ssp = write_ssp(tmp_path / "x.ssp", ssd_text({"a": "resources/nope.fmu"}, (), parameters={"a": LOOP["a"]}), {})
    message = _error(ssp)
    assert "component 'a'" in message and "nope.fmu" in message and "not found" in message


def test_connection_to_a_variable_that_does_not_exist(tmp_path, lag_fmu):
    message = _error(_ssp(tmp_path, lag_fmu, connections=[("a", "y", "b", "uu"), ("b", "y", "a", "u")]))
    assert str(tmp_path / "x.ssp") in message
    assert "a.y -> b.uu" in message and "component 'b'" in message and "'uu'" in message


def test_connection_to_a_component_that_does_not_exist(tmp_path, lag_fmu):
    message = _error(_ssp(tmp_path, lag_fmu, connections=[("a", "y", "c", "u"), ("b", "y", "a", "u")]))
    assert "no component named 'c'" in message


def test_input_left_unconnected(tmp_path, lag_fmu):
    message = _error(_ssp(tmp_path, lag_fmu, connections=[("b", "y", "a", "u")]))
    assert "input b.u is neither connected nor given a value" in message


def test_type_mismatch(tmp_path, lag_fmu):
    params = {"a": dict(LOOP["a"]), "b": {k: v for k, v in LOOP["b"].items() if k != "mode"}}
    conns = LOOP_CONNECTIONS + [("a", "y", "b", "mode")]
    message = _error(_ssp(tmp_path, lag_fmu, connections=conns, parameters=params))
    assert "type mismatch" in message and "a.y is Real" in message and "b.mode is Integer" in message


@pytest.mark.parametrize("connection, wrong", [(("a", "u", "b", "u"), "a.u has causality input"),
                                               (("a", "y", "b", "y"), "b.y has causality output"),
                                               (("a", "T", "b", "u"), "a.T has causality parameter")])
def test_causality_mismatch(tmp_path, lag_fmu, connection, wrong):
    message = _error(_ssp(tmp_path, lag_fmu, connections=[connection, ("b", "y", "a", "u")]))
    assert wrong in message


def test_input_driven_twice(tmp_path, lag_fmu):
    message = _error(_ssp(tmp_path, lag_fmu, connections=LOOP_CONNECTIONS + [("a", "y", "a", "u")]))
    assert "input a.u is already driven by b.y -> a.u" in message


def test_binding_errors(tmp_path, lag_fmu):
    bad_name = {"a": {**LOOP["a"], "Tx": 1.0}, "b": LOOP["b"]}
    assert "'Tx'" in _error(_ssp(tmp_path, lag_fmu, "n.ssp", parameters=bad_name))
    bad_type = {"a": {**LOOP["a"], "mode": 1.5}, "b": LOOP["b"]}
    assert "bound as Real but the FMU declares it Integer" in _error(_ssp(tmp_path, lag_fmu, "t.ssp",
                                                                         parameters=bad_type))
    to_output = {"a": {**LOOP["a"], "y": 1.0}, "b": LOOP["b"]}
    assert "causality output" in _error(_ssp(tmp_path, lag_fmu, "o.ssp", parameters=to_output))


def test_declared_connector_must_match_the_fmu(tmp_path, lag_fmu):
    wrong_kind = {"a": [("u", "output", "Real")]}
    assert "declared output but the FMU's variable has causality input" in _error(
        _ssp(tmp_path, lag_fmu, "k.ssp", connectors=wrong_kind))
    wrong_type = {"a": [("u", "input", "Integer")]}
    assert "declared Integer but the FMU's variable is Real" in _error(
        _ssp(tmp_path, lag_fmu, "t.ssp", connectors=wrong_type))


def test_unsupported_features_are_refused_not_ignored(tmp_path, lag_fmu):
    ssd = ssd_text({"a": "lag.fmu", "b": "lag.fmu"}, LOOP_CONNECTIONS, parameters=LOOP)
    nested = ssd.replace("    </ssd:Elements>", '      <ssd:System name="inner"/>\n    </ssd:Elements>', 1)
    assert "nested systems are not supported" in _error(write_ssd_folder(tmp_path / "n", nested,
                                                                        {"lag.fmu": lag_fmu}))
    version = ssd.replace('version="1.0" name="test"', 'version="2.0" name="test"', 1)
    assert "SSP version '2.0' is not supported" in _error(write_ssd_folder(tmp_path / "v", version,
                                                                          {"lag.fmu": lag_fmu}))


def test_structure_can_be_read_without_fmus(tmp_path):
    ssp = write_ssp(tmp_path / "x.ssp", ssd_text({"a": "resources/none.fmu"}, (), stop=3.0), {})
    st = read_structure(ssp)
    assert st.components[0].name == "a" and st.stop_time == 3.0


def test_study_sets_validate(built_fmus):
    from controllers.definitions import available_sets

    for name in available_sets():
        system = read_system(built_fmus / f"{name}.ssp")
        assert system.component_names == ("plant", "kpe2", "kvdc", "damping")
        assert system.interfaces["plant"].feedthrough["dPe2"] >= {"dmB_kpe2", "dmB_damping"}
        assert system.interfaces["plant"].feedthrough["dw"] == frozenset()
