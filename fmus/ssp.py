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

from cosim.master.master import DEFAULT_STEP

from .components import set_fmu_names
from .wiring import CONNECTIONS, EVENT_TIME, STOP_TIME  # noqa: F401 - the closed loop's connections (fmus/wiring.py), re-exported

NS = {
    "ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
    "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
    "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues",
    "osp": "http://opensimulationplatform.com/SSP/OSPAnnotations",
}

_BASE_EXPONENTS = ("kg", "m", "s", "A", "K", "mol", "cd", "rad")


def declared_units(fmu_path: Path) -> tuple[dict[str, str | None], dict[str, dict[str, str]]]:
    """(variable -> unit, unit -> SSP BaseUnit attributes) as ``fmu_path``'s modelDescription.xml declares them
    (a variable's own ``unit``, else its declared type's): the SSD copies them, never restates them."""
    from fmpy import read_model_description

    md = read_model_description(str(fmu_path), validate=False)
    units = {v.name: v.unit or (v.declaredType.unit if v.declaredType is not None else None)
             for v in md.modelVariables}
    bases = {}
    for u in md.unitDefinitions or ():
        b = u.baseUnit
        attrs = {} if b is None else {k: str(getattr(b, k)) for k in _BASE_EXPONENTS if getattr(b, k, 0)}
        if b is not None and getattr(b, "factor", 1.0) not in (None, 1.0):
            attrs["factor"] = repr(float(b.factor))
        if b is not None and getattr(b, "offset", 0.0) not in (None, 0.0):
            attrs["offset"] = repr(float(b.offset))
        bases[u.name] = attrs
    return units, bases


def set_label(set_name: str | dict) -> str:
    """A readable name for a set or a slot filling: ``pi``, or ``kpe2=upfc_pi_kpe2,kvdc=...,damping=off``."""
    if isinstance(set_name, str):
        return set_name
    return ",".join(f"{inst}={fmu or 'off'}" for inst, fmu in set_name.items() if inst != "plant")


#: The communication step each set's SSP file gives libcosim (osp:FixedStepAlgorithm, s). libcosim's fixed-step
#: master is Jacobi; measured on a 16 s pe2-step run (fmus.validation.check_libcosim): published diverges at 1 ms
#: (non-finite plant state at t = 9.08 s) and settles at 0.5 ms (the dPe2 envelope falls from 1.4e-5 to 1.6e-6
#: pu over 2..16 s, as at 0.25 ms); pi and mu run at 1 ms.
ENGINE_STEP = {"published": 5e-4}
DEFAULT_ENGINE_STEP = DEFAULT_STEP  # the others: the study's step, the master's default


@dataclass(frozen=True)
class SspScenario:
    """The run an SSP file describes: FMU parameter values per instance and the experiment (s).

    ``step_size`` None means the set's :data:`ENGINE_STEP` (a step libcosim's Jacobi can run to the stop time)."""

    parameters: dict = field(default_factory=dict)  # instance -> {parameter: value}
    stop_time: float = STOP_TIME
    step_size: float | None = None
    name: str = "pe2-step"

    def step_for(self, set_name: str | dict) -> float:
        if self.step_size is not None:
            return self.step_size
        return ENGINE_STEP.get(set_name, DEFAULT_ENGINE_STEP) if isinstance(set_name, str) else DEFAULT_ENGINE_STEP


#: The main job: 0.1 pu Pe2 reference step at t = 1 s, nominal loading, to the run command's stop time.
DEFAULT_SCENARIO = SspScenario(
    parameters={
        "plant": {"load": 0, "pm_step_time": EVENT_TIME, "pm_step_size": 0.0, "fault_start": EVENT_TIME,
                  "fault_duration": 0.0},
        "kpe2": {"ref_step_time": EVENT_TIME, "ref_step_size": 0.1},
        "kvdc": {"ref_step_time": EVENT_TIME, "ref_step_size": 0.0},
        "damping": {"ref_step_time": EVENT_TIME, "ref_step_size": 0.0},
    },
    stop_time=STOP_TIME, name="pe2-step")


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


def system_structure(set_name: str | dict, scenario: SspScenario = DEFAULT_SCENARIO,
                     fmu_dir: Path | str | None = None) -> bytes:
    """The SystemStructure.ssd document of one controller set, or of any slot filling.

    ``set_name`` is a set name, or a mapping instance -> FMU name with ``None`` for a controller slot that is
    switched off: that instance and its two connections are left out and the plant input it drove is bound to 0,
    so every input stays connected or given a value (loop independence: one slot changes, nothing else).
    With ``fmu_dir`` (the built FMUs) every Real connector carries the unit its FMU declares for that variable,
    and the units used are defined as the FMUs define them; without it, connectors carry no unit.
    """
    from xml.etree.ElementTree import register_namespace

    for prefix, uri in NS.items():
        register_namespace(prefix, uri)
    ssd, ssc, ssv, osp = (f"{{{NS[p]}}}" for p in ("ssd", "ssc", "ssv", "osp"))
    label = set_label(set_name)
    root = Element(f"{ssd}SystemStructureDescription", version="1.0", name=f"upfc-{label}")
    system = SubElement(root, f"{ssd}System", name="smib_upfc",
                        description=f"SMIB + UPFC closed loop with the '{label}' controller set "
                                    f"(scenario {scenario.name})")
    elements = SubElement(system, f"{ssd}Elements")
    slot_fmus = set_fmu_names(set_name) if isinstance(set_name, str) else dict(set_name)
    fmus = {inst: fmu for inst, fmu in slot_fmus.items() if fmu is not None}
    declared = {inst: declared_units(Path(fmu_dir) / f"{fmu}.fmu") for inst, fmu in fmus.items()} \
        if fmu_dir is not None else {}
    used_units: dict[str, dict[str, str]] = {}

    def real(connector: Element, inst: str, name: str) -> None:
        units, bases = declared.get(inst, ({}, {}))
        unit = units.get(name)
        if unit is None:
            SubElement(connector, f"{ssc}Real")
            return
        SubElement(connector, f"{ssc}Real", unit=unit)
        used_units[unit] = bases.get(unit, {})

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
            real(SubElement(conns, f"{ssd}Connector", name=name, kind=kind), inst, name)
        for name in (off_inputs if inst == "plant" else ()):
            real(SubElement(conns, f"{ssd}Connector", name=name, kind="input"), inst, name)
        params = dict(scenario.parameters.get(inst, {}))
        given = dict(params)
        if inst == "plant":
            params.update(off_inputs)
        for name, value in given.items():
            c = SubElement(conns, f"{ssd}Connector", name=name, kind="parameter")
            if isinstance(value, bool):
                SubElement(c, f"{ssc}Boolean")
            elif isinstance(value, int):
                SubElement(c, f"{ssc}Integer")
            elif isinstance(value, str):
                SubElement(c, f"{ssc}String")
            else:
                real(c, inst, name)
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
    if used_units:
        units = SubElement(root, f"{ssd}Units")
        for name in sorted(used_units):
            u = SubElement(units, f"{ssc}Unit", name=name)
            SubElement(u, f"{ssc}BaseUnit", used_units[name])
    exp = SubElement(root, f"{ssd}DefaultExperiment", startTime="0.0", stopTime=repr(float(scenario.stop_time)))
    ann = SubElement(SubElement(exp, f"{ssd}Annotations"), f"{ssc}Annotation", type="com.opensimulationplatform")
    algo = SubElement(ann, f"{osp}Algorithm")
    SubElement(algo, f"{osp}FixedStepAlgorithm", baseStepSize=repr(float(scenario.step_for(set_name))))
    return parseString(tostring(root, encoding="UTF-8")).toprettyxml(indent="  ", encoding="UTF-8")


def write_ssp(path: Path | str, set_name: str | dict, fmu_dir: Path | str,
              scenario: SspScenario = DEFAULT_SCENARIO) -> Path:
    """Write ``path`` (a .ssp archive) with the SystemStructure.ssd of a set (or of a slot filling, see
    :func:`system_structure`), its connector units read from the FMUs in ``fmu_dir``, and those FMUs."""
    from cosim.master.outputs import atomic_file

    path, fmu_dir = Path(path), Path(fmu_dir)
    slot_fmus = set_fmu_names(set_name) if isinstance(set_name, str) else dict(set_name)
    with atomic_file(path) as tmp, zipfile.ZipFile(tmp, "w", compression=zipfile.ZIP_DEFLATED) as zf:
        zf.writestr("SystemStructure.ssd", system_structure(set_name, scenario, fmu_dir))
        for fmu in sorted({f for f in slot_fmus.values() if f is not None}):
            zf.write(fmu_dir / f"{fmu}.fmu", f"resources/{fmu}.fmu")
    return path
