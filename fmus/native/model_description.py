"""modelDescription.xml of a native FMU, FMI 2.0 (:func:`model_description`) or FMI 3.0
(:func:`model_description3`), each with Co-Simulation and Model Exchange and a complete ModelStructure, and FMI
3.0's ``sources/buildDescription.xml`` (:func:`build_description`).

Outputs list their direct feed-through honestly (the plant's Pe2, Pe, Vt, dPe2 and Qe depend on every input; a
biproper controller's y on u) and, for Model Exchange, the continuous states they are computed from; every state has
its derivative ``der(<state>)``; InitialUnknowns give the knowns each output depends on at initialisation where that
is narrower than "all knowns". Units as the Python kind declares them (pu, rad, deg, s, Hz; pu/s, rad/s for the
derivatives). FMI 3.0 adds the independent variable ``time`` (s) after every other variable.
"""
from __future__ import annotations

from xml.dom.minidom import parseString
from xml.etree.ElementTree import Element, SubElement, tostring

from cosim.master.master import DEFAULT_STEP

from .variables import ModelInfo

UNIT_BASE = {"pu": {}, "rad": {"rad": "1"}, "deg": {"rad": "1", "factor": "0.017453292519943295"},
             "s": {"s": "1"}, "Hz": {"s": "-1"}, "pu/s": {"s": "-1"}, "rad/s": {"rad": "1", "s": "-1"}}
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


def _caps(capitalised_state: bool) -> dict:
    """The capability flags both interface types share (FMI 2.0 spells FMUstate, FMI 3.0 FMUState)."""
    state = "FMUState" if capitalised_state else "FMUstate"
    return {"needsExecutionTool": "false", "canBeInstantiatedOnlyOncePerProcess": "false",
            f"canGetAndSet{state}": "true", f"canSerialize{state}": "true"}


def _units(root: Element, info: ModelInfo) -> None:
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


def _initial(v) -> str | None:
    """A parameter is exact (settable before initialisation); outputs, derivatives and a controller's states x[i]
    are calculated: the model computes them at initialisation (the states start at zero, the controller at rest,
    as the plant's states start at its operating point), so none of them may be set."""
    if v.causality == "parameter":
        return "exact"
    if v.causality in ("output", "local"):
        return "calculated"
    return None


def _pretty(root: Element) -> bytes:
    return parseString(tostring(root, encoding="unicode")).toprettyxml(indent="  ", encoding="UTF-8")


def model_description(info: ModelInfo, guid: str, version: str, source_files=("fmu.c",)) -> bytes:
    root = Element("fmiModelDescription", {
        "fmiVersion": "2.0", "modelName": info.name, "guid": guid, "description": info.description,
        "author": "upfc-cosim", "version": version, "license": "MIT",
        "generationTool": f"upfc-cosim fmus.native {version}", "variableNamingConvention": "structured",
        "numberOfEventIndicators": "0"})
    me = SubElement(root, "ModelExchange", {"modelIdentifier": info.name, **_caps(False),
                                            "completedIntegratorStepNotNeeded": "true",
                                            "canNotUseMemoryManagementFunctions": "false",
                                            "providesDirectionalDerivative": "false"})
    files = SubElement(me, "SourceFiles")
    for name in source_files:
        SubElement(files, "File", name=name)
    cs = SubElement(root, "CoSimulation", {
        "modelIdentifier": info.name, "needsExecutionTool": "false",
        "canHandleVariableCommunicationStepSize": "true", "canInterpolateInputs": "false",
        "maxOutputDerivativeOrder": "0", "canRunAsynchronuously": "false",
        "canBeInstantiatedOnlyOncePerProcess": "false", "canNotUseMemoryManagementFunctions": "false",
        "canGetAndSetFMUstate": "true", "canSerializeFMUstate": "true", "providesDirectionalDerivative": "false"})
    files = SubElement(cs, "SourceFiles")
    for name in source_files:
        SubElement(files, "File", name=name)
    _units(root, info)
    mv = SubElement(root, "ModelVariables")
    index = {v.name: i + 1 for i, v in enumerate(info.variables)}
    for vr, v in enumerate(info.variables):
        attrs = {"name": v.name, "valueReference": str(vr), "description": v.description, "causality": v.causality,
                 "variability": v.variability}
        if _initial(v):
            attrs["initial"] = _initial(v)
        sv = SubElement(mv, "ScalarVariable", attrs)
        tattrs = {}
        if _initial(v) != "calculated":
            tattrs["start"] = _start(v)
        if v.type == "Real" and v.unit:
            tattrs["unit"] = v.unit
        if v.derivative:
            tattrs["derivative"] = str(index[v.derivative])
        SubElement(sv, v.type, tattrs)
    knowns = {v.name for v in info.variables if v.causality in ("parameter", "input")}
    structure = SubElement(root, "ModelStructure")
    outputs = SubElement(structure, "Outputs")
    derivatives = SubElement(structure, "Derivatives")
    initial = SubElement(structure, "InitialUnknowns")
    for v in info.variables:
        if v.causality == "output":
            deps = " ".join(str(i) for i in sorted(index[n] for n in v.depends + v.state_depends))
            SubElement(outputs, "Unknown", index=str(index[v.name]), dependencies=deps)
        if v.derivative:
            SubElement(derivatives, "Unknown", index=str(index[v.name]))   # on every state and input
        if v.causality == "output" or v.derivative or v.name in info.states:   # every calculated unknown
            attrs = {"index": str(index[v.name])}
            if v.initial_depends is not None:
                attrs["dependencies"] = " ".join(str(i) for i in sorted(index[n] for n in v.initial_depends
                                                                        if n in knowns))
            SubElement(initial, "Unknown", attrs)
    if not len(derivatives):
        structure.remove(derivatives)
    return _pretty(root)


FMI3_TYPES = {"Real": "Float64", "Integer": "Int32", "Boolean": "Boolean", "String": "String"}


def model_description3(info: ModelInfo, token: str, version: str) -> bytes:
    """The FMI 3.0 modelDescription.xml: the variables (and value references) of the FMI 2.0 one, then ``time``."""
    root = Element("fmiModelDescription", {
        "fmiVersion": "3.0", "modelName": info.name, "instantiationToken": token, "description": info.description,
        "author": "upfc-cosim", "version": version, "license": "MIT",
        "generationTool": f"upfc-cosim fmus.native {version}", "variableNamingConvention": "structured"})
    SubElement(root, "ModelExchange", {"modelIdentifier": info.name, **_caps(True),
                                       "providesDirectionalDerivatives": "false",
                                       "providesAdjointDerivatives": "false", "needsCompletedIntegratorStep": "false"})
    SubElement(root, "CoSimulation", {"modelIdentifier": info.name, **_caps(True),
                                      "providesDirectionalDerivatives": "false", "providesAdjointDerivatives": "false",
                                      "canHandleVariableCommunicationStepSize": "true", "maxOutputDerivativeOrder": "0",
                                      "providesIntermediateUpdate": "false", "mightReturnEarlyFromDoStep": "false",
                                      "canReturnEarlyAfterIntermediateUpdate": "false", "hasEventMode": "false",
                                      "providesEvaluateDiscreteStates": "false"})
    _units(root, info)
    mv = SubElement(root, "ModelVariables")
    for vr, v in enumerate(info.variables):
        attrs = {"name": v.name, "valueReference": str(vr), "description": v.description,
                 "causality": v.causality, "variability": v.variability}
        if v.causality == "independent":
            attrs["variability"] = "continuous"
        elif _initial(v):
            attrs["initial"] = _initial(v)
        if v.type == "Real" and v.unit:
            attrs["unit"] = v.unit
        if v.derivative:
            attrs["derivative"] = str(info.index(v.derivative))
        start = v.causality != "independent" and _initial(v) != "calculated"
        if start and v.type != "String":
            attrs["start"] = _start(v)
        elem = SubElement(mv, FMI3_TYPES[v.type], attrs)
        if start and v.type == "String":
            SubElement(elem, "Start", value=str(v.start))
    knowns = {v.name for v in info.variables if v.causality in ("parameter", "input")}
    structure = SubElement(root, "ModelStructure")
    unknowns = [("Output", v, v.depends + v.state_depends) for v in info.variables if v.causality == "output"]
    unknowns += [("ContinuousStateDerivative", v, None) for v in info.variables if v.derivative]
    unknowns += [("InitialUnknown", v, None if v.initial_depends is None
                  else tuple(n for n in v.initial_depends if n in knowns))
                 for v in info.variables if v.causality == "output" or v.derivative or v.name in info.states]
    for tag, v, deps in unknowns:
        attrs = {"valueReference": str(info.index(v.name))}
        if deps is not None:
            attrs["dependencies"] = " ".join(str(i) for i in sorted(info.index(n) for n in deps))
        SubElement(structure, tag, attrs)
    return _pretty(root)


def build_description(info: ModelInfo) -> bytes:
    """FMI 3.0's ``sources/buildDescription.xml``: one C99 file, fmu.c, linked with libm."""
    root = Element("fmiBuildDescription", fmiVersion="3.0")
    config = SubElement(root, "BuildConfiguration", modelIdentifier=info.name,
                        description="C99, libc and libm only; no -ffast-math (docs/native.md)")
    files = SubElement(config, "SourceFileSet", language="C99")
    SubElement(files, "SourceFile", name="fmu.c")
    SubElement(config, "Library", name="m", external="true", description="the C math library (libm)")
    return _pretty(root)
