"""The two kinds of FMU upfc-cosim builds, and the folder layout that holds them.

``upfc-cosim build --out build/fmus`` writes one folder per kind, each complete on its own (FMUs, their
cross-check data, one SSP file per controller set, ``build-manifest.json`` naming the kind)::

    build/fmus/native/       C FMUs, FMI 2.0 (Co-Simulation and Model Exchange): binaries for this platform (all
                             five with --cross) and sources/; no Python needed
    build/fmus/native-fmi3/  the same C FMUs under FMI 3.0 (Co-Simulation and Model Exchange), binaries under
                             FMI 3.0's platform tuples (x86_64-linux ...), sources/ with buildDescription.xml
    build/fmus/python/   pythonfmu FMUs: the host needs CPython with NumPy (docs/fmus.md)

The FMU and SSP file names are the same in both folders, so an SSP file of one kind runs the other's FMUs when
copied beside them. :func:`resolve` turns a ``--fmu-dir`` (the layout's root, or one kind's folder) and an optional
``--kind`` into the folder of one kind.
"""
from __future__ import annotations

import json
from pathlib import Path

from plant.errors import UserInputError

KINDS = ("native", "native-fmi3", "python")
#: The kinds compiled from C (they need a C compiler), and the FMI version of each.
NATIVE_KINDS = {"native": "2.0", "native-fmi3": "3.0"}
MANIFEST = "build-manifest.json"
BUILD_FILES = ("*.fmu", "*_in.csv", "*_ref.csv", "*_ref.opt", "*.ssp", MANIFEST, "native-manifest.json*", "cases",
               ".*")
"""What a folder of one kind holds (glob patterns): FMUs, cross-check data, SSP files, manifests, the study's
``cases/`` SSP files and hidden temporaries. ``build --out`` writes only into a folder holding nothing else (the
layout's root: a folder per kind, or an older build of one kind)."""


def kind_of(folder: Path | str) -> str | None:
    """The kind of FMU a built folder holds (its manifest's ``kind``; a manifest without one is the Python kind,
    as every build before native FMUs wrote), or None when ``folder`` holds no build."""
    try:
        manifest = json.loads((Path(folder) / MANIFEST).read_text())
    except (OSError, ValueError):
        return None
    kind = manifest.get("kind", "python") if isinstance(manifest, dict) else None
    return kind if kind in KINDS else None


def compiler_available() -> bool:
    """True when a C compiler for this machine is found (``$CC``, cc, gcc or clang on PATH)."""
    from fmus.native.compiler import host_compiler

    return host_compiler() is not None


def default_kind(root: Path | str) -> str:
    """native where it was built (or can be: a C compiler exists and nothing is built yet), else python."""
    root = Path(root)
    if kind_of(root / "native"):
        return "native"
    if kind_of(root / "python"):
        return "python"
    return "native" if compiler_available() else "python"


def resolve(fmu_dir: Path | str, kind: str | None = None) -> tuple[Path, str]:
    """``(folder of one kind, kind)`` for ``fmu_dir`` and ``kind`` (None: :func:`default_kind`).

    ``fmu_dir`` is either the layout's root (``build/fmus``: the kind's subfolder is used) or a folder that already
    holds one kind's build (used as it is; naming another kind is an error).
    """
    if kind is not None and kind not in KINDS:
        raise UserInputError(f"--kind {kind!r}: expected one of {', '.join(KINDS)}")
    folder = Path(fmu_dir)
    own = kind_of(folder)
    if own is not None:
        if kind is not None and kind != own:
            raise UserInputError(f"--fmu-dir {folder} holds {own} FMUs, not {kind} "
                                 f"(give the build folder above it, or --kind {own})")
        return folder, own
    kind = kind or default_kind(folder)
    return folder / kind, kind
