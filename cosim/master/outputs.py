"""Output paths: checked before any work, written under a temporary name and renamed into place when complete.

One concept, three tools, used by every command that writes:

- :func:`check_output` — before any work, one :class:`~cosim.master.errors.CosimError` line naming the path and what
  was expected (a folder or a file, somewhere writable). Imports nothing heavy.
- :func:`atomic_file` / :func:`write_text` — one file written to ``.<name>.tmp-<pid>-<n><suffix>`` in its own
  folder, then ``os.replace``-d onto its name: the name holds the old complete file or the new complete one.
- :func:`staged_folder` / :func:`staging` — a folder of several files (``runs/latest``, a report) written into a
  temporary sibling ``.<name>.new-<pid>-<n>`` and swapped in at the end (old renamed away, new renamed in, old
  removed), so the folder always holds one consistent run. If the swap is refused (the folder cannot be renamed),
  or the caller asks to keep an earlier run (:meth:`Staging.set_aside`), the new output goes into a visible dated
  sibling ``<name>-<YYYYmmdd-HHMMSS>`` instead: what was computed is never thrown away.

A symbolic link given as the output is followed: its target is written, the link stays (:func:`output_path`).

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
import re
import shutil
import time
from contextlib import contextmanager
from functools import partial
from pathlib import Path
from typing import Iterator, Sequence

from cosim.master.errors import CosimError

_counter = itertools.count()


# ---- checks --------------------------------------------------------------------------------------------------------

def output_path(path) -> Path:
    """Where an output named ``path`` is written: a symbolic link is followed to its target (the target is
    replaced, the link is kept: ``runs/latest`` linked to another disk stays a link to it); ``.`` and ``..`` are
    made absolute (a temporary sibling needs a name to derive its own from)."""
    path = Path(path)
    if path.is_symlink():
        return Path(os.path.realpath(path))
    if path.name in ("", ".", ".."):
        return Path(os.path.abspath(path))
    return path


def _holds_cwd(path: Path) -> bool:
    """Whether ``path`` is the current folder or one of its ancestors."""
    try:
        here, there = Path.cwd().resolve(), path.resolve()
    except OSError:
        return False
    return here == there or there in here.parents


def _is_mount_point(path: Path) -> bool:
    """Whether ``path`` is a mount point (a bind mount of a folder onto itself included, which
    :func:`os.path.ismount` cannot tell: Linux lists it in /proc/self/mountinfo)."""
    if os.path.ismount(path):
        return True
    try:
        table = Path("/proc/self/mountinfo").read_text()
    except OSError:
        return False
    real = os.path.realpath(path)
    unescape = partial(re.sub, r"\\([0-7]{3})", lambda m: chr(int(m.group(1), 8)))
    return any(len(f) > 4 and unescape(f[4]) == real for f in (line.split(" ") for line in table.splitlines()))


def check_output(path, kind: str, option: str = "--out", owned: Sequence[str] | None = None,
                 cache: bool = False, replaced: bool = True) -> Path:
    """Check that ``path`` can receive a ``kind`` ("file" or "folder") output; return it as a Path.

    Refused (one line: option, path, what was expected; the error's ``file`` is the path): an existing entry of
    the other kind, a symbolic link whose target does not exist, an ancestor that is a file, a nearest existing
    folder that does not take a new file (probed by creating and removing one there). A link is checked as its
    target, where the output goes (:func:`output_path`).
    ``owned`` (glob patterns) makes an existing folder acceptable only if every entry in it matches one of them:
    a folder the command replaces as a whole (``replaced``, :func:`staged_folder`) or writes into must hold
    nothing but outputs of the same command. A folder replaced as a whole must also be one that can be renamed:
    not the current folder or one holding it, not a mount point. ``cache``: an existing folder is accepted
    unprobed (the FMU folder, written only when its FMUs are missing or stale, may be read-only).
    """
    path = Path(path)
    where = f"{option} {path}"
    what = "a folder" if kind == "folder" else "a file"
    if path.is_symlink() and not path.exists():
        raise CosimError(f"{where}: is a link to {os.readlink(path)}, which does not exist; expected {what} or a "
                         f"link to an existing one", file=path)
    target = output_path(path)
    whole = kind == "folder" and owned is not None and replaced
    if target.exists():
        if kind == "folder" and not target.is_dir():
            raise CosimError(f"{where}: is a file; expected {what} (new or earlier output)", file=path)
        if kind == "file" and target.is_dir():
            raise CosimError(f"{where}: is a folder; expected {what} (new or earlier output)", file=path)
        if kind == "folder" and owned is not None:
            foreign = sorted(e.name for e in target.iterdir() if not any(fnmatch.fnmatch(e.name, p) for p in owned))
            if foreign:
                how = " (it is replaced as a whole)" if replaced else ""
                raise CosimError(f"{where}: holds {foreign[0]!r}, which this command does not write; expected a new "
                                 f"or empty folder, or one it wrote before{how}", file=path)
    if whole and _holds_cwd(target):
        raise CosimError(f"{where}: is the current folder or holds it, and the output folder is replaced as a whole; "
                         "expected a folder of its own, e.g. ./out", file=path)
    if whole and target.is_dir() and _is_mount_point(target):
        raise CosimError(f"{where}: is a mount point, which cannot be replaced (renamed) as a whole; expected a "
                         f"folder inside it, e.g. {path / 'out'}", file=path)
    if cache and target.is_dir():
        return path
    # the folder the output (or its temporary sibling) is created in: its nearest existing ancestor
    parent = target.parent if kind == "file" or whole or not target.is_dir() else target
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
    (atomic on POSIX); on any exception it is removed and ``path`` keeps its old content. A symbolic link is
    followed: its target is written, the link kept (:func:`output_path`)."""
    path = output_path(path)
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


class Staging:
    """A folder being written by :func:`staging`: write every output into :attr:`path` (a temporary sibling of
    the target). When the block is left normally :attr:`result` says where the output ended up: the target (as
    the caller named it), or a dated sibling of it (:meth:`set_aside`, or a target that could not be replaced)."""

    def __init__(self, name: Path, path: Path):
        self.name, self.path = name, path
        self.result: Path | None = None
        self.aside = False

    def set_aside(self) -> None:
        """Do not replace a target that holds something (an earlier complete run): the new output goes into a
        dated sibling ``<name>-<YYYYmmdd-HHMMSS>`` instead. A target that is missing or empty is written as usual."""
        self.aside = True


def _keep_beside(tmp: Path, path: Path) -> Path:
    """Rename the temporary folder ``tmp`` to a new visible sibling of ``path``, ``<name>-<date-time>[-n]``
    (never removed as a leftover: the output in it is kept); returns it (``tmp`` itself if even that fails)."""
    stamp = time.strftime("%Y%m%d-%H%M%S")
    for n in range(1, 100):
        kept = path.with_name(f"{path.name}-{stamp}" + (f"-{n}" if n > 1 else ""))
        if kept.exists() or kept.is_symlink():
            continue
        try:
            os.rename(tmp, kept)
            return kept
        except OSError:
            break
    return tmp


def _unstaged(exc: BaseException, tmp: Path, name: Path) -> None:
    """Name ``name`` instead of the temporary folder ``tmp`` in an error leaving a staged block (its message and its
    ``file``): the temporary folder is gone when the user reads the message."""
    if isinstance(exc, Exception) and exc.args and isinstance(exc.args[0], str) and str(tmp) in exc.args[0]:
        exc.args = (exc.args[0].replace(str(tmp), str(name)), *exc.args[1:])
    if isinstance(getattr(exc, "file", None), str):
        exc.file = exc.file.replace(str(tmp), str(name))


@contextmanager
def staging(path) -> Iterator[Staging]:
    """Yield a :class:`Staging` whose ``path`` is an empty temporary sibling folder of ``path``; write every output
    there.

    On success it replaces ``path`` as a whole (old folder renamed away, new one renamed in, old one removed): the
    folder always holds one complete run, the old or the new. A symbolic link is followed (its target is
    replaced, the link kept). On any exception the temporary folder is removed and ``path`` is left as it was
    (or not created). Nothing computed is lost: if ``path`` cannot be replaced (a rename refused), the new output
    is kept in a dated sibling, ``path`` is left as it was, and a one-line :class:`CosimError` names both.
    """
    name = Path(path)
    target = output_path(name)
    with created_folders(target.parent):
        clean_leftovers(target, ("old", "new"))
        tmp = temporary_name(target, "new")
        tmp = tmp.with_suffix("") if target.suffix else tmp
        tmp.mkdir()
        stage = Staging(name, tmp)
        try:
            yield stage
        except BaseException as exc:
            _discard(tmp)
            _unstaged(exc, tmp, name)
            raise
        if stage.aside and target.is_dir() and any(target.iterdir()):
            stage.result = _keep_beside(tmp, target)
            return
        old = None
        try:
            if target.exists():
                old = temporary_name(target, "old")
                os.replace(target, old)
            os.replace(tmp, target)
        except BaseException as exc:
            if old is not None and not target.exists():
                os.replace(old, target)     # interrupted or refused between the two renames: the old run goes back
            if not isinstance(exc, OSError):
                _discard(tmp)
                raise
            kept = _keep_beside(tmp, target)
            raise CosimError(f"{name}: cannot be replaced ({exc.strerror or exc}); the new output is in {kept}, "
                             f"{name} is as it was", file=kept) from None
        if old is not None:
            _discard(old)
        stage.result = name


@contextmanager
def staged_folder(path) -> Iterator[Path]:
    """:func:`staging` for a caller that always replaces ``path``: yields the temporary folder to write into."""
    with staging(path) as stage:
        yield stage.path
