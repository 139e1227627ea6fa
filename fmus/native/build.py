"""Build the native FMUs: ``build_native_fmus(out_dir, sets) -> {fmu name: path}``.

For each FMU (the plant, the shared damping controller, each set's kpe2 and kvdc) the builder generates the
variable table, the identity and the controller's matrices (:mod:`fmus.native.generate`), the modelDescription
(:mod:`fmus.native.model_description`), compiles ``fmu.c`` with the host's C compiler (and, with ``cross=True``
and the ``ziglang`` package, for every platform of :data:`fmus.native.compiler.CROSS_TARGETS`), and zips::

    modelDescription.xml
    binaries/<platform>/<fmu>.so|.dll|.dylib
    sources/   fmu.c and everything it includes (model, FMI layer, FMPy's FMI headers); FMI 3.0: buildDescription.xml

``fmi_version="3.0"`` builds the FMI 3.0 twins (the ``native-fmi3`` kind): the same model code under the FMI 3.0
layer, its modelDescription, binaries under FMI 3.0's platform tuples (``binaries/x86_64-linux`` ...).

An FMU whose GUID (a hash of every source and of its model description) is unchanged and whose file exists is not
rebuilt (``force``: it is). Its cross-check data is computed again only when what it is computed from changed
(:func:`cross_check_key`, also under ``force``). Each archive is written under a temporary name and renamed when
complete. The FMUs are built side by side (:data:`BUILD_WORKERS` threads, a compiler process each), the plant first,
while the controllers are made.
"""
from __future__ import annotations

import hashlib
import json
import os
import tempfile
import zipfile
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from plant.errors import UserInputError

from ..identity import check_built_fmu, is_built
from . import compiler as cc
from .generate import config_header, guid_for, source_files
from .model_description import build_description, model_description, model_description3
from .variables import ModelInfo, controller_model, controller_spec, plant_model, with_time

MANIFEST = "native-manifest.json"
#: Threads that generate, compile (a compiler process each) and zip FMUs side by side: one per core (at least two).
BUILD_WORKERS = max(2, os.cpu_count() or 1)


def _version() -> str:
    try:
        from importlib.metadata import version

        return version("upfc-cosim")
    except Exception:  # noqa: BLE001 - not installed: a source checkout
        return "0.1.0"


@dataclass(frozen=True)
class NativeComponent:
    """One native FMU to build: its model (variables, description), its kind and (controllers) K's matrices."""

    info: ModelInfo
    kind: str
    matrices: tuple | None = None
    controller: object = None  # controllers.definitions.Controller of a controller FMU

    @property
    def name(self) -> str:
        return self.info.name


def native_components(sets) -> dict[str, NativeComponent]:
    """Every native FMU the controller sets need (plant and damping once), by FMU name."""
    from fmus.components import PLANT_FMU

    return {PLANT_FMU: NativeComponent(plant_model(), "plant"), **dict(_controller_components(sets))}


def _controller_components(sets):
    """(FMU name, component) of each controller FMU of ``sets`` (damping once), one at a time: the builder starts
    compiling each as soon as it is made."""
    from controllers.definitions import controller_set

    from fmus.components import DAMPING_FMU, controller_fmu_name

    damping_done = False
    for set_name in sets:
        ctrls = controller_set(set_name)
        slots = [("kpe2", set_name), ("kvdc", set_name)] + ([] if damping_done else [("damping", "all")])
        for slot, label in slots:
            name = controller_fmu_name(set_name, slot)
            damping_done = damping_done or name == DAMPING_FMU
            spec = controller_spec(name, ctrls[slot], label)
            yield name, NativeComponent(controller_model(spec), "controller",
                                        (spec["A"], spec["B"], spec["C"], spec["D"]), ctrls[slot])


def _info(component: NativeComponent, fmi_version: str) -> ModelInfo:
    return with_time(component.info) if fmi_version == "3.0" else component.info


def _description(component: NativeComponent, guid: str, version: str, fmi_version: str) -> bytes:
    if fmi_version == "3.0":
        return model_description3(_info(component, fmi_version), guid, version)
    return model_description(component.info, guid, version)


def _platform_folder(compiler: cc.Compiler, fmi_version: str) -> str:
    return cc.fmi3_platform(compiler) if fmi_version == "3.0" else compiler.platform


def _sources_and_guid(component: NativeComponent, compilers: list[cc.Compiler], version: str,
                      fmi_version: str = "2.0"):
    """The FMU's generated and static sources, and its GUID (sources, model description, target platforms)."""
    files = source_files(_info(component, fmi_version), component.kind, component.matrices, fmi_version)
    if fmi_version == "3.0":
        files["buildDescription.xml"] = build_description(component.info)
    md_probe = _description(component, "", version, fmi_version)
    targets = json.dumps([[c.command[-1], c.platform] for c in compilers])
    return files, guid_for(files, md_probe.decode() + targets)


def _write_fmu(component: NativeComponent, files: dict, guid: str, out_dir: Path, compilers: list[cc.Compiler],
               version: str, fmi_version: str = "2.0") -> str:
    files = dict(files)
    files["config.h"] = config_header(component.name, guid, version).encode()
    # the stage and the compilers' folder are temporary directories: removed also when a compile fails
    with tempfile.TemporaryDirectory(prefix=f"{component.name}_") as tmp, \
            tempfile.TemporaryDirectory(prefix=f"{component.name}_build_") as build:
        stage = Path(tmp)
        src = stage / "sources"
        src.mkdir()
        for name, data in files.items():
            (src / name).write_bytes(data)
        (stage / "modelDescription.xml").write_bytes(_description(component, guid, version, fmi_version))
        for comp in compilers:  # compile beside the stage; only the library goes into binaries/ (no .pdb, .lib)
            lib = comp.compile(src, "fmu.c", Path(build) / comp.platform / f"{component.name}{comp.suffix}")
            target = stage / "binaries" / _platform_folder(comp, fmi_version) / lib.name
            target.parent.mkdir(parents=True, exist_ok=True)
            lib.replace(target)
        partial = out_dir / f"{component.name}.partial.fmu"
        try:
            with zipfile.ZipFile(partial, "w", zipfile.ZIP_DEFLATED) as zf:
                for path in sorted(stage.rglob("*")):
                    if path.is_file():
                        zf.write(path, path.relative_to(stage).as_posix())
            check_built_fmu(partial, component.name)   # this platform's binary is in, before it gets its name
            partial.replace(out_dir / f"{component.name}.fmu")
        finally:
            partial.unlink(missing_ok=True)
    return guid


CROSS_CHECK_SUFFIXES = ("_in.csv", "_ref.csv", "_ref.opt")


def cross_check_key(component: NativeComponent) -> str:
    """A hash of everything a component's cross-check data is computed from: the sources of fmus/crosscheck.py and
    of the plant package (plant) or the LTI kernel (controllers), a controller's matrices, and the versions of NumPy
    and FMPy (which writes the CSV files). Equal keys give equal files, so a rebuild (``force`` too) reuses them."""
    import fmpy

    import controllers.expm
    import controllers.lti_kernel
    import fmus.crosscheck
    import plant

    h = hashlib.sha256(f"numpy {np.__version__} fmpy {fmpy.__version__}".encode())
    sources = [Path(fmus.crosscheck.__file__)]
    if component.kind == "plant":
        sources += sorted(Path(plant.__file__).parent.glob("*.py"))
    else:
        sources += [Path(controllers.lti_kernel.__file__), Path(controllers.expm.__file__)]
        for m in component.controller.matrices:
            m = np.asarray(m, float)
            h.update(repr(m.shape).encode() + m.tobytes())
    for path in sources:
        h.update(path.name.encode() + b"\0" + path.read_bytes())
    return h.hexdigest()


def write_cross_check_data(component: NativeComponent, out_dir: Path) -> None:
    """``<fmu>_in.csv``, ``<fmu>_ref.csv``, ``<fmu>_ref.opt`` beside the FMU (the Python kind's cross-check data,
    computed from the library: :mod:`fmus.crosscheck`), so ``fmus.validation.validate_dir`` checks it."""
    from fmus.crosscheck import controller_reference, plant_reference, write_cross_check

    inputs, reference = plant_reference() if component.kind == "plant" else controller_reference(component.controller)
    write_cross_check(out_dir, component.name, inputs, reference)


def build_native_fmus(out_dir: Path | str, sets=None, *, cross: bool = False, force: bool = False,
                      compiler: cc.Compiler | None = None, cross_check: bool = True, log=None,
                      built: list | None = None, fmi_version: str = "2.0") -> dict[str, Path]:
    """Build the native FMUs of ``sets`` (default: every available set) into ``out_dir``; returns name -> path.

    ``cross``: binaries for every platform of :data:`fmus.native.compiler.CROSS_TARGETS` from zig's compiler (the
    ``ziglang`` package) instead of the host's; ``force``: compile every FMU even when it is up to date (the
    cross-check data is still reused when its key is unchanged); ``compiler``: a host compiler to use instead of the
    one found; ``cross_check``: write each FMU's cross-check data beside it; ``built``: a list the names of the
    FMUs whose files had to be (re)written are appended to; ``fmi_version``: "2.0" (the native kind) or "3.0"
    (native-fmi3: the same FMU names, the FMI 3.0 layer and modelDescription).

    Raises :class:`UserInputError` when no C compiler is found, an unknown set is named or ``out_dir`` cannot be
    written; :class:`fmus.native.compiler.CompileError` (a UserInputError with the compiler's first error line) when
    ``$CC`` names no compiler or compiling fails. No temporary folder is left behind either way.
    """
    from controllers.definitions import available_sets, controller_set

    from fmus.components import PLANT_FMU

    out_dir = Path(out_dir)
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
        probe = out_dir / ".write-probe"
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as exc:
        raise UserInputError(f"native FMU folder {out_dir}: cannot write there ({exc.strerror})") from None
    if cross:  # every platform from zig, the Linux binaries pinned to glibc 2.17 (the host's cc may need newer)
        compilers = cc.cross_compilers()
        if not compilers:
            raise UserInputError("cross-compiling needs the ziglang package (pip install ziglang); "
                                 "without it, build for this machine only")
    else:
        host = compiler or cc.host_compiler()
        if host is None:
            raise UserInputError("no C compiler found ($CC, cc, gcc or clang): the native FMUs cannot be built")
        compilers = [host]
    say = log or (lambda msg: None)
    sets = tuple(available_sets() if sets is None else sets)
    for set_name in sets:  # an unknown or unavailable set is refused before anything is built
        if set_name not in available_sets():
            controller_set(set_name)
    version = _version()
    try:
        previous = json.loads((out_dir / MANIFEST).read_text())
    except (OSError, ValueError):
        previous = {}
    previous = previous if isinstance(previous, dict) else {}
    manifest = {} if force else dict(previous)

    def one(component: NativeComponent) -> tuple[dict, bool]:
        """Build what is not up to date: the FMU (its GUID; always with ``force``), its cross-check data (its key,
        also under ``force``: the same inputs give the same files). Returns (manifest entries, anything written)."""
        name = component.name
        files, guid = _sources_and_guid(component, compilers, version, fmi_version)
        entries = {name: guid}
        fmu_current = not force and previous.get(name) == guid and is_built(out_dir / f"{name}.fmu", name, guid)
        data_current = True
        if cross_check:
            entries[f"crosscheck:{name}"] = cross_check_key(component)
            data_current = previous.get(f"crosscheck:{name}") == entries[f"crosscheck:{name}"] and \
                all((out_dir / f"{name}{suffix}").is_file() for suffix in CROSS_CHECK_SUFFIXES)
        if not fmu_current:
            say(f"building native {name}.fmu" + (" (FMI 3.0)" if fmi_version == "3.0" else ""))
            entries[name] = _write_fmu(component, files, guid, out_dir, compilers, version, fmi_version)
        if not data_current:
            write_cross_check_data(component, out_dir)
        return entries, not (fmu_current and data_current)

    components = [(PLANT_FMU, NativeComponent(plant_model(), "plant")), *_controller_components(sets)]
    done = _in_threads(one, components)
    if built is not None:
        built += [name for name, (_, written) in done.items() if written]
    for entries, _ in done.values():
        manifest.update(entries)
    tmp_manifest = out_dir / (MANIFEST + ".partial")
    tmp_manifest.write_text(json.dumps(manifest, indent=1, sort_keys=True))
    tmp_manifest.replace(out_dir / MANIFEST)
    return {name: out_dir / f"{name}.fmu" for name in done}


def _in_threads(one, components) -> dict:
    """``{name: one(component)}``, the components built on :data:`BUILD_WORKERS` threads (each compile is a
    subprocess: the threads only wait on it).

    Every module a thread imports is imported here first, and while the threads run a Ctrl-C / SIGTERM of the
    command (its :class:`~cosim.master.interrupts.Interrupt`) is only recorded: the compiles under way finish (at
    most a few seconds), the others are cancelled, and Interrupted is raised once no thread runs. Raised at once
    instead, it could land in the middle of an import while a thread waited for that module's lock, and the
    command then hung for good in the pool's shut-down (seen under load: two threads waiting on the import lock).
    """
    from concurrent.futures import FIRST_EXCEPTION, wait
    from contextlib import nullcontext

    import fmus.crosscheck  # noqa: F401 - what write_cross_check_data and cross_check_key import in the threads
    import controllers.expm  # noqa: F401
    import controllers.lti_kernel  # noqa: F401
    from cosim.master.interrupts import installed

    interrupt = installed()
    with interrupt.deferred() if interrupt is not None else nullcontext():
        with ThreadPoolExecutor(max_workers=BUILD_WORKERS) as pool:
            futures = {name: pool.submit(one, component) for name, component in components}
            pending = set(futures.values())
            while pending and not (interrupt is not None and interrupt.requested):
                finished, pending = wait(pending, timeout=0.1, return_when=FIRST_EXCEPTION)
                if any(f.exception() is not None for f in finished):
                    break
            for future in pending:
                future.cancel()
    if interrupt is not None:
        interrupt.check()
    failed = [f for f in futures.values() if not f.cancelled() and f.exception() is not None]
    if failed:
        raise failed[0].exception()
    return {name: f.result() for name, f in futures.items()}


def extract_sources(fmu: Path | str, dest: Path | str) -> Path:
    """Unzip an FMU's ``sources/`` into ``dest`` (for an importer's own build); returns the sources folder."""
    dest = Path(dest)
    with zipfile.ZipFile(fmu) as zf:
        for member in zf.namelist():
            if member.startswith("sources/"):
                zf.extract(member, dest)
    return dest / "sources"


__all__ = ["build_native_fmus", "native_components", "extract_sources"]
