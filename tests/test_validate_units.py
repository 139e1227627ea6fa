"""``validate``'s connector-unit rule (fmus/validation.check_ssp), the same for FMI 2.0 and FMI 3.0 FMUs: a
connector without a unit has its FMU's (legal SSP 1.0) and passes; a connector naming another unit than the FMU
declares fails. The FMUs are modelDescription-only archives written here (check_ssp reads nothing else), with a
Real/Float64 input and output in metres."""
from __future__ import annotations

import zipfile
from pathlib import Path

import pytest

from fmus.validation import check_ssp
from fmus_for_tests.support import ssd_text, write_ssp

MD2 = """<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="m2" guid="{0000}" variableNamingConvention="structured">
  <CoSimulation modelIdentifier="m2"/>
  <UnitDefinitions><Unit name="m"><BaseUnit m="1"/></Unit></UnitDefinitions>
  <ModelVariables>
    <ScalarVariable name="u" valueReference="1" causality="input" variability="continuous"><Real start="0" unit="m"/></ScalarVariable>
    <ScalarVariable name="y" valueReference="2" causality="output" variability="continuous" initial="calculated"><Real unit="m"/></ScalarVariable>
  </ModelVariables>
  <ModelStructure><Outputs><Unknown index="2" dependencies="1"/></Outputs></ModelStructure>
</fmiModelDescription>
"""
MD3 = """<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="3.0" modelName="m3" instantiationToken="{0000}" variableNamingConvention="structured">
  <CoSimulation modelIdentifier="m3"/>
  <UnitDefinitions><Unit name="m"><BaseUnit m="1"/></Unit><Unit name="s"><BaseUnit s="1"/></Unit></UnitDefinitions>
  <ModelVariables>
    <Float64 name="u" valueReference="1" causality="input" start="0" unit="m"/>
    <Float64 name="y" valueReference="2" causality="output" unit="m"/>
    <Float64 name="time" valueReference="0" causality="independent" variability="continuous" unit="s"/>
  </ModelVariables>
  <ModelStructure><Output valueReference="2" dependencies="1"/></ModelStructure>
</fmiModelDescription>
"""


def _fmu(folder: Path, version: str) -> Path:
    path = folder / f"m{version[0]}.fmu"
    with zipfile.ZipFile(path, "w") as zf:
        zf.writestr("modelDescription.xml", MD2 if version == "2.0" else MD3)
    return path


def _ssp(tmp_path: Path, version: str, unit: str | None) -> Path:
    fmu = _fmu(tmp_path, version)
    conns = {"a": [("y", "output", "Real")], "b": [("u", "input", "Real")]}
    ssd = ssd_text({"a": fmu.name, "b": fmu.name}, [("a", "y", "b", "u")], connectors=conns, stop=1.0, step=0.1)
    if unit is not None:     # the output's connector names a unit (declared in the SSD's Units)
        ssd = ssd.replace('<ssd:Connector name="y" kind="output"><ssc:Real/>',
                          f'<ssd:Connector name="y" kind="output"><ssc:Real unit="{unit}"/>', 1)
        ssd = ssd.replace("  </ssd:System>", f'  </ssd:System>\n  <ssd:Units><ssc:Unit name="{unit}">'
                          '<ssc:BaseUnit m="1"/></ssc:Unit></ssd:Units>')
    return write_ssp(tmp_path / f"units{version[0]}.ssp", ssd, {fmu.name: fmu})


@pytest.mark.parametrize("version", ("2.0", "3.0"))
@pytest.mark.parametrize("unit, ok", ((None, True), ("m", True), ("mm", False)), ids=("absent", "same", "other"))
def test_a_connector_unit_is_checked_alike_for_fmi2_and_fmi3(tmp_path, version, unit, ok):
    passed, detail = check_ssp(_ssp(tmp_path, version, unit))
    assert passed is ok, detail


@pytest.mark.skipif(__import__("shutil").which("cc") is None, reason="needs a C compiler (cc)")
def test_libcosim_runs_an_fmi2_ssp_file_beside_an_fmi3_fmu(tmp_path):
    """The libcosim check skips an SSP file for the FMI 3.0 FMUs it holds, not for an FMI 3.0 FMU elsewhere in the
    folder (every FMI 2.0 system beside one was skipped as 'these are FMI 3.0'). The typed C test FMUs."""
    import sys

    sys.path.insert(0, str(Path(__file__).parent / "typed_fmus"))
    import build as typed_build  # tests/typed_fmus/build.py

    from fmus.validation import ssp_fmi_versions, validate_dir

    pytest.importorskip("libcosimpy")
    fmus = tmp_path / "fmus"
    fmus.mkdir()
    typed2, typed3 = typed_build.build_fmu(fmus, 2), typed_build.build_fmu(fmus, 3)
    folder = tmp_path / "folder"
    folder.mkdir()
    for version, fmu in (("2", typed2), ("3", typed3)):
        inputs = {"u_real": -0.5, "u_int": 7, "u_bool": False, "u_string": "in", "u_enum": 3}   # every input bound
        write_ssp(folder / f"sys{version}.ssp", ssd_text({"a": fmu.name}, parameters={"a": inputs}, stop=1.0,
                                                         step=0.1), {fmu.name: fmu})
    (folder / typed3.name).write_bytes(typed3.read_bytes())          # an FMI 3.0 FMU beside the SSP files
    assert ssp_fmi_versions(folder / "sys2.ssp") == {"2.0"} and ssp_fmi_versions(folder / "sys3.ssp") == {"3.0"}
    report = validate_dir(folder, libcosim=True)
    libcosim = {c.subject: c for c in report.checks if c.what == "libcosim"}
    # sys3.ssp is not run for its own FMI 3.0 FMUs; sys2.ssp not because it wires no study plant (the check follows
    # plant.Pe2, Vdc, dw), not because of the FMI 3.0 FMU beside it
    assert libcosim["sys3.ssp"].skipped and libcosim["sys3.ssp"].data["not_run"] == "fmi3"
    assert libcosim["sys2.ssp"].skipped and libcosim["sys2.ssp"].data["not_run"] == "no study plant"
