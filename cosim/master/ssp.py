"""Read an SSP 1.0 system (``.ssp`` archive, ``.ssd`` file, or a folder holding ``SystemStructure.ssd``).

What is read: the components (FMU instances and their sources), their declared connectors, their parameter
bindings (inline ``ssv:ParameterSet`` or a referenced ``.ssv`` file), the connections (with an optional
``ssc:LinearTransformation``), the DefaultExperiment's start and stop times, and libcosim's step annotations
(``osp:FixedStepAlgorithm baseStepSize`` and per-component ``osp:StepSizeHint``), so one file drives both engines.
The SSD is checked against the SSP 1.0 XML schema before it is read. What the master does not support (nested
systems, signal dictionaries, parameter mappings, non-FMU components) is refused with a one-line
:class:`CosimError`, never ignored.

The result is an unvalidated :class:`~cosim.master.structure.SystemStructure`; :func:`read_system` also validates it.
"""
from __future__ import annotations

import zipfile
from pathlib import Path, PureWindowsPath
from types import MappingProxyType
from typing import Iterable
from urllib.parse import unquote, urlparse

from cosim.master.errors import CosimError
from cosim.master.structure import Component, Connection, Connector, ParameterValue, SystemStructure, System, validate
from cosim.master.units import BASE_UNITS, Unit

NS = {
    "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
    "ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
    "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues",
    "ssm": "http://ssp-standard.org/SSP1/SystemStructureParameterMapping",
    "osp": "http://opensimulationplatform.com/SSP/OSPAnnotations",
}
SSD_NAME = "SystemStructure.ssd"
FMU_MIME = "application/x-fmu-sharedlibrary"
OSP_ANNOTATION = "com.opensimulationplatform"
_TYPES = ("Real", "Integer", "Boolean", "String", "Enumeration", "Binary")


def read_system(path: str | Path) -> System:
    """Read and validate an SSP system; the :class:`~cosim.master.structure.System` is ready to run."""
    return validate(read_structure(path))


def read_structure(path: str | Path) -> SystemStructure:
    """Read an SSP system without checking it against its FMUs (see :func:`cosim.master.structure.validate`); an
    error's ``file`` is ``path``."""
    try:
        return _read_structure(Path(path))
    except CosimError as exc:
        raise exc.fill(file=path)


def _read_structure(path: Path) -> SystemStructure:
    if not path.exists():
        raise CosimError(f"{path}: SSP file not found")
    if path.is_dir():
        ssd = path / SSD_NAME
        if not ssd.is_file():
            raise CosimError(f"{path}: folder holds no {SSD_NAME}")
        return _parse_ssd(ssd, label=path)
    if path.suffix.lower() == ".ssd":
        return _parse_ssd(path, label=path)
    if not zipfile.is_zipfile(path):
        raise CosimError(f"{path}: not an SSP archive (not a zip file)")
    folder = _extract(path)
    ssd = folder / SSD_NAME
    if not ssd.is_file():
        raise CosimError(f"{path}: archive holds no {SSD_NAME}")
    return _parse_ssd(ssd, label=path, archive=path)


def _extract(archive: Path) -> Path:
    """The archive unpacked once per content into the bounded unzip cache (:mod:`cosim.master.cache`, kind ``ssp``):
    nothing per process, nothing in ``$TMPDIR``."""
    from cosim.master import cache

    return _cached(archive, lambda: cache.entry("ssp", archive, _unpack))


def unpack_bytes(data: bytes, name: str) -> Path:
    """An SSP archive received as bytes (what a file ``<name>.ssp`` would hold) unpacked into the unzip cache, the
    same entry a file of those bytes gets; returns the entry's folder, which :func:`read_system` reads. Like every
    cache entry it is kept for later processes (bounded, ``upfc-cosim cache clear``), nothing goes to ``$TMPDIR``."""
    import io

    from cosim.master import cache

    label = f"{name}.ssp"
    return _cached(label, lambda: cache.entry_of("ssp", name, cache.digest_of(data),
                                                 lambda folder: _unpack(io.BytesIO(data), folder, label)))


def _cached(label, get) -> Path:
    """``get()`` (a cache entry of the SSP archive ``label``), its failures as one-line CosimErrors."""
    from cosim.master import cache

    try:
        return get()
    except CosimError:
        raise
    except zipfile.BadZipFile as exc:
        raise CosimError(f"{label}: broken SSP archive: {exc}", file=label) from None
    except OSError as exc:
        raise CosimError(f"{label}: cannot unpack the SSP archive into the cache {cache.root()}: "
                         f"{exc.strerror or exc}", file=label) from None


def _unpack(archive, folder: Path, label=None) -> None:
    """Extract the zip ``archive`` (a path or a binary file object; ``label`` names it in errors) into ``folder``."""
    label = archive if label is None else label
    with zipfile.ZipFile(archive) as zf:
        name = escaping_member(zf.namelist())
        if name is not None:
            raise CosimError(f"{label}: archive member '{name}' escapes the archive", file=label)
        zf.extractall(folder)


def escaping_member(names: Iterable[str]) -> str | None:
    """The first archive member of ``names`` that would land outside the folder the archive is extracted into
    (zip slip), or None: an absolute name (``/x``, ``C:x``), or one whose ``..`` climb above its start (``a/../../x``;
    ``\\`` counts as a separator, as on Windows). Counted component by component, whatever the folder is called,
    so ``../x2/evil`` is outside a folder ``x`` although ``x2`` starts with ``x``. The master's unpacking and
    ``upfc-cosim validate`` (``fmus.validation.archive_problem``) both ask this."""
    for name in names:
        if name.startswith(("/", "\\")) or PureWindowsPath(name).drive:
            return name
        depth = 0
        for part in name.replace("\\", "/").split("/"):
            depth += -1 if part == ".." else 0 if part in ("", ".") else 1
            if depth < 0:
                return name
    return None


def _schema(name: str = "SystemStructureDescription.xsd", folder: Path | None = None):
    """The SSP 1.0 schema ``name`` from ``folder`` (default: the copy FMPy ships); a CosimError if it cannot be
    loaded: a file is never accepted unchecked."""
    from lxml import etree

    try:
        if folder is None:
            import fmpy.ssp

            folder = Path(fmpy.ssp.__file__).parent / "schema"
        return etree.XMLSchema(file=str(Path(folder) / name))
    except Exception as exc:
        raise CosimError(f"cannot load the SSP 1.0 schema {name} from {folder} to check the file against it: "
                         f"{' '.join(str(exc).split())}") from None


def _check_schema(tree, name: str, label: str, what: str) -> None:
    """Raise a one-line CosimError naming ``label`` if ``tree`` does not follow schema ``name``."""
    schema = _schema(name)
    if not schema.validate(tree):
        err = schema.error_log.last_error
        raise CosimError(f"{label}: {what} does not follow the SSP 1.0 schema (line {err.line}: "
                         f"{' '.join(err.message.split())})")


def _parse_ssd(ssd: Path, label: Path, archive: Path | None = None) -> SystemStructure:
    from lxml import etree

    try:
        tree = etree.parse(str(ssd))
    except etree.XMLSyntaxError as exc:
        raise CosimError(f"{label}: malformed SystemStructure.ssd: {exc}") from None
    root = tree.getroot()
    if root.tag != f"{{{NS['ssd']}}}SystemStructureDescription":
        raise CosimError(f"{label}: not an SSP 1.0 system structure (root element {etree.QName(root).localname}, "
                         f"namespace {etree.QName(root).namespace})")
    version = root.get("version")
    if version != "1.0":
        raise CosimError(f"{label}: SSP version {version!r} is not supported (SSP 1.0 only)")
    _check_schema(tree, "SystemStructureDescription.xsd", label, "SystemStructure.ssd")

    system = root.find("ssd:System", NS)
    for unsupported, what in (("ssd:SignalDictionaries", "signal dictionaries"),
                              ("ssd:Elements/ssd:System", "nested systems"),
                              ("ssd:Elements/ssd:SignalDictionaryReference", "signal dictionary references")):
        if system.find(unsupported, NS) is not None:
            raise CosimError(f"{label}: {what} are not supported")

    base = ssd.parent
    components = []
    for element in system.findall("ssd:Elements/ssd:Component", NS):
        components.append(_component(element, base, label, archive))

    system_bindings = _bindings(system, base, label)
    if system_bindings:
        by_name = {c.name: c for c in components}
        extra: dict[str, list[ParameterValue]] = {}
        for p in system_bindings:
            comp, dot, var = p.variable.partition(".")
            if not dot or comp not in by_name:
                raise CosimError(f"{p.origin}: system-level parameter '{p.variable}' does not name "
                                 f"<component>.<variable> of an existing component")
            extra.setdefault(comp, []).append(ParameterValue(var, p.type, p.value, p.origin))
        components = [Component(c.name, c.source, c.fmu_path, c.connectors, c.parameters + tuple(extra.get(c.name, ())),
                                c.step_size) for c in components]

    connections = []
    for conn in system.findall("ssd:Connections/ssd:Connection", NS):
        connections.append(_connection(conn, label))

    start = stop = step = None
    experiment = root.find("ssd:DefaultExperiment", NS)
    if experiment is not None:
        start = _float(experiment.get("startTime"), label, "DefaultExperiment startTime")
        stop = _float(experiment.get("stopTime"), label, "DefaultExperiment stopTime")
        for algorithm in experiment.findall(
                f"ssd:Annotations/ssc:Annotation[@type='{OSP_ANNOTATION}']/osp:Algorithm/osp:FixedStepAlgorithm", NS):
            step = _float(algorithm.get("baseStepSize"), label, "osp:FixedStepAlgorithm baseStepSize")
    return SystemStructure(
        name=system.get("name") or root.get("name"),
        file=Path(label),
        components=tuple(components),
        connections=tuple(connections),
        start_time=start,
        stop_time=stop,
        step_size=step,
        units=MappingProxyType(_units(root, label)),
    )


def _units(root, label: Path) -> dict[str, Unit]:
    """The SSD's ``ssd:Units``: each ``ssc:Unit``'s base-unit exponents, factor and offset."""
    units = {}
    for u in root.findall("ssd:Units/ssc:Unit", NS):
        base = u.find("ssc:BaseUnit", NS)
        name = u.get("name")
        what = f"ssd:Units unit '{name}'"
        try:
            exponents = tuple(int(base.get(n, "0")) if base is not None else 0 for n in BASE_UNITS)
        except ValueError:
            raise CosimError(f"{label}: {what}: a base-unit exponent is not an integer") from None
        factor = _float(base.get("factor", "1") if base is not None else "1", label, f"{what} factor")
        offset = _float(base.get("offset", "0") if base is not None else "0", label, f"{what} offset")
        if factor == 0:
            raise CosimError(f"{label}: {what}: factor 0")
        units[name] = Unit(name, exponents, factor, offset)
    return units


def _component(element, base: Path, label: Path, archive: Path | None) -> Component:
    name = element.get("name")
    kind = element.get("type", FMU_MIME)
    if kind != FMU_MIME:
        raise CosimError(f"{label}: component '{name}' has type {kind}; only FMUs ({FMU_MIME}) are supported")
    if element.get("implementation", "any") not in ("any", "CoSimulation"):
        raise CosimError(f"{label}: component '{name}' asks for implementation {element.get('implementation')}; "
                         f"only co-simulation is supported")
    source = element.get("source")
    connectors = []
    for c in element.findall("ssd:Connectors/ssd:Connector", NS):
        type_name = unit = None
        for t in _TYPES:
            typed = c.find(f"ssc:{t}", NS)
            if typed is not None:
                type_name, unit = t, typed.get("unit")
        connectors.append(Connector(c.get("name"), c.get("kind"), type_name, unit))
    step = None
    for hint in element.findall(f"ssd:Annotations/ssc:Annotation[@type='{OSP_ANNOTATION}']/osp:StepSizeHint", NS):
        step = _float(hint.get("value"), label, f"component '{name}' osp:StepSizeHint")
    return Component(
        name=name,
        source=source,
        fmu_path=_resolve_source(source, base, label, archive, name),
        connectors=tuple(connectors),
        parameters=tuple(_bindings(element, base, label)),
        step_size=step,
    )


def _resolve_source(source: str, base: Path, label: Path, archive: Path | None, name: str) -> Path:
    """Resolve a component's ``source`` URI: relative to the SSD; for an archive, a path that is not inside it is
    looked up beside the archive (``.ssp`` files that reference FMUs instead of holding them)."""
    uri = urlparse(source)
    if uri.scheme == "file":
        return Path(unquote(uri.path))
    if uri.scheme and len(uri.scheme) > 1:
        raise CosimError(f"{label}: component '{name}': source '{source}' is not a file")
    rel = unquote(source)
    candidate = (base / rel).resolve()
    if archive is not None and not candidate.exists():
        beside = (archive.parent / rel).resolve()
        if beside.exists():
            return beside
    return candidate


def _bindings(element, base: Path, label: Path) -> list[ParameterValue]:
    from lxml import etree

    values: list[ParameterValue] = []
    for binding in element.findall("ssd:ParameterBindings/ssd:ParameterBinding", NS):
        owner = element.get("name")
        if binding.find("ssd:ParameterMapping", NS) is not None:
            raise CosimError(f"{label}: '{owner}': parameter mappings are not supported")
        kind = binding.get("type", "application/x-ssp-parameter-set")
        if kind != "application/x-ssp-parameter-set":
            raise CosimError(f"{label}: '{owner}': parameter binding of type {kind} is not supported")
        prefix = binding.get("prefix", "")
        source = binding.get("source")
        if source is not None:
            if binding.get("sourceBase", "SSD") != "SSD":
                raise CosimError(f"{label}: '{owner}': parameter binding with sourceBase "
                                 f"{binding.get('sourceBase')} is not supported")
            ssv = base / unquote(source)
            origin = f"{label}:{source}"
            if not ssv.is_file():
                raise CosimError(f"{origin}: parameter file not found")
            try:
                ssv_tree = etree.parse(str(ssv))
            except etree.XMLSyntaxError as exc:
                raise CosimError(f"{origin}: malformed parameter file: {exc}") from None
            _check_schema(ssv_tree, "SystemStructureParameterValues.xsd", origin, "the parameter file")
            set_element = ssv_tree.getroot()
        else:
            origin = str(label)
            set_element = binding.find("ssd:ParameterValues/ssv:ParameterSet", NS)
            if set_element is None:
                continue
        if set_element.tag != f"{{{NS['ssv']}}}ParameterSet":
            raise CosimError(f"{origin}: '{owner}': parameter binding holds no ssv:ParameterSet")
        for parameter in set_element.findall("ssv:Parameters/ssv:Parameter", NS):
            values.append(_parameter(parameter, prefix, origin, owner))
    return values


def _parameter(parameter, prefix: str, origin: str, owner: str) -> ParameterValue:
    name = parameter.get("name")
    if name is None:
        raise CosimError(f"{origin}: '{owner}': a parameter without a name")
    if prefix and name.startswith(prefix):
        name = name[len(prefix):]
    for t in _TYPES:
        v = parameter.find(f"ssv:{t}", NS)
        if v is None:
            continue
        raw = v.get("value")
        where = f"{origin}: '{owner}': parameter '{name}'"
        if raw is None:
            raise CosimError(f"{where} has no value")
        if t == "Real":
            value = _float(raw, origin, f"'{owner}': parameter '{name}'")
        elif t in ("Integer",):
            try:
                value = int(raw)
            except ValueError:
                raise CosimError(f"{where}: '{raw}' is not an Integer") from None
        elif t == "Boolean":
            if raw not in ("true", "false", "1", "0"):
                raise CosimError(f"{where}: '{raw}' is not a Boolean")
            value = raw in ("true", "1")
        elif t in ("String", "Enumeration"):  # an Enumeration is bound by its item's name
            value = raw
        else:
            raise CosimError(f"{where}: parameters of type {t} are not supported")
        return ParameterValue(name, t, value, origin)
    raise CosimError(f"{origin}: '{owner}': parameter '{name}' has no typed value")


def _connection(conn, label: Path) -> Connection:
    factor, offset = 1.0, 0.0
    for child in conn:
        local = child.tag.rsplit("}", 1)[-1]
        if local == "LinearTransformation":
            factor = _float(child.get("factor", "1"), label, "LinearTransformation factor")
            offset = _float(child.get("offset", "0"), label, "LinearTransformation offset")
        elif local not in ("ConnectionGeometry", "Annotations"):
            raise CosimError(f"{label}: connection {conn.get('startElement')}.{conn.get('startConnector')} -> "
                             f"{conn.get('endElement')}.{conn.get('endConnector')}: {local} is not supported")
    return Connection(conn.get("startElement") or "", conn.get("startConnector"),
                      conn.get("endElement") or "", conn.get("endConnector"), factor, offset)


def _float(raw, label, what) -> float | None:
    if raw is None:
        return None
    try:
        return float(raw)
    except ValueError:
        raise CosimError(f"{label}: {what} '{raw}' is not a number") from None
