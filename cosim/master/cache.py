"""The unzip cache: FMU and SSP archives extracted once per content, shared by processes, bounded, clearable.

Where: ``$UPFC_COSIM_CACHE`` (a relative path is taken from the current folder), else ``$XDG_CACHE_HOME/upfc-cosim``
(if absolute), else ``~/.cache/upfc-cosim`` (never ``$TMPDIR``: a finished command leaves nothing there).
Layout: ``<root>/<kind>/<stem>-<sha256 prefix>/`` with ``kind`` ``fmus`` (an unzipped FMU, loaded by the master)
or ``ssp`` (an unpacked SSP archive: its SSD and FMUs).

Bound: at most ``$UPFC_COSIM_CACHE_MAX_ENTRIES`` entries (default 48) and ``$UPFC_COSIM_CACHE_MAX_MB`` MB (default
256), each a positive whole number, over both kinds; after each new entry the least recently used ones are evicted.
Commands call :func:`check_environment` before any work, so a bad setting is one line, not a failure after the first
extraction. An entry in use is never
evicted, so the bound can be exceeded by what running processes hold. Clear it with ``upfc-cosim cache clear``.

Concurrency, without locks: an entry is written into a private staging folder and renamed into place (atomic; a
process that loses the race uses the winner's copy). A process that uses an entry first touches it (its mtime is
the LRU clock) and then writes ``<entry>/.users/<pid>``; the write fails if the entry is gone, and the process
extracts it again. An entry is *in use* if it was touched in the last :data:`GRACE_S` seconds or a ``.users``
marker names a live process on this machine. Eviction renames an in-use-free entry to ``<root>/.trash-*`` and
checks the markers once more there (a user that arrived between the check and the rename); if one appeared the
entry is renamed back, else deleted. Files of a loaded FMU are never deleted while their process lives.
"""
from __future__ import annotations

import hashlib
import os
import shutil
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

KINDS = ("fmus", "ssp")
USERS = ".users"
GRACE_S = 60.0
"""An entry touched this recently is in use even before its user's marker is written (s)."""
DEFAULT_MAX_ENTRIES = 48
DEFAULT_MAX_MB = 256


def root() -> Path:
    """The cache folder (see the module docstring)."""
    return _root()[0]


def _root() -> tuple[Path, str]:
    """The cache folder and what chose it (named in errors)."""
    base = os.environ.get("UPFC_COSIM_CACHE")
    if base:    # relative: from the current folder (an FMU's location must be an absolute file URI)
        return Path(os.path.abspath(base)), "$UPFC_COSIM_CACHE"
    xdg = os.environ.get("XDG_CACHE_HOME")
    if xdg and os.path.isabs(xdg):   # a relative one is invalid, and ignored (XDG Base Directory specification)
        return Path(xdg) / "upfc-cosim", "the cache folder ($XDG_CACHE_HOME/upfc-cosim)"
    return Path.home() / ".cache" / "upfc-cosim", "the cache folder (~/.cache/upfc-cosim)"


def check_environment() -> "Bound":
    """Check the cache's settings before any work: the bound variables are positive whole numbers and the folder
    is one (or can be created) where files can be written. A one-line :class:`~cosim.master.errors.CosimError`
    naming the variable and its value otherwise; returns the bound."""
    from cosim.master.outputs import check_output

    bound = Bound.from_environment()
    folder, source = _root()
    check_output(folder, "folder", source)
    return bound


@dataclass(frozen=True)
class Bound:
    """The cache's size limit: entries and bytes."""

    max_entries: int
    max_bytes: int

    @classmethod
    def from_environment(cls) -> "Bound":
        from cosim.master.errors import CosimError

        def number(name, default):
            raw = os.environ.get(name)
            if raw is None or raw == "":
                return default
            try:
                value = int(raw)
            except ValueError:
                value = 0
            if value < 1:
                raise CosimError(f"${name}={raw!r}: expected a positive whole number")
            return value

        return cls(number("UPFC_COSIM_CACHE_MAX_ENTRIES", DEFAULT_MAX_ENTRIES),
                   number("UPFC_COSIM_CACHE_MAX_MB", DEFAULT_MAX_MB) * 1_000_000)


def digest_of(archive: Path | bytes) -> str:
    """The first 20 hex digits of the SHA-256 of ``archive``'s bytes (a file, or the bytes themselves): the
    entry's name."""
    if isinstance(archive, bytes):
        return hashlib.sha256(archive).hexdigest()[:20]
    h = hashlib.sha256()
    with open(archive, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()[:20]


def entry(kind: str, archive: Path, extract: Callable[[Path, Path], None]) -> Path:
    """The cache folder holding ``archive`` extracted by ``extract(archive, folder)``, marked as used by this
    process; extracted now if absent (then the cache is trimmed to its bound)."""
    return entry_of(kind, archive.stem, digest_of(archive), lambda folder: extract(archive, folder))


def entry_of(kind: str, stem: str, digest: str, extract: Callable[[Path], None]) -> Path:
    """:func:`entry` for content that is not a file here (an archive received as bytes): ``stem`` and ``digest``
    name the entry (:func:`digest_of` of the same bytes gives the same entry as the file would), ``extract(folder)``
    writes the content into an empty folder."""
    if kind not in KINDS:
        raise ValueError(kind)
    folder = root() / kind / f"{stem}-{digest}"
    for _ in range(3):
        if (folder / USERS).is_dir() and _mark(folder):
            return folder
        _extract_into(folder, extract)
        if _mark(folder):
            trim()
            return folder
    raise OSError(f"{folder}: the cache entry keeps disappearing (another process clearing the cache?)")


def _extract_into(folder: Path, extract) -> None:
    folder.parent.mkdir(parents=True, exist_ok=True)
    staging = Path(tempfile.mkdtemp(prefix=f".{folder.name}-", dir=folder.parent))
    try:
        extract(staging)
        (staging / USERS).mkdir()
        try:
            os.rename(staging, folder)
        except OSError:  # another process won the race: its copy is the same content
            pass
    finally:
        shutil.rmtree(staging, ignore_errors=True)


def _mark(folder: Path) -> bool:
    """Touch ``folder`` and record this process as its user; False if the entry vanished meanwhile."""
    try:
        os.utime(folder)
        (folder / USERS).mkdir(exist_ok=True)  # an entry written before markers existed gets its folder now
        (folder / USERS / str(os.getpid())).touch()
        return True
    except FileNotFoundError:
        return False


def _alive(pid: int) -> bool:
    if pid == os.getpid():
        return True
    if os.name == "nt":  # os.kill(pid, 0) would send CTRL_C_EVENT there
        import ctypes

        kernel32 = ctypes.windll.kernel32
        handle = kernel32.OpenProcess(0x1000, False, pid)  # PROCESS_QUERY_LIMITED_INFORMATION
        if not handle:
            return kernel32.GetLastError() == 5  # ERROR_ACCESS_DENIED: someone else's live process
        kernel32.CloseHandle(handle)
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # someone else's live process
        return True
    return True


def _live_users(folder: Path) -> list[int]:
    try:
        names = os.listdir(folder / USERS)
    except OSError:
        return []
    return [int(n) for n in names if n.isdigit() and _alive(int(n))]


def _in_use(folder: Path, now: float) -> bool:
    try:
        recent = now - folder.stat().st_mtime < GRACE_S
    except FileNotFoundError:
        return False
    return recent or bool(_live_users(folder))


def _size(folder: Path) -> int:
    total = 0
    for dirpath, _, files in os.walk(folder):
        for name in files:
            try:
                total += os.lstat(os.path.join(dirpath, name)).st_size
            except OSError:
                pass
    return total


@dataclass(frozen=True)
class Entry:
    path: Path
    last_used: float  # s since the epoch
    bytes: int


def entries() -> list[Entry]:
    """Every complete entry, least recently used first."""
    found = []
    for kind in KINDS:
        try:
            children = list((root() / kind).iterdir())
        except OSError:
            continue
        for child in children:
            if child.name.startswith(".") or not (child / USERS).is_dir():
                continue
            try:
                found.append(Entry(child, child.stat().st_mtime, _size(child)))
            except FileNotFoundError:
                continue
    return sorted(found, key=lambda e: e.last_used)


def _evict(folder: Path) -> bool:
    """Remove ``folder`` unless it is in use; True if removed."""
    trash = Path(tempfile.mkdtemp(prefix=".trash-", dir=root()))
    target = trash / folder.name
    try:
        os.rename(folder, target)
    except OSError:
        shutil.rmtree(trash, ignore_errors=True)
        return False
    if [p for p in _live_users(target) if p != os.getpid()]:  # a user arrived between the check and the rename
        try:
            os.rename(target, folder)
            shutil.rmtree(trash, ignore_errors=True)
        except OSError:
            pass  # a fresh copy took its place; the trash is removed once its users are gone
        return False
    shutil.rmtree(trash, ignore_errors=True)
    return True


STALE_STAGING_S = 3600.0
"""A staging folder older than this (s) was left by a killed extraction and is removed."""


def _empty_trash(now: float) -> None:
    for kind in KINDS:
        for staging in (root() / kind).glob(".*"):
            try:
                if now - staging.stat().st_mtime > STALE_STAGING_S:
                    shutil.rmtree(staging, ignore_errors=True)
            except FileNotFoundError:
                pass
    for trash in root().glob(".trash-*"):
        try:
            held = now - trash.stat().st_mtime < GRACE_S or any(_in_use(t, now) for t in trash.iterdir())
        except OSError:
            continue
        if not held:
            shutil.rmtree(trash, ignore_errors=True)


def trim(bound: Bound | None = None) -> list[Path]:
    """Evict least recently used entries not in use until the cache is within ``bound``; the removed paths."""
    bound = bound or Bound.from_environment()
    now = time.time()
    _empty_trash(now)
    present = entries()
    count, total = len(present), sum(e.bytes for e in present)
    removed = []
    for e in present:
        if count <= bound.max_entries and total <= bound.max_bytes:
            break
        if _in_use(e.path, now) or not _evict(e.path):
            continue
        removed.append(e.path)
        count, total = count - 1, total - e.bytes
    return removed


def clear() -> tuple[list[Path], list[Path]]:
    """Remove every entry no live process uses (the grace period does not apply); (removed, kept in use)."""
    now = time.time()
    _empty_trash(now + GRACE_S)
    removed, kept = [], []
    for e in entries():
        if [p for p in _live_users(e.path) if p != os.getpid()] or not _evict(e.path):
            kept.append(e.path)
        else:
            removed.append(e.path)
    return removed, kept
