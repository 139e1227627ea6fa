"""The system structure: which FMU instances exist, how they are connected, which values they are given.

:class:`SystemStructure` is what an SSP file says (see :mod:`cosim.master.ssp`); :func:`validate` checks it against the
FMUs' model descriptions before anything runs and returns a :class:`System`, the only thing the execution accepts.
Every problem is reported as one :class:`CosimError` line naming the file, component and variable.
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path
from types import MappingProxyType
from typing import Mapping

from cosim.master.errors import CosimError
from cosim.master.units import Unit, conversion
from cosim.master.model_description import FmuInterface, read_interface

SETTABLE_CAUSALITIES = ("parameter", "input")
"""Causalities a parameter binding (or an override) may give a value to."""


@dataclass(frozen=True)
class Connector:
    """A connector declared on a component in the SSD (optional in SSP; checked against the FMU when present)."""

    name: str
    kind: str
    type: str | None
    unit: str | None = None
    """The unit of the value at this connector (``<ssc:Real unit="..."/>``), or None."""


@dataclass(frozen=True)
class ParameterValue:
    """A value bound to one variable of one component; ``origin`` says where it was written (for messages)."""

    variable: str
    type: str
    value: float | int | bool | str
    origin: str


@dataclass(frozen=True)
class Component:
    """One FMU instance (a slot) of the system."""

    name: str
    source: str
    fmu_path: Path
    connectors: tuple[Connector, ...] = ()
    parameters: tuple[ParameterValue, ...] = ()
    step_size: float | None = None
    """Communication step hint (s) from the file (libcosim's ``osp:StepSizeHint``), or None."""


@dataclass(frozen=True)
class Connection:
    """A signal from ``start_element.start_connector`` (an output) to ``end_element.end_connector`` (an input).

    The input receives ``factor * output + offset`` (SSP's LinearTransformation; identity by default).
    """

    start_element: str
    start_connector: str
    end_element: str
    end_connector: str
    factor: float = 1.0
    offset: float = 0.0

    def __str__(self) -> str:
        return f"{self.start_element}.{self.start_connector} -> {self.end_element}.{self.end_connector}"


@dataclass(frozen=True)
class SystemStructure:
    """An unvalidated system as read from a file (``file`` names it in every message).

    ``start_time``, ``stop_time`` (s) come from the SSD's DefaultExperiment, ``step_size`` (s) from a
    fixed-step-master annotation, each None when the file gives none.
    """

    name: str
    file: Path
    components: tuple[Component, ...]
    connections: tuple[Connection, ...]
    start_time: float | None = None
    stop_time: float | None = None
    step_size: float | None = None
    units: Mapping[str, Unit] = field(default_factory=dict)
    """The SSD's ``ssd:Units`` by name."""


@dataclass(frozen=True)
class System:
    """A validated system: the structure, each component's FMU interface, and the values each starts with.

    ``start_values[component]`` maps variable name to the value the SSP binds it to (validated type and causality).
    """

    structure: SystemStructure
    interfaces: Mapping[str, FmuInterface]
    start_values: Mapping[str, Mapping[str, float | int | bool | str]] = field(default_factory=dict)

    @property
    def file(self) -> Path:
        return self.structure.file

    @property
    def component_names(self) -> tuple[str, ...]:
        return tuple(c.name for c in self.structure.components)

    @property
    def connections(self) -> tuple[Connection, ...]:
        return self.structure.connections

    def component(self, name: str) -> Component:
        for c in self.structure.components:
            if c.name == name:
                return c
        raise CosimError(f"{self.file}: no component named '{name}' (components: {', '.join(self.component_names)})",
                         file=self.file, component=name)

    def variable(self, component: str, variable: str):
        """The :class:`FmuVariable` ``component.variable``; an unknown name raises a one-line CosimError."""
        interface = self.interfaces.get(component)
        if interface is None:
            raise CosimError(f"{self.file}: no component named '{component}' "
                             f"(components: {', '.join(self.component_names)})", file=self.file, component=component)
        v = interface.variables.get(variable)
        if v is None:
            raise CosimError(f"{self.file}: component '{component}' ({interface.path.name}) has no variable "
                             f"'{variable}'", file=self.file, component=component, variable=variable)
        return v

    def resolve(self, qualified: str):
        """Split ``"instance.variable"`` (the variable part may itself contain dots) and return (component, var)."""
        component, dot, variable = qualified.partition(".")
        if not dot or not variable:
            raise CosimError(f"{self.file}: '{qualified}' is not of the form <instance>.<variable>", file=self.file)
        return component, self.variable(component, variable)

    def check_settable(self, component: str, variable: str, value, origin: str):
        """Check that ``value`` may be given to ``component.variable`` before initialisation; return it typed."""
        v = self.variable(component, variable)
        where = f"{origin}: {component}.{variable}"
        facts = dict(file=self.file, component=component, variable=variable)
        if v.causality not in SETTABLE_CAUSALITIES or v.variability == "constant":
            raise CosimError(f"{where}: cannot be given a value (causality {v.causality}, variability "
                             f"{v.variability}; only parameters and inputs can)", **facts)
        if v.items is not None and isinstance(value, str):  # an Enumeration given by item name
            named = dict(v.items)
            if value not in named:
                raise CosimError(f"{where}: {value!r} is not an item of the Enumeration "
                                 f"(items: {_items(v.items)})", **facts)
            value = named[value]
        try:
            typed = coerce_value(value, v.type, where)
        except CosimError as exc:
            raise exc.fill(**facts)
        if v.items is not None and typed not in {value for _, value in v.items}:
            raise CosimError(f"{where}: {value!r} is not an item of the Enumeration (items: {_items(v.items)})",
                             **facts)
        if v.type == "Integer":
            low, high = integer_range(v.declared)
            if not low <= typed <= high:
                raise CosimError(f"{where}: {typed} is outside the range of {v.declared} ({low} to {high})",
                                 **facts)
        return typed


INTEGER_RANGES = {"Int8": (-2**7, 2**7 - 1), "UInt8": (0, 2**8 - 1), "Int16": (-2**15, 2**15 - 1),
                  "UInt16": (0, 2**16 - 1), "Int32": (-2**31, 2**31 - 1), "UInt32": (0, 2**32 - 1),
                  "Int64": (-2**63, 2**63 - 1), "UInt64": (0, 2**64 - 1), "Integer": (-2**31, 2**31 - 1)}
"""The values each FMI integer type holds (FMI 2.0's Integer is a 32-bit int): a value outside is refused, not
wrapped by the C call."""


def integer_range(declared: str) -> tuple[int, int]:
    """(lowest, highest) value of the FMI integer type ``declared`` (``Integer``, ``Int8`` ... ``UInt64``)."""
    return INTEGER_RANGES[declared]


def _items(items) -> str:
    return ", ".join(f"{n}={k}" for n, k in items)


def _differing(a, b) -> list[tuple[str, int]]:
    """The items one Enumeration has and the other not, by value."""
    return sorted(set(a or ()) ^ set(b or ()), key=lambda item: (item[1], item[0]))


def coerce_value(value, type_name: str, where: str):
    """Convert ``value`` to the Python type of an FMI ``type_name``, refusing lossy conversions."""
    if type_name == "Real":
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise CosimError(f"{where}: expects a Real, got {value!r}")
        return float(value)
    if type_name in ("Integer", "Enumeration"):
        if isinstance(value, bool) or not isinstance(value, (int, float)) or int(value) != value:
            raise CosimError(f"{where}: expects an {type_name}, got {value!r}")
        return int(value)
    if type_name == "Boolean":
        if isinstance(value, bool):
            return value
        if isinstance(value, (int, float)) and value in (0, 1):
            return bool(value)
        raise CosimError(f"{where}: expects a Boolean, got {value!r}")
    if type_name == "String":
        if not isinstance(value, str):
            raise CosimError(f"{where}: expects a String, got {value!r}")
        return value
    raise CosimError(f"{where}: variables of type {type_name} are not supported")


def validate(structure: SystemStructure, interfaces: Mapping[str, FmuInterface] | None = None) -> System:
    """Check ``structure`` against its FMUs and return the :class:`System` to run.

    Checks: component names unique; every FMU readable and FMI 2.0 or 3.0 co-simulation; declared connectors exist with
    matching kind and type; every connection joins an existing output to an existing input of the same type, and
    no input is driven twice; every parameter binding names a parameter or input of matching type; every input is
    connected or given a value. ``interfaces`` (by component name) may be passed to avoid re-reading FMUs.
    """
    try:
        return _validate(structure, interfaces)
    except CosimError as exc:
        raise exc.fill(file=structure.file)


def _validate(structure: SystemStructure, interfaces) -> System:
    file = structure.file
    if not structure.components:
        raise CosimError(f"{file}: the system '{structure.name}' has no components")
    seen: set[str] = set()
    for c in structure.components:
        if c.name in seen:
            raise CosimError(f"{file}: two components are named '{c.name}'", component=c.name)
        seen.add(c.name)

    read: dict[str, FmuInterface] = {}
    by_path: dict[Path, FmuInterface] = {}
    for c in structure.components:
        if interfaces is not None and c.name in interfaces:
            read[c.name] = interfaces[c.name]
            continue
        if c.fmu_path not in by_path:
            if not c.fmu_path.exists():
                raise CosimError(f"{file}: component '{c.name}': FMU '{c.source}' not found ({c.fmu_path})",
                                 component=c.name)
            try:
                by_path[c.fmu_path] = read_interface(c.fmu_path)
            except CosimError as exc:  # named by the file's own source, not the unzip cache's path
                text = str(exc).removeprefix(f"{c.fmu_path}: ")
                raise CosimError(f"{file}: component '{c.name}' ({c.fmu_path.name}): {text}",
                                 component=c.name) from None
        read[c.name] = by_path[c.fmu_path]
    for c in structure.components:
        if read[c.name].can_be_instantiated_only_once and sum(
                read[o.name].path == read[c.name].path for o in structure.components) > 1:
            raise CosimError(f"{file}: component '{c.name}': {c.fmu_path.name} can be instantiated only once per "
                             f"process but the system uses it more than once", component=c.name)

    system = System(structure, MappingProxyType(read))
    for c in structure.components:
        _check_connectors(system, c)

    driven: dict[tuple[str, str], Connection] = {}
    for conn in structure.connections:
        where = f"{file}: connection {conn}"
        for element, connector in ((conn.start_element, conn.start_connector), (conn.end_element, conn.end_connector)):
            if not element:
                raise CosimError(f"{where}: connections to the system's own connectors are not supported")
            if element not in read:
                raise CosimError(f"{where}: no component named '{element}' (components: "
                                 f"{', '.join(system.component_names)})", component=element)
            if connector not in read[element].variables:
                raise CosimError(f"{where}: component '{element}' ({read[element].path.name}) has no variable "
                                 f"'{connector}'", component=element, variable=connector)
        src = read[conn.start_element].variables[conn.start_connector]
        dst = read[conn.end_element].variables[conn.end_connector]
        if src.causality != "output":
            raise CosimError(f"{where}: {conn.start_element}.{conn.start_connector} has causality {src.causality}, "
                             f"a connection must start at an output", component=conn.start_element,
                             variable=conn.start_connector)
        if dst.causality != "input":
            raise CosimError(f"{where}: {conn.end_element}.{conn.end_connector} has causality {dst.causality}, "
                             f"a connection must end at an input", component=conn.end_element,
                             variable=conn.end_connector)
        if src.type != dst.type:
            raise CosimError(f"{where}: type mismatch, {conn.start_element}.{conn.start_connector} is "
                             f"{_described(src, read[conn.start_element])} but {conn.end_element}."
                             f"{conn.end_connector} is {_described(dst, read[conn.end_element])}",
                             component=conn.end_element, variable=conn.end_connector)
        if src.items != dst.items:
            raise CosimError(f"{where}: Enumeration items mismatch, {conn.start_element}.{conn.start_connector} "
                             f"has {_items(src.items or ())} but {conn.end_element}.{conn.end_connector} has "
                             f"{_items(dst.items or ())} (differing: {_items(_differing(src.items, dst.items))})",
                             component=conn.end_element, variable=conn.end_connector)
        if src.type not in CONNECTABLE:
            raise CosimError(f"{where}: connections of type {src.declared} are not supported",
                             component=conn.start_element, variable=conn.start_connector)
        if (conn.factor, conn.offset) != (1.0, 0.0) and src.type != "Real":
            raise CosimError(f"{where}: a linear transformation needs Real variables, not {src.type}")
        key = (conn.end_element, conn.end_connector)
        if key in driven:
            raise CosimError(f"{where}: input {key[0]}.{key[1]} is already driven by {driven[key]}",
                             component=key[0], variable=key[1])
        driven[key] = conn

    structure = _convert_units(structure, read)
    system = System(structure, MappingProxyType(read))

    start_values: dict[str, dict] = {c.name: {} for c in structure.components}
    for c in structure.components:
        for p in c.parameters:
            where = f"{p.origin}: component '{c.name}'"
            v = read[c.name].variables.get(p.variable)
            if v is None:
                raise CosimError(f"{where}: parameter binding names '{p.variable}', which "
                                 f"{read[c.name].path.name} does not have", component=c.name, variable=p.variable)
            if v.type != p.type and not (v.type == "Enumeration" and p.type == "Integer"):
                raise CosimError(f"{where}: parameter '{p.variable}' is bound as {p.type} but the FMU declares "
                                 f"it {_described(v, read[c.name])}", component=c.name, variable=p.variable)
            value = p.value
            if p.type == "Enumeration" and not v.items:  # SSP 1.0 names the item; the FMU declares none
                raise CosimError(f"{p.origin}: {c.name}.{p.variable}: {value!r} is not an item of the "
                                 f"Enumeration (items: none declared)", component=c.name, variable=p.variable)
            start_values[c.name][p.variable] = system.check_settable(c.name, p.variable, value, p.origin)

    for c in structure.components:
        for v in read[c.name].variables.values():
            if v.causality == "input" and (c.name, v.name) not in driven and v.name not in start_values[c.name]:
                raise CosimError(f"{file}: input {c.name}.{v.name} is neither connected nor given a value",
                                 component=c.name, variable=v.name)

    return System(structure, MappingProxyType(read),
                  MappingProxyType({k: MappingProxyType(v) for k, v in start_values.items()}))


CONNECTABLE = ("Real", "Integer", "Boolean", "String", "Enumeration")
"""The master's types a connection may carry (ssc:LinearTransformation: Real only)."""


def _described(v, interface: FmuInterface) -> str:
    """``Real`` or ``Int32 (FMI 3.0)``: a variable's declared type, with the FMU's FMI version when it is 3.0."""
    return v.declared if interface.fmi_version.startswith("2.") else f"{v.declared} (FMI {interface.fmi_version})"


_KIND_FOR_CAUSALITY = {"input": "input", "output": "output", "parameter": "parameter",
                       "calculatedParameter": "calculatedParameter", "local": "output"}


def _check_connectors(system: System, component: Component) -> None:
    interface = system.interfaces[component.name]
    for conn in component.connectors:
        where = f"{system.file}: component '{component.name}': connector '{conn.name}'"
        facts = dict(component=component.name, variable=conn.name)
        v = interface.variables.get(conn.name)
        if v is None:
            raise CosimError(f"{where}: {interface.path.name} has no variable '{conn.name}'", **facts)
        if conn.kind != _KIND_FOR_CAUSALITY.get(v.causality, v.causality) and not (
                conn.kind == "inout" and v.causality in ("input", "output")):
            raise CosimError(f"{where}: declared {conn.kind} but the FMU's variable has causality {v.causality}",
                             **facts)
        if conn.type is not None and conn.type != v.type:
            raise CosimError(f"{where}: declared {conn.type} but the FMU's variable is {v.declared}", **facts)


def _convert_units(structure: SystemStructure, read: Mapping[str, FmuInterface]) -> SystemStructure:
    """Fold unit conversions into the connections' factor and offset (SSP 1.0: a connector's unit is the unit of
    the value at that connector; the importer converts where units differ).

    A connector whose unit differs from its FMU variable's declared unit is refused unless both units are defined
    (SSD ``ssd:Units`` or the FMU's ``UnitDefinitions``) with the same base unit; then the value is converted between
    them. Two connected connectors with different units are converted alike (without a LinearTransformation; a
    connection's own LinearTransformation maps the start connector's value to the end connector's as written).
    """
    file = structure.file
    conversions: dict[tuple[str, str], tuple[float, float, str | None]] = {}
    """(component, connector) -> (a, b, unit at the connector): connector value = a * FMU value + b."""
    for c in structure.components:
        interface = read[c.name]
        for conn in c.connectors:
            v = interface.variables.get(conn.name)
            if conn.unit is None or v is None:
                continue
            if v.unit is None or v.unit == conn.unit:
                conversions[(c.name, conn.name)] = (1.0, 0.0, conn.unit)
                continue
            where = (f"{file}: component '{c.name}': connector '{conn.name}' has unit '{conn.unit}' but "
                     f"{interface.path.name} declares {conn.name} in '{v.unit}'")
            facts = dict(file=file, component=c.name, variable=conn.name)
            if v.type != "Real":
                raise CosimError(f"{where}; {v.type} values are not converted", **facts)
            at_connector = _unit(conn.unit, structure.units, interface.units)
            at_fmu = _unit(v.unit, interface.units, structure.units)
            a, b = conversion(at_fmu, at_connector, where, facts, (v.unit, conn.unit))
            conversions[(c.name, conn.name)] = (a, b, conn.unit)
    if not conversions:
        return structure
    connections = []
    for conn in structure.connections:
        src = read[conn.start_element].variables[conn.start_connector]
        dst = read[conn.end_element].variables[conn.end_connector]
        a1, b1, u1 = conversions.get((conn.start_element, conn.start_connector), (1.0, 0.0, src.unit))
        a3, b3, u3 = conversions.get((conn.end_element, conn.end_connector), (1.0, 0.0, dst.unit))
        facts = dict(file=file, component=conn.end_element, variable=conn.end_connector)
        if (conn.factor, conn.offset) != (1.0, 0.0) or u1 is None or u3 is None or u1 == u3:
            a2, b2 = conn.factor, conn.offset
        else:
            where = f"{file}: connection {conn}: the start connector's unit is '{u1}' but the end's is '{u3}'"
            if src.type != "Real":
                raise CosimError(f"{where}; {src.type} values are not converted", **facts)
            a2, b2 = conversion(_unit(u1, structure.units, read[conn.start_element].units),
                                 _unit(u3, structure.units, read[conn.end_element].units), where, facts, (u1, u3))
        # FMU value at the end = (a2 * (a1 x + b1) + b2 - b3) / a3
        factor = a2 * a1 / a3
        offset = (a2 * b1 + b2 - b3) / a3
        if (factor, offset) != (conn.factor, conn.offset) and src.type != "Real":
            raise CosimError(f"{file}: connection {conn}: the connectors' units need a conversion, which a "
                             f"{src.type} cannot have", **facts)
        connections.append(replace(conn, factor=factor, offset=offset))
    return replace(structure, connections=tuple(connections))


def _unit(name: str, first: Mapping[str, Unit], second: Mapping[str, Unit]) -> Unit | None:
    return first.get(name) or second.get(name)
