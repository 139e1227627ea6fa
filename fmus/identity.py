"""Which FMU a file is: its modelIdentifier and GUID, read from its modelDescription.xml.

The builder checks every FMU it writes (:func:`check_built_fmu`: the modelIdentifier is the file name, the archive
holds this platform's binary) before giving it its name and recording its GUID in the build manifest.
"""
from __future__ import annotations

import zipfile
from pathlib import Path
from xml.etree import ElementTree

from plant.errors import UserInputError


def fmu_identity(fmu: Path | str) -> tuple[str | None, str | None]:
    """``(modelIdentifier of its co-simulation interface, guid)`` of an FMU archive (None where absent; FMI 3.0's
    instantiationToken is its guid); a one-line
    :class:`~plant.errors.UserInputError` naming the file when it is not an FMU archive."""
    try:
        with zipfile.ZipFile(fmu) as zf:
            root = ElementTree.fromstring(zf.read("modelDescription.xml"))
    except (OSError, KeyError, zipfile.BadZipFile, ElementTree.ParseError) as exc:
        raise UserInputError(f"{fmu}: cannot read its modelDescription.xml ({' '.join(str(exc).split())}); "
                             "expected an FMU archive") from None
    cosim = root.find("CoSimulation")
    return (None if cosim is None else cosim.get("modelIdentifier")), root.get("guid", root.get("instantiationToken"))


def check_built_fmu(fmu: Path | str, name: str) -> str | None:
    """Check an FMU the builder wrote (``fmu`` may be its temporary name): its modelIdentifier is ``name`` and it
    holds a binary for this platform; returns its GUID. A one-line :class:`~plant.errors.UserInputError` naming the
    file otherwise (such an FMU is never recorded as built)."""
    from fmpy import platform, platform_tuple, sharedLibraryExtension

    identifier, guid = fmu_identity(fmu)
    with zipfile.ZipFile(fmu) as zf:
        fmi3 = ElementTree.fromstring(zf.read("modelDescription.xml")).get("fmiVersion", "").startswith("3")
    platform = platform_tuple if fmi3 else platform
    if identifier != name:
        raise UserInputError(f"{fmu}: the builder wrote an FMU whose modelIdentifier is {identifier!r}; "
                             f"expected {name!r}")
    binary = f"binaries/{platform}/{name}{sharedLibraryExtension}"
    with zipfile.ZipFile(fmu) as zf:
        if binary not in zf.namelist():
            raise UserInputError(f"{fmu}: the builder wrote an FMU without {binary}; expected a binary for this "
                                 "platform")
    return guid


def is_built(fmu: Path | str, name: str, guid: str | None) -> bool:
    """Whether ``fmu`` is the FMU ``name`` with GUID ``guid`` (None: any GUID), as the build recorded it."""
    try:
        identifier, found = fmu_identity(fmu)
    except UserInputError:
        return False
    return identifier == name and (guid is None or found == guid)


_REBUILD = " remove it, and the next run builds it again"


def check_fmus(folder: Path | str, names) -> None:
    """Check that each FMU ``<folder>/<name>.fmu`` is the one the build wrote: its modelIdentifier is its file name
    and its GUID the one the build manifest (:data:`fmus.kinds.MANIFEST`, ``guids``) recorded. A one-line
    :class:`~cosim.master.errors.CosimError` naming the file (its ``file``) otherwise: a file copied or rebuilt
    elsewhere would be co-simulated under the wrong name."""
    import json

    from cosim.master.errors import CosimError

    from .kinds import MANIFEST

    folder = Path(folder)
    try:
        guids = json.loads((folder / MANIFEST).read_text()).get("guids", {})
    except (OSError, ValueError, AttributeError):
        guids = {}
    for name in names:
        fmu = folder / f"{name}.fmu"
        try:
            identifier, guid = fmu_identity(fmu)
        except UserInputError as exc:
            raise CosimError(str(exc), file=fmu) from None
        if identifier != name:
            raise CosimError(f"{fmu}: its modelIdentifier is {identifier!r}; expected {name!r}, its file name (another "
                             f"FMU copied under this name?{_REBUILD})", file=fmu)
        if guid != guids.get(name):
            raise CosimError(f"{fmu}: its GUID {guid} is not the {guids.get(name) or 'GUID'} that {folder / MANIFEST} "
                             f"records; expected the FMU the build wrote (copied from another build?{_REBUILD})", file=fmu)
