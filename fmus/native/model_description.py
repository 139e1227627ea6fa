"""modelDescription.xml (FMI 2.0 Co-Simulation) of a native FMU, with a complete ModelStructure.

Outputs list their direct feed-through honestly (the plant's Pe2, Pe, Vt, dPe2 and Qe depend on every input; a
biproper controller's y on u); InitialUnknowns give the knowns each output depends on at initialisation where that is
narrower than "all knowns". Units as the Python kind declares them (pu, rad, deg, s, Hz).
"""
from __future__ import annotations

from xml.dom.minidom import parseString
from xml.etree.ElementTree import Element, SubElement, tostring

from cosim.master.master import DEFAULT_STEP

from .variables import ModelInfo

UNIT_BASE = {"pu": {}, "rad": {"rad": "1"}, "deg": {"rad": "1", "factor": "0.017453292519943295"},
             "s": {"s": "1"}, "Hz": {"s": "-1"}}
LOG_CATEGORIES = (
    ("logEvents", "information: the operating point solved at initialisation"),
    ("logStatusWarning", "warnings"),
    ("logStatusError", "errors, each with its reason (on unless switched off)"),
    ("logAll", "every category above"),
)
STEP_SIZE = DEFAULT_STEP  # DefaultExperiment stepSize: the study's step, the master's default


def _start(v) -> str:
    if v.type == "Boolean":
        return "true" if v.start else "false"
    if v.type == "Real":
        return repr(float(v.start))
    return str(v.start)


def model_description(info: ModelInfo, guid: str, version: str, source_files=("fmu.c",)) -> bytes:
    root = Element("fmiModelDescription", {
        "fmiVersion": "2.0", "modelName": info.name, "guid": guid, "description": info.description,
        "author": "upfc-cosim", "version": version, "license": "MIT",
        "generationTool": f"upfc-cosim fmus.native {version}", "variableNamingConvention": "structured",
        "numberOfEventIndicators": "0"})
    cs = SubElement(root, "CoSimulation", {
        "modelIdentifier": info.name, "needsExecutionTool": "false",
        "canHandleVariableCommunicationStepSize": "true", "canInterpolateInputs": "false",
        "maxOutputDerivativeOrder": "0", "canRunAsynchronuously": "false",
        "canBeInstantiatedOnlyOncePerProcess": "false", "canNotUseMemoryManagementFunctions": "false",
        "canGetAndSetFMUstate": "true", "canSerializeFMUstate": "true", "providesDirectionalDerivative": "false"})
    files = SubElement(cs, "SourceFiles")
    for name in source_files:
        SubElement(files, "File", name=name)
    used = sorted({v.unit for v in info.variables if v.unit})
    if used:
        units = SubElement(root, "UnitDefinitions")
        for name in used:
            unit = SubElement(units, "Unit", name=name)
            if UNIT_BASE[name]:
                SubElement(unit, "BaseUnit", UNIT_BASE[name])
    cats = SubElement(root, "LogCategories")
    for name, text in LOG_CATEGORIES:
        SubElement(cats, "Category", name=name, description=text)
    SubElement(root, "DefaultExperiment", startTime="0.0", stopTime=repr(info.stop_time), stepSize=repr(STEP_SIZE))
    mv = SubElement(root, "ModelVariables")
    for vr, v in enumerate(info.variables):
        attrs = {"name": v.name, "valueReference": str(vr), "description": v.description, "causality": v.causality,
                 "variability": v.variability}
        if v.causality == "parameter":
            attrs["initial"] = "exact"
        elif v.causality == "output":
            attrs["initial"] = "calculated"
        sv = SubElement(mv, "ScalarVariable", attrs)
        tattrs = {}
        if v.causality != "output":
            tattrs["start"] = _start(v)
        if v.type == "Real" and v.unit:
            tattrs["unit"] = v.unit
        SubElement(sv, v.type, tattrs)
    index = {v.name: i + 1 for i, v in enumerate(info.variables)}
    knowns = {v.name for v in info.variables if v.causality in ("parameter", "input")}
    structure = SubElement(root, "ModelStructure")
    outputs = SubElement(structure, "Outputs")
    initial = SubElement(structure, "InitialUnknowns")
    for v in info.variables:
        if v.causality != "output":
            continue
        deps = " ".join(str(i) for i in sorted(index[n] for n in v.depends))
        SubElement(outputs, "Unknown", index=str(index[v.name]), dependencies=deps)
        attrs = {"index": str(index[v.name])}
        if v.initial_depends is not None:
            attrs["dependencies"] = " ".join(str(i) for i in sorted(index[n] for n in v.initial_depends
                                                                    if n in knowns))
        SubElement(initial, "Unknown", attrs)
    return parseString(tostring(root, encoding="unicode")).toprettyxml(indent="  ", encoding="UTF-8")
