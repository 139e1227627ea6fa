"""Issue 13, defect 4: the SSP reader never accepts a file unchecked: the schema must load, referenced .ssv
parameter files are checked against the SSP 1.0 ParameterValues schema, and the zip-slip check counts path
components (a sibling folder whose name starts with the extraction folder's is outside it)."""
from __future__ import annotations

import zipfile

import pytest

from cosim.master import ssp
from cosim.master.errors import CosimError
from fmus_for_tests.support import lag_fmu  # noqa: F401

SSD = """<?xml version="1.0" encoding="UTF-8"?>
<ssd:SystemStructureDescription xmlns:ssc="http://ssp-standard.org/SSP1/SystemStructureCommon"
  xmlns:ssd="http://ssp-standard.org/SSP1/SystemStructureDescription" version="1.0" name="one">
  <ssd:System name="one"><ssd:Elements>
    <ssd:Component name="a" source="lag.fmu" type="application/x-fmu-sharedlibrary">
      <ssd:ParameterBindings><ssd:ParameterBinding source="a.ssv"/></ssd:ParameterBindings>
    </ssd:Component>
  </ssd:Elements></ssd:System>
  <ssd:DefaultExperiment startTime="0.0" stopTime="0.1"/>
</ssd:SystemStructureDescription>
"""
SSV = """<?xml version="1.0" encoding="UTF-8"?>
<ssv:ParameterSet xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues"{attrs}>
  <ssv:Parameters>
    <ssv:Parameter name="u"><ssv:Real value="0.5"/></ssv:Parameter>
    <ssv:Parameter name="mode"><ssv:Integer value="0"/></ssv:Parameter>
  </ssv:Parameters>
</ssv:ParameterSet>
"""


def _ssp(path, lag_fmu, ssv_attrs):
    with zipfile.ZipFile(path, "w") as zf:
        zf.writestr("SystemStructure.ssd", SSD)
        zf.writestr("a.ssv", SSV.format(attrs=ssv_attrs))
        zf.write(lag_fmu, "lag.fmu")
    return path


def test_a_valid_ssv_file_is_read(lag_fmu, tmp_path):
    system = ssp.read_system(_ssp(tmp_path / "ok.ssp", lag_fmu, ' version="1.0" name="a"'))
    assert system.start_values["a"] == {"u": 0.5, "mode": 0}


def test_an_ssv_file_that_breaks_the_schema_is_refused(lag_fmu, tmp_path):
    # version and name are required attributes of ssv:ParameterSet; the reader itself does not need them
    path = _ssp(tmp_path / "bad.ssp", lag_fmu, "")
    with pytest.raises(CosimError, match="a.ssv") as info:
        ssp.read_system(path)
    assert "\n" not in str(info.value) and str(path) in str(info.value)


def test_a_schema_that_cannot_load_is_an_error_not_a_skip(tmp_path):
    with pytest.raises(CosimError, match="SystemStructureDescription.xsd"):
        ssp._schema("SystemStructureDescription.xsd", folder=tmp_path)   # an empty folder: no schema there


@pytest.mark.parametrize("member", ["../x2/evil.txt",      # 'x2' starts with 'x' as a string, yet is outside
                                    "../evil.txt", "a/../../evil.txt", "/etc/evil.txt", "..\\evil.txt",
                                    "C:/evil.txt", "a/./../../x/evil.txt"])
def test_zip_slip_counts_path_components(member):
    assert ssp.escaping_member(["SystemStructure.ssd", member, "later.txt"]) == member


@pytest.mark.parametrize("member", ["a/../b/ok.txt", "resources/model.fmu", "./a/ok.txt", "a//b/ok.txt",
                                    "..a/ok.txt", "a/b/../../ok.txt"])
def test_members_inside_the_archive_are_not_zip_slip(member):
    assert ssp.escaping_member(["SystemStructure.ssd", member]) is None


def test_an_archive_with_a_member_outside_is_refused_and_nothing_is_written(tmp_path):
    archive = tmp_path / "a" / "zipslip.ssp"
    archive.parent.mkdir()
    with zipfile.ZipFile(archive, "w") as zf:
        zf.writestr("SystemStructure.ssd", SSD)
        zf.writestr("../../evil.txt", "outside")
    with pytest.raises(CosimError) as err:
        ssp.read_system(archive)
    assert "../../evil.txt" in str(err.value) and str(err.value.file) == str(archive)
    assert not (tmp_path / "evil.txt").exists() and not (tmp_path.parent / "evil.txt").exists()
