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
    """``(modelIdentifier of its co-simulation interface, guid)`` of an FMU archive (None where absent); a one-line
    :class:`~plant.errors.UserInputError` naming the file when it is not an FMU archive."""
    try:
        with zipfile.ZipFile(fmu) as zf:
            root = ElementTree.fromstring(zf.read("modelDescription.xml"))
    except (OSError, KeyError, zipfile.BadZipFile, ElementTree.ParseError) as exc:
        raise UserInputError(f"{fmu}: cannot read its modelDescription.xml ({' '.join(str(exc).split())}); "
                             "expected an FMU archive") from None
    cosim = root.find("CoSimulation")
    return (None if cosim is None else cosim.get("modelIdentifier")), root.get("guid")


def check_built_fmu(fmu: Path | str, name: str) -> str | None:
    """Check an FMU the builder wrote (``fmu`` may be its temporary name): its modelIdentifier is ``name`` and it
    holds a binary for this platform; returns its GUID. A one-line :class:`~plant.errors.UserInputError` naming the
    file otherwise (such an FMU is never recorded as built)."""
    from fmpy import platform, sharedLibraryExtension

    identifier, guid = fmu_identity(fmu)
    if identifier != name:
        raise UserInputError(f"{fmu}: the builder wrote an FMU whose modelIdentifier is {identifier!r}; "
                             f"expected {name!r}")
    binary = f"binaries/{platform}/{name}{sharedLibraryExtension}"
    with zipfile.ZipFile(fmu) as zf:
        if binary not in zf.namelist():
            raise UserInputError(f"{fmu}: the builder wrote an FMU without {binary}; expected a binary for this "
                                 "platform")
    return guid
