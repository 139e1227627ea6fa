"""SSP 1.0 system structure of one controller set: four FMU instances, their wiring and the scenario.

The ``.ssp`` archive holds ``SystemStructure.ssd`` and the FMUs under ``resources/``. The scenario (loading, the
Pe2 reference step, the Pm step, the fault) is written as inline parameter bindings of the components, so any SSP
tool (libcosim, FMPy's ssp module) reproduces the run from the file alone. The default experiment carries the
stop time and, as an OSP annotation libcosim reads, the fixed macro step.

Wiring (docs/contracts.md): plant.dPe2 -> kpe2.u, kpe2.y -> plant.dmB_kpe2; plant.dVdc -> kvdc.u,
kvdc.y -> plant.ddeltaE; plant.dw -> damping.u, damping.y -> plant.dmB_damping. The two contributions to mB are
summed inside the plant (a summing input pair) rather than by a junction FMU: a junction would add FMI calls on
every step and, under Jacobi coupling, a further macro-step delay on the damping path, whose 536 pu/pu
high-frequency gain is the loop least tolerant of delay.
"""
from __future__ import annotations

import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from xml.etree.ElementTree import Element, SubElement, tostring
from xml.dom.minidom import parseString

from .components import set_fmu_names
from .wiring import CONNECTIONS  # noqa: F401 - the closed loop's connections (fmus/wiring.py), re-exported

NS = {
    "ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
    "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
    "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues",
    "osp": "http://opensimulationplatform.com/SSP/OSPAnnotations",
}

#: Units of the connected variables.
CONNECTOR_UNITS = {
    ("plant", "dPe2"): "pu", ("plant", "dVdc"): "pu", ("plant", "dw"): "pu",
    ("plant", "dmB_kpe2"): "pu", ("plant", "ddeltaE"): "rad", ("plant", "dmB_damping"): "pu",
    ("kpe2", "u"): "pu", ("kpe2", "y"): "pu", ("kvdc", "u"): "pu", ("kvdc", "y"): "rad",
    ("damping", "u"): "pu", ("damping", "y"): "pu", ("plant", "dmE"): "pu", ("plant", "ddeltaB"): "rad",
}

UNITS = {"pu": {}, "rad": {"rad": "1"}, "s": {"s": "1"}}


@dataclass(frozen=True)
class SspScenario:
    """The run an SSP file describes: FMU parameter values per instance and the experiment (s)."""

    parameters: dict = field(default_factory=dict)  # instance -> {parameter: value}
    stop_time: float = 15.0
    step_size: float = 1e-3
    name: str = "pe2-step"


#: The main job: 0.1 pu Pe2 reference step at t = 1 s, nominal loading, 15 s.
DEFAULT_SCENARIO = SspScenario(
    parameters={
        "plant": {"load": 0, "pm_step_time": 1.0, "pm_step_size": 0.0, "fault_start": 1.0, "fault_duration": 0.0},
        "kpe2": {"ref_step_time": 1.0, "ref_step_size": 0.1},
        "kvdc": {"ref_step_time": 1.0, "ref_step_size": 0.0},
        "damping": {"ref_step_time": 1.0, "ref_step_size": 0.0},
    },
    stop_time=15.0, step_size=1e-3, name="pe2-step")


def _value_element(parent: Element, prefix: str, value) -> None:
    if isinstance(value, bool):
        SubElement(parent, f"{{{NS[prefix]}}}Boolean", value="true" if value else "false")
    elif isinstance(value, int):
        SubElement(parent, f"{{{NS[prefix]}}}Integer", value=str(value))
    elif isinstance(value, str):
        SubElement(parent, f"{{{NS[prefix]}}}String", value=value)
    else:
        SubElement(parent, f"{{{NS[prefix]}}}Real", value=repr(float(value)))


#: Plant input that each controller slot drives (an off slot leaves it at a bound value of 0).
SLOT_ACTUATOR = {"kpe2": "dmB_kpe2", "kvdc": "ddeltaE", "damping": "dmB_damping"}


def system_structure(set_name: str | dict, scenario: SspScenario = DEFAULT_SCENARIO) -> bytes:
    """The SystemStructure.ssd document of one controller set, or of any slot filling.

    ``set_name`` is a set name, or a mapping instance -> FMU name with ``None`` for a controller slot that is
    switched off: that instance and its two connections are left out and the plant input it drove is bound to 0,
    so every input stays connected or given a value (loop independence: one slot changes, nothing else).
    """
    from xml.etree.ElementTree import register_namespace

    for prefix, uri in NS.items():
        register_namespace(prefix, uri)
    ssd, ssc, ssv, osp = (f"{{{NS[p]}}}" for p in ("ssd", "ssc", "ssv", "osp"))
    root = Element(f"{ssd}SystemStructureDescription", version="1.0", name=f"upfc-{set_name}")
    system = SubElement(root, f"{ssd}System", name="smib_upfc",
                        description=f"SMIB + UPFC closed loop with the '{set_name}' controller set "
                                    f"(scenario {scenario.name})")
    elements = SubElement(system, f"{ssd}Elements")
    slot_fmus = set_fmu_names(set_name) if isinstance(set_name, str) else dict(set_name)
    fmus = {inst: fmu for inst, fmu in slot_fmus.items() if fmu is not None}
    links = [c for c in CONNECTIONS if c[0] in fmus and c[2] in fmus]
    # plant inputs no controller drives are bound to 0 (no modulation deviation): ΔmE and ΔδB always, and the
    # actuator input of every slot that is switched off
    off_inputs = {"dmE": 0.0, "ddeltaB": 0.0}
    off_inputs.update({SLOT_ACTUATOR[inst]: 0.0 for inst, fmu in slot_fmus.items() if fmu is None})
    connectors: dict[str, list[tuple[str, str]]] = {inst: [] for inst in fmus}
    for a, ca, b, cb in links:
        connectors[a].append((ca, "output"))
        connectors[b].append((cb, "input"))
    for inst, fmu in fmus.items():
        comp = SubElement(elements, f"{ssd}Component", name=inst, type="application/x-fmu-sharedlibrary",
                          source=f"resources/{fmu}.fmu")
        conns = SubElement(comp, f"{ssd}Connectors")
        for name, kind in sorted(connectors[inst], key=lambda c: (c[1], c[0])):
            c = SubElement(conns, f"{ssd}Connector", name=name, kind=kind)
            SubElement(c, f"{ssc}Real", unit=CONNECTOR_UNITS[(inst, name)])
        for name in (off_inputs if inst == "plant" else ()):
            c = SubElement(conns, f"{ssd}Connector", name=name, kind="input")
            SubElement(c, f"{ssc}Real", unit=CONNECTOR_UNITS[(inst, name)])
        params = dict(scenario.parameters.get(inst, {}))
        declared = dict(params)
        if inst == "plant":
            params.update(off_inputs)
        for name, value in declared.items():
            c = SubElement(conns, f"{ssd}Connector", name=name, kind="parameter")
            if isinstance(value, bool):
                SubElement(c, f"{ssc}Boolean")
            elif isinstance(value, int):
                SubElement(c, f"{ssc}Integer")
            elif isinstance(value, str):
                SubElement(c, f"{ssc}String")
            else:
                SubElement(c, f"{ssc}Real", unit="s" if "time" in name or "duration" in name else "pu")
        if params:
            bindings = SubElement(comp, f"{ssd}ParameterBindings")
            binding = SubElement(bindings, f"{ssd}ParameterBinding")
            values = SubElement(binding, f"{ssd}ParameterValues")
            pset = SubElement(values, f"{ssv}ParameterSet", version="1.0", name=f"{scenario.name}-{inst}")
            plist = SubElement(pset, f"{ssv}Parameters")
            for name, value in params.items():
                _value_element(SubElement(plist, f"{ssv}Parameter", name=name), "ssv", value)
    connections = SubElement(system, f"{ssd}Connections") if links else None  # the schema forbids an empty one
    for a, ca, b, cb in links:
        SubElement(connections, f"{ssd}Connection", startElement=a, startConnector=ca, endElement=b,
                   endConnector=cb)
    units = SubElement(root, f"{ssd}Units")
    for name, base in UNITS.items():
        u = SubElement(units, f"{ssc}Unit", name=name)
        SubElement(u, f"{ssc}BaseUnit", base)
    exp = SubElement(root, f"{ssd}DefaultExperiment", startTime="0.0", stopTime=repr(float(scenario.stop_time)))
    ann = SubElement(SubElement(exp, f"{ssd}Annotations"), f"{ssc}Annotation", type="com.opensimulationplatform")
    algo = SubElement(ann, f"{osp}Algorithm")
    SubElement(algo, f"{osp}FixedStepAlgorithm", baseStepSize=repr(float(scenario.step_size)))
    return parseString(tostring(root, encoding="UTF-8")).toprettyxml(indent="  ", encoding="UTF-8")


def write_ssp(path: Path | str, set_name: str | dict, fmu_dir: Path | str,
              scenario: SspScenario = DEFAULT_SCENARIO) -> Path:
    """Write ``path`` (a .ssp archive) with the SystemStructure.ssd of a set (or of a slot filling, see
    :func:`system_structure`) and its FMUs from ``fmu_dir``."""
    path, fmu_dir = Path(path), Path(fmu_dir)
    tmp = path.with_suffix(".ssp.tmp")
    slot_fmus = set_fmu_names(set_name) if isinstance(set_name, str) else dict(set_name)
    with zipfile.ZipFile(tmp, "w", compression=zipfile.ZIP_DEFLATED) as zf:
        zf.writestr("SystemStructure.ssd", system_structure(slot_fmus, scenario))
        for fmu in sorted({f for f in slot_fmus.values() if f is not None}):
            zf.write(fmu_dir / f"{fmu}.fmu", f"resources/{fmu}.fmu")
    tmp.replace(path)
    return path
