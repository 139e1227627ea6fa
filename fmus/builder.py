"""Build every FMU (pythonfmu), its cross-check data and one SSP file per controller set; skip what is up to date.

``build(out_dir, sets=("published", "pi"))`` writes into ``out_dir``:

* ``upfc_plant.fmu``, ``upfc_damping.fmu``, ``upfc_<set>_kpe2.fmu``, ``upfc_<set>_kvdc.fmu``;
* ``<fmu>_in.csv``, ``<fmu>_ref.csv``, ``<fmu>_ref.opt`` beside each FMU (fmi-cross-check layout);
* ``<set>.ssp`` per set;
* ``build-manifest.json``: the fingerprint of each output, so a second call rebuilds only what changed, and the
  GUID of each FMU (``guids``), which run and report check before using it (:func:`fmus.identity.check_fmus`).

Each FMU bundles in ``resources/`` its slave script and its runtime package (:mod:`fmus.runtime`: the FMI face and
either a copy of ``plant/`` or the LTI kernel and its matrix exponential), so it runs on any host with Python and
NumPy (no FMU imports SciPy: tests/test_fmu_portable.py), without upfc-cosim installed. Module names
inside FMUs are content-addressed (:mod:`fmus.components`).
"""
from __future__ import annotations

import hashlib
import json
import shutil
import sys
import tempfile
import zipfile
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path

from cosim.master.outputs import atomic_file, write_text

from . import components as comp
from .identity import check_built_fmu, fmu_identity, is_built
from .kinds import KINDS, MANIFEST, NATIVE_KINDS
from .ssp import DEFAULT_SCENARIO, SspScenario, system_structure, write_ssp

#: Bump when the builder's output format changes (invalidates every fingerprint).
BUILDER_VERSION = "4"
DEFAULT_SETS = ("published", "pi")


@dataclass
class BuildResult:
    """What a build produced (paths) and what it had to redo."""

    out_dir: Path
    fmus: dict[str, Path] = field(default_factory=dict)
    ssp: dict[str, Path] = field(default_factory=dict)
    built: list[str] = field(default_factory=list)
    skipped: list[str] = field(default_factory=list)


def default_sets() -> tuple[str, ...]:
    """published and pi, plus mu once its design file exists."""
    from controllers.definitions import available_sets

    return tuple(s for s in available_sets())


def _stage(component: comp.Component, stage: Path) -> tuple[Path, list[Path]]:
    """Lay out the slave script and its runtime package in ``stage``; returns (script, project files)."""
    script = stage / f"{component.module}.py"
    script.write_text(component.script)
    package = stage / component.package
    package.mkdir()
    for name, src in component.runtime:
        dst = package / name
        if src.is_dir():
            shutil.copytree(src, dst, ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
        else:
            shutil.copy2(src, dst)
    return script, [package]


def _installed_pythonfmu_init() -> Path:
    """``__init__.py`` of the installed pythonfmu distribution (the one with ``resources/binaries``)."""
    from importlib import metadata

    from plant.errors import UserInputError

    try:
        init = Path(metadata.distribution("pythonfmu").locate_file("pythonfmu/__init__.py"))
    except metadata.PackageNotFoundError:
        init = None
    if init is None or not init.is_file():
        raise UserInputError("the Python FMUs are built with pythonfmu, which is not installed "
                             "(pip install pythonfmu)")
    return init.resolve()


def _named(names: tuple[str, ...]) -> list[str]:
    """The modules in sys.modules that are one of the packages ``names`` or inside one."""
    return [m for m in sys.modules if m in names or m.startswith(tuple(n + "." for n in names))]


def _build_imports(component: comp.Component):
    """:func:`installed_pythonfmu` for a component's build: its slave script and runtime package imported fresh."""
    return installed_pythonfmu((component.package, component.module))


@contextmanager
def installed_pythonfmu(own: tuple[str, ...] = ()):
    """Yield the installed pythonfmu package; while the block runs, ``pythonfmu`` and the modules ``own`` (a slave
    script's and its packages' names) are imported fresh, from the installed distribution and the build's own
    folder. Afterwards the process's own modules of those names are put back. Use it around any
    ``FmuBuilder.build_FMU`` in a process that may have run a Python FMU.

    A process that has run a Python FMU holds the copy of pythonfmu bundled in that FMU's ``resources/`` (its
    slave code put that folder on sys.path) and that FMU's runtime package, whose slave classes derive from that
    copy's ``Fmi2Slave``. The bundled copy has no ``resources/binaries``: an FMU built with it has no binaries. So
    the installed pythonfmu is loaded from its own location, whatever sys.path says, and so that the slave class
    derives from its ``Fmi2Slave``, the runtime package is not taken from sys.modules either. FMUs already loaded
    keep their modules."""
    import importlib.util

    init = _installed_pythonfmu_init()
    own = tuple(own)
    saved = {m: sys.modules.pop(m) for m in _named(("pythonfmu",) + own)}
    installed = saved.get("pythonfmu")
    if installed is not None and Path(getattr(installed, "__file__", "") or "").resolve() == init:
        for name in _named(("pythonfmu",)):         # the installed one was imported already: keep using it
            sys.modules[name] = saved.pop(name)
    try:
        if "pythonfmu" not in sys.modules:
            spec = importlib.util.spec_from_file_location("pythonfmu", init,
                                                          submodule_search_locations=[str(init.parent)])
            module = importlib.util.module_from_spec(spec)
            sys.modules["pythonfmu"] = module
            spec.loader.exec_module(module)
        yield sys.modules["pythonfmu"]
    finally:
        for name in _named(own + (("pythonfmu",) if "pythonfmu" in saved else ())):
            del sys.modules[name]                    # what this build imported from its staging folder
        sys.modules.update(saved)


def _build_fmu(component: comp.Component, out_dir: Path) -> tuple[Path, str]:
    """Run pythonfmu's builder for one component, leaving the caller's sys.path and sys.modules as they were;
    returns the FMU and its GUID.

    pythonfmu imports the slave script (and so the bundled modules) from the staging folder to write the
    modelDescription, and leaves that folder on sys.path; both are undone here (:func:`_build_imports`). The FMU is checked
    (:func:`fmus.identity.check_built_fmu`) before it gets its name.
    """
    saved_path = list(sys.path)
    with tempfile.TemporaryDirectory(prefix=f"{component.name}_") as tmp, _build_imports(component) as pythonfmu:
        try:
            script, files = _stage(component, Path(tmp))
            dest = out_dir / f"{component.name}.fmu"
            with atomic_file(dest) as partial:  # never leave a half-written FMU under its name
                pythonfmu.FmuBuilder.build_FMU(script, dest=partial, project_files=files,
                                               canGetAndSetFMUstate=True, canSerializeFMUstate=True)
                _add_documentation(partial)
                guid = check_built_fmu(partial, component.name)  # before it gets its name
            return dest, guid
        finally:
            sys.path[:] = saved_path


def _add_documentation(fmu: Path) -> None:
    """Add documentation/index.html (the model description as a readable table) to the FMU archive."""
    import html

    from fmpy import read_model_description

    md = read_model_description(str(fmu))
    rows = "\n".join(
        f"<tr><td><code>{html.escape(v.name)}</code></td><td>{v.causality}</td><td>{v.type}</td>"
        f"<td>{html.escape(v.unit or '')}</td><td>{html.escape(str(v.start) if v.start is not None else '')}</td>"
        f"<td>{html.escape(v.description or '')}</td></tr>" for v in md.modelVariables)
    deps = "\n".join(
        f"<li><code>{u.variable.name}</code> depends directly on: "
        f"{', '.join(d.name for d in u.dependencies) or 'no input'}</li>" for u in md.outputs)
    page = f"""<!DOCTYPE html>
<html><head><meta charset="utf-8"><title>{html.escape(md.modelName)}</title></head><body>
<h1>{html.escape(md.modelName)}</h1>
<p>{html.escape(md.description or '')}</p>
<p>FMI 2.0 co-simulation FMU built by upfc-cosim with pythonfmu. The host needs CPython with NumPy; a non-Python
host must preload a shared libpython (see docs/fmus.md of upfc-cosim).</p>
<table border="1" cellspacing="0" cellpadding="3">
<tr><th>variable</th><th>causality</th><th>type</th><th>unit</th><th>start</th><th>description</th></tr>
{rows}
</table>
<h2>Direct feed-through</h2><ul>{deps}</ul>
</body></html>
"""
    with zipfile.ZipFile(fmu, "a") as zf:
        zf.writestr("documentation/index.html", page)


def _load_manifest(out_dir: Path) -> dict:
    try:
        return json.loads((out_dir / MANIFEST).read_text())
    except (OSError, ValueError):
        return {}


def build(out_dir: Path | str, sets=None, force: bool = False, scenario: SspScenario = DEFAULT_SCENARIO,
          log=None, kind: str = "python", cross: bool = False) -> BuildResult:
    """Build the FMUs of one ``kind`` (:data:`fmus.kinds.KINDS`), their cross-check data and one SSP file per set
    into ``out_dir``; skip up-to-date outputs.

    ``sets`` defaults to every available set (``published``, ``pi``, and ``mu`` once designed). ``force``
    rebuilds everything. ``log`` (callable taking a str) reports progress. ``cross`` (native kind): binaries for
    every platform, from the ``ziglang`` package's compiler. The manifest records the kind (:func:`fmus.kinds.kind_of`).
    """
    from plant.errors import UserInputError

    if kind not in KINDS:
        raise UserInputError(f"FMU kind {kind!r}: expected one of {', '.join(KINDS)}")
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    sets = tuple(default_sets() if sets is None else sets)
    say = log or (lambda msg: None)
    manifest = {} if force else _load_manifest(out_dir)
    if manifest.get("kind", "python") != kind:
        manifest = {}                       # another kind's build: its fingerprints say nothing about this one
    manifest["kind"] = kind
    result = BuildResult(out_dir)
    if kind in NATIVE_KINDS:
        from .native.build import build_native_fmus

        built: list[str] = []
        result.fmus = build_native_fmus(out_dir, sets, cross=cross, force=force, log=say, built=built,
                                        fmi_version=NATIVE_KINDS[kind])
        result.built += built
        result.skipped += [n for n in result.fmus if n not in built]
    else:
        _build_python_fmus(out_dir, sets, manifest, result, say)
    # what run/report check each FMU against before using it (fmus.identity.check_fmus): this build's FMUs, and
    # those of the folder's other sets built before (a build of one set left the others unrecorded, so their next
    # run rebuilt them)
    guids = {name: guid for name, guid in dict(manifest.get("guids") or {}).items()
             if (out_dir / f"{name}.fmu").is_file()}
    guids.update({name: fmu_identity(path)[1] for name, path in result.fmus.items()})
    manifest["guids"] = guids
    _write_ssp_files(out_dir, sets, scenario, manifest, result, say)
    write_text(out_dir / MANIFEST, json.dumps(manifest, indent=1, sort_keys=True))
    return result


def _build_python_fmus(out_dir: Path, sets: tuple, manifest: dict, result: BuildResult, say) -> None:
    from .crosscheck import reference_for, write_cross_check

    components = comp.components_for(sets)  # raises UserInputError for an unknown / unavailable set
    for name, component in components.items():
        fp = component.fingerprint(BUILDER_VERSION)
        fmu = out_dir / f"{name}.fmu"
        ref_files = [out_dir / f"{name}{suffix}" for suffix in ("_in.csv", "_ref.csv", "_ref.opt")]
        recorded = manifest.get("guids", {}).get(name)    # None: a build from before GUIDs were recorded
        if manifest.get(name) == fp and is_built(fmu, name, recorded) and all(p.is_file() for p in ref_files):
            result.skipped.append(name)
        else:
            say(f"building {fmu.name}")
            _build_fmu(component, out_dir)
            write_cross_check(out_dir, name, *reference_for(component))
            manifest[name] = fp
            result.built.append(name)
        result.fmus[name] = fmu


def _write_ssp_files(out_dir: Path, sets: tuple, scenario: SspScenario, manifest: dict, result: BuildResult,
                     say) -> None:
    for set_name in sets:
        ssp = out_dir / f"{set_name}.ssp"
        # the SSP archive embeds the FMU files themselves: key it on their bytes (a rebuild has a new GUID)
        key = json.dumps([system_structure(set_name, scenario).decode(),
                          [hashlib.sha256((out_dir / f"{n}.fmu").read_bytes()).hexdigest()
                           for n in sorted(set(comp.set_fmu_names(set_name).values()))]])
        fp = hashlib.sha256(key.encode()).hexdigest()
        if manifest.get(f"ssp:{set_name}") == fp and ssp.is_file():
            result.skipped.append(ssp.name)
        else:
            say(f"writing {ssp.name}")
            write_ssp(ssp, set_name, out_dir, scenario)      # atomic: see fmus.ssp.write_ssp
            manifest[f"ssp:{set_name}"] = fp
            result.built.append(ssp.name)
        result.ssp[set_name] = ssp


def is_up_to_date(out_dir: Path | str, sets=None) -> bool:
    """True when ``build(out_dir, sets)`` would skip everything (for 'build if missing or stale')."""
    out_dir = Path(out_dir)
    sets = tuple(default_sets() if sets is None else sets)
    manifest = _load_manifest(out_dir)
    for name, component in comp.components_for(sets).items():
        if manifest.get(name) != component.fingerprint(BUILDER_VERSION) or not (out_dir / f"{name}.fmu").is_file():
            return False
    return all((out_dir / f"{s}.ssp").is_file() and f"ssp:{s}" in manifest for s in sets)
