"""What a native FMU's ELF binary needs and offers, read from the file itself (no binutils): the glibc symbol
versions it requires and the functions it exports. For ``validate``: which glibc a Linux binary loads on.

Only 64-bit little-endian ELF (linux64, aarch64-linux) is read; anything else raises ValueError.
"""
from __future__ import annotations

import re
import struct
from pathlib import Path

SHT_DYNSYM, SHT_GNU_VERNEED = 11, 0x6FFFFFFE
STB_GLOBAL, STT_FUNC = 1, 2


def _sections(data: bytes):
    if data[:4] != b"\x7fELF" or data[4] != 2 or data[5] != 1:
        raise ValueError("not a 64-bit little-endian ELF file")
    shoff, = struct.unpack_from("<Q", data, 0x28)
    shentsize, shnum = struct.unpack_from("<HH", data, 0x3A)
    out = []
    for i in range(shnum):
        _, sh_type, _, _, off, size, link, _, _, entsize = struct.unpack_from("<IIQQQQIIQQ", data, shoff + i * shentsize)
        out.append((sh_type, off, size, link, entsize))
    return out


def _string(data: bytes, table_offset: int, index: int) -> str:
    end = data.index(b"\0", table_offset + index)
    return data[table_offset + index:end].decode()


def glibc_versions(path: Path | str) -> list[tuple[int, ...]]:
    """Every GLIBC_x.y symbol version the binary requires, sorted (empty when it needs none)."""
    data = Path(path).read_bytes()
    sections = _sections(data)
    found = set()
    for sh_type, off, size, link, _ in sections:
        if sh_type != SHT_GNU_VERNEED:
            continue
        strtab = sections[link][1]
        pos = off
        while True:
            _, cnt, _, aux, nxt = struct.unpack_from("<HHIII", data, pos)
            apos = pos + aux
            for _ in range(cnt):
                _, _, _, name, anext = struct.unpack_from("<IHHII", data, apos)
                m = re.fullmatch(r"GLIBC_([0-9.]+)", _string(data, strtab, name))
                if m:
                    found.add(tuple(int(p) for p in m.group(1).split(".")))
                apos += anext
            if not nxt:
                break
            pos += nxt
    return sorted(found)


def exported_functions(path: Path | str) -> set[str]:
    """Names of the global functions the binary defines in its dynamic symbol table."""
    data = Path(path).read_bytes()
    sections = _sections(data)
    names = set()
    for sh_type, off, size, link, entsize in sections:
        if sh_type != SHT_DYNSYM:
            continue
        strtab = sections[link][1]
        for pos in range(off, off + size, entsize):
            name, info, _, shndx, _, _ = struct.unpack_from("<IBBHQQ", data, pos)
            if info >> 4 == STB_GLOBAL and info & 0xF == STT_FUNC and shndx != 0:
                names.add(_string(data, strtab, name))
    return names
