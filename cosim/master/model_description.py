"""The master's view of one FMU: its variables, capabilities and direct feed-through, read from modelDescription.xml.

Only what the master needs, in plain frozen dataclasses, so the rest of ``cosim/`` never touches FMPy's XML model.
FMI 2.0 and 3.0 co-simulation FMUs are read alike: each variable keeps its FMI type (``fmi_type``: ``Float64``,
``Int32``, ...) and gets the master's type (``type``: Real, Integer, Boolean, String, Enumeration), which is what
connections and SSP 1.0 bindings are checked against (SSP 1.0 knows only these five and Binary).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import Mapping

from cosim.master.errors import CosimError
from cosim.master.units import BASE_UNITS, Unit


@dataclass(frozen=True)
class FmuVariable:
    """One scalar variable of an FMU (``start`` as written in the XML, or None)."""

    name: str
    type: str
    causality: str
    variability: str
    value_reference: int
    start: str | None = None
    unit: str | None = None
    description: str | None = None
    fmi_type: str | None = None
    """The type as the FMU declares it (``Real`` or ``Float64``, ``Integer`` or ``Int32``, ...); ``type`` if None."""
    items: tuple[tuple[str, int], ...] | None = None
    """An Enumeration's items (name, value) in declaration order; None for other types."""

    @property
    def declared(self) -> str:
        return self.fmi_type or self.type


@dataclass(frozen=True)
class FmuInterface:
    """What an FMU offers the master: its variables by name and its co-simulation capabilities.

    ``feedthrough[output]`` is the set of input names that output depends on directly (algebraically) at a
    communication point; an output without a declared ``dependencies`` attribute is taken to depend on every input,
    as FMI 2.0 prescribes.
    """

    path: Path
    model_identifier: str
    guid: str
    fmi_version: str
    variables: Mapping[str, FmuVariable]
    can_get_and_set_state: bool
    can_handle_variable_step: bool
    can_be_instantiated_only_once: bool
    feedthrough: Mapping[str, frozenset[str]]
    default_step: float | None = None
    generation_tool: str | None = None
    units: Mapping[str, "object"] = field(default_factory=dict)
    """The FMU's UnitDefinitions by name (:class:`cosim.master.units.Unit`)."""


MASTER_TYPES = {"Real": "Real", "Float64": "Real", "Float32": "Real",
                "Integer": "Integer", "Int8": "Integer", "UInt8": "Integer", "Int16": "Integer", "UInt16": "Integer",
                "Int32": "Integer", "UInt32": "Integer", "Int64": "Integer", "UInt64": "Integer",
                "Boolean": "Boolean", "String": "String", "Enumeration": "Enumeration"}
"""FMI 2.0 and 3.0 type names -> the master's (SSP 1.0's) type; others (Binary, Clock) keep their own name."""


def read_interface(fmu_path: str | Path) -> FmuInterface:
    """Read an FMU's modelDescription.xml (from the .fmu archive or an extracted folder).

    Raises :class:`CosimError` naming the file if it is not an FMI 2.0 or 3.0 co-simulation FMU.
    """
    from fmpy import read_model_description

    path = Path(fmu_path)
    if not path.exists():
        raise CosimError(f"{path}: FMU file not found")
    try:
        md = read_model_description(str(path), validate=False)
    except Exception as exc:  # FMPy raises plain exceptions for unreadable archives and XML
        raise CosimError(f"{path}: cannot read modelDescription.xml: {_one_line(exc)}") from None
    version = str(md.fmiVersion)
    if not version.startswith(("2.", "3.")):
        raise CosimError(f"{path}: FMI version {version} is not supported (FMI 2.0 and 3.0)")
    cs = md.coSimulation
    if cs is None:
        offers = [kind for kind, present in (("Model Exchange", md.modelExchange),
                                             ("Scheduled Execution", getattr(md, "scheduledExecution", None)))
                  if present is not None]
        raise CosimError(f"{path}: the FMU (FMI {version}) does not support co-simulation (it offers "
                         f"{' and '.join(offers) or 'no interface'}); the co-simulation master needs a "
                         f"<CoSimulation> element")
    variables = {}
    for v in md.modelVariables:
        declared = v.declaredType
        items = None
        if v.type == "Enumeration" and declared is not None:
            items = tuple((it.name, int(it.value)) for it in declared.items)
        variables[v.name] = FmuVariable(
            name=v.name,
            type=MASTER_TYPES.get(v.type, v.type),
            causality=v.causality or "local",
            variability=v.variability or "continuous",
            value_reference=int(v.valueReference),
            start=None if v.start is None else str(v.start),
            unit=v.unit or (v.declaredType.unit if v.declaredType is not None else None),
            description=v.description,
            fmi_type=v.type,
            items=items,
        )
    inputs = frozenset(name for name, v in variables.items() if v.causality == "input")
    feedthrough = {name: inputs for name, v in variables.items() if v.causality == "output"}
    for unknown in md.outputs:
        if unknown.dependencies is not None:
            feedthrough[unknown.variable.name] = frozenset(d.name for d in unknown.dependencies if d.name in inputs)
    default_step = None
    if md.defaultExperiment is not None and md.defaultExperiment.stepSize is not None:
        default_step = float(md.defaultExperiment.stepSize)
    return FmuInterface(
        path=path,
        model_identifier=cs.modelIdentifier,
        guid=md.guid,
        fmi_version=version,
        variables=MappingProxyType(variables),
        can_get_and_set_state=bool(cs.canGetAndSetFMUstate),
        can_handle_variable_step=bool(cs.canHandleVariableCommunicationStepSize),
        can_be_instantiated_only_once=bool(cs.canBeInstantiatedOnlyOncePerProcess),
        feedthrough=MappingProxyType(feedthrough),
        default_step=default_step,
        generation_tool=md.generationTool,
        units=MappingProxyType(_units(md)),
    )


def _units(md) -> dict:
    units = {}
    for u in getattr(md, "unitDefinitions", None) or ():
        base = u.baseUnit
        if base is None:
            continue
        units[u.name] = Unit(u.name, tuple(int(getattr(base, n, 0) or 0) for n in BASE_UNITS),
                             float(base.factor if base.factor is not None else 1.0),
                             float(base.offset if base.offset is not None else 0.0))
    return units


def _one_line(exc: BaseException) -> str:
    text = " ".join(str(exc).split())
    return text or type(exc).__name__
