"""Output paths: checked before any work, written under a temporary name and renamed into place when complete.

One concept, three tools, used by every command that writes:

- :func:`check_output` — before any work, one :class:`~cosim.master.errors.CosimError` line naming the path and what
  was expected (a folder or a file, somewhere writable). Imports nothing heavy.
- :func:`atomic_file` / :func:`write_text` — one file written to ``.<name>.tmp-<pid>-<n><suffix>`` in its own
  folder, then ``os.replace``-d onto its name: the name holds the old complete file or the new complete one.
- :func:`staged_folder` — a folder of several files (``runs/latest``, a report) written into a temporary sibling
  ``.<name>.new-<pid>-<n>`` and swapped in at the end (old renamed away, new renamed in, old removed), so the folder
  always holds one consistent run.

On any exception, KeyboardInterrupt included, the temporary file or folder is removed and the previous output is
left as it was; folders created for the output are removed again. A process killed outright (SIGKILL) cannot clean
up: the next :func:`staged_folder` on the same name removes such leftovers of dead processes (and puts back an old
folder a kill caught mid-swap); the next :func:`atomic_file` on a name removes its dead temporaries.

A caller that stops a run early (an interrupt turned into exit 130) must leave the ``with`` block by an exception,
or the incomplete run is swapped in as if complete.
"""
from __future__ import annotations

import fnmatch
import itertools
import os
import shutil
from contextlib import contextmanager
from pathlib import Path
from typing import Iterator, Sequence

from cosim.master.errors import CosimError

_counter = itertools.count()


# ---- checks --------------------------------------------------------------------------------------------------------

def check_output(path, kind: str, option: str = "--out", owned: Sequence[str] | None = None,
                 cache: bool = False) -> Path:
    """Check that ``path`` can receive a ``kind`` ("file" or "folder") output; return it as a Path.

    Refused (one line: option, path, what was expected; the error's ``file`` is the path): an existing entry of
    the other kind, an ancestor that is a file, a nearest existing folder that does not take a new file (probed by
    creating and removing one there).
    ``owned`` (glob patterns) makes an existing folder acceptable only if every entry in it matches one of them:
    a folder that will be replaced as a whole must hold nothing but outputs of the same command. ``cache``: an
    existing folder is accepted unprobed (the FMU folder, written only when its FMUs are missing or stale, may be
    read-only).
    """
    path = Path(path)
    where = f"{option} {path}"
    what = "a folder" if kind == "folder" else "a file"
    if path.exists() or path.is_symlink():
        if kind == "folder" and not path.is_dir():
            raise CosimError(f"{where}: is a file; expected {what} (new or earlier output)", file=path)
        if kind == "file" and path.is_dir():
            raise CosimError(f"{where}: is a folder; expected {what} (new or earlier output)", file=path)
        if kind == "folder" and owned is not None:
            foreign = sorted(e.name for e in path.iterdir() if not any(fnmatch.fnmatch(e.name, p) for p in owned))
            if foreign:
                raise CosimError(f"{where}: holds {foreign[0]!r}, which this command does not write; expected a new "
                                 f"or empty folder, or one it wrote before (it is replaced as a whole)", file=path)
    if cache and path.is_dir():
        return path
    # the folder the output (or its temporary sibling) is created in: its nearest existing ancestor
    parent = path.parent if kind == "file" or owned is not None or not path.is_dir() else path
    probe_dir = parent
    while not probe_dir.exists() and not probe_dir.is_symlink() and probe_dir != probe_dir.parent:
        probe_dir = probe_dir.parent
    if not probe_dir.is_dir():
        raise CosimError(f"{where}: {probe_dir} is a file, not a folder; expected {what} "
                         "somewhere writable", file=path)
    probe = probe_dir / f".upfc-cosim-probe-{os.getpid()}-{next(_counter)}"
    try:
        fd = os.open(probe, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o600)
    except OSError as exc:
        raise CosimError(f"{where}: cannot create files in {probe_dir} ({exc.strerror}); expected {what} "
                         "somewhere writable", file=path) from None
    os.close(fd)
    os.unlink(probe)
    return path


# ---- folders created on the way ------------------------------------------------------------------------------------

def make_parents(folder: Path) -> list[Path]:
    """``mkdir -p folder``; returns the folders it created, deepest first (for :func:`remove_created`)."""
    folder = Path(folder)
    missing = []
    p = folder
    while not p.exists() and p != p.parent:
        missing.append(p)
        p = p.parent
    folder.mkdir(parents=True, exist_ok=True)
    return missing


def remove_created(folders: Sequence[Path]) -> None:
    """Remove the folders :func:`make_parents` created, deepest first, as long as they are empty."""
    for p in folders:
        try:
            p.rmdir()
        except OSError:
            return


@contextmanager
def created_folders(folder) -> Iterator[list[Path]]:
    """Create ``folder`` (and its parents) for a command; if the command fails, remove those still empty."""
    made = make_parents(Path(folder))
    try:
        yield made
    except BaseException:
        remove_created(made)
        raise


# ---- one file ------------------------------------------------------------------------------------------------------

def temporary_name(path: Path, kind: str = "tmp") -> Path:
    """A hidden sibling of ``path`` unique to this process and call; the suffix is kept (matplotlib, pyarrow and
    zipfile readers infer the format from it)."""
    return path.with_name(f".{path.name}.{kind}-{os.getpid()}-{next(_counter)}{path.suffix}")


def _discard(path: Path) -> None:
    try:
        if path.is_dir() and not path.is_symlink():
            shutil.rmtree(path, ignore_errors=True)
        else:
            path.unlink()
    except FileNotFoundError:
        pass


@contextmanager
def atomic_file(path) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; write the file there. On success it is renamed onto ``path``
    (atomic on POSIX); on any exception it is removed and ``path`` keeps its old content."""
    path = Path(path)
    with created_folders(path.parent):
        clean_leftovers(path, ("tmp",))
        tmp = temporary_name(path)
        try:
            yield tmp
            os.replace(tmp, path)
        except BaseException:
            _discard(tmp)
            raise


def write_text(path, text: str, encoding: str = "utf-8") -> Path:
    """Write ``text`` to ``path`` atomically (see :func:`atomic_file`); returns the path."""
    path = Path(path)
    with atomic_file(path) as tmp:
        tmp.write_text(text, encoding=encoding)
    return path


def write_bytes(path, data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically (see :func:`atomic_file`); returns the path."""
    path = Path(path)
    with atomic_file(path) as tmp:
        tmp.write_bytes(data)
    return path


# ---- a folder of files ---------------------------------------------------------------------------------------------

def _pid_of(name: str) -> int | None:
    try:
        return int(name.rsplit("-", 2)[-2])
    except (ValueError, IndexError):
        return None


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def clean_leftovers(path: Path, kinds: Sequence[str] = ("old", "new", "tmp")) -> None:
    """Remove temporary siblings of ``path`` left by processes that were killed; if a kill came between the two
    renames of a swap (``path`` missing, its old version set aside), put the old version back."""
    path = Path(path)
    if not path.parent.is_dir():
        return
    for kind in kinds:
        for entry in sorted(path.parent.glob(f".{path.name}.{kind}-*")):
            pid = _pid_of(entry.name)
            if pid is None or pid == os.getpid() or _alive(pid):
                continue
            if kind == "old" and not path.exists():
                os.replace(entry, path)
            else:
                _discard(entry)


@contextmanager
def staged_folder(path) -> Iterator[Path]:
    """Yield an empty temporary sibling folder of ``path``; write every output there.

    On success it replaces ``path`` as a whole (old folder renamed away, new one renamed in, old one removed): the
    folder always holds one complete run, the old or the new. On any exception the temporary folder is removed
    and ``path`` is left as it was (or not created).
    """
    path = Path(path)
    with created_folders(path.parent):
        clean_leftovers(path, ("old", "new"))
        tmp = temporary_name(path, "new")
        tmp = tmp.with_suffix("") if path.suffix else tmp
        tmp.mkdir()
        old = None
        try:
            yield tmp
            if path.exists():
                old = temporary_name(path, "old")
                os.replace(path, old)
            os.replace(tmp, path)
        except BaseException:
            if old is not None and not path.exists():
                os.replace(old, path)       # interrupted between the two renames: the old run goes back
            _discard(tmp)
            raise
        if old is not None:
            _discard(old)
