"""What a slave does about the process it is loaded into: the host's Python, and pythonfmu 0.7's native library.

Bundled into every FMU's runtime package. Needs only the standard library: it runs before the slave's own
dependencies (NumPy) are checked, so that an FMU whose dependencies are missing still fails cleanly.

Hosts come in two kinds. A *Python host* (FMPy, libcosimpy, any Python program) started the interpreter itself;
pythonfmu's native library then finds Python initialised and leaves it alone. In a *C host* (fmuCheck, a C or C++
master, with a shared libpython preloaded) pythonfmu's library starts the interpreter in a worker thread of its
own at the first ``fmi2Instantiate`` and finalizes it at exit.
"""
from __future__ import annotations

import ctypes
import importlib
import os
import sys
from pathlib import Path

#: Native libraries (resolved paths) whose interpreter guard is already released at exit in this process.
_RELEASED_AT_EXIT: set[str] = set()


def python_started_by_host() -> bool:
    """True when certainly the host process started Python (a ``python`` process: FMPy, libcosimpy, a script).

    False in a C host, where pythonfmu's worker thread called ``Py_Initialize``, and whenever that cannot be told.
    A feature test, not a version test: ``sys.orig_argv`` (Python >= 3.10) is the command line of a ``python``
    process and empty under an embedding ``Py_Initialize``. Python 3.9 has no ``sys.orig_argv``: the answer is then
    False, the choice that is safe in both kinds of host (see :func:`defuse_pythonfmu_exit_fault`).
    """
    return bool(getattr(sys, "orig_argv", None))


def _native_library(resources: str):
    """(path, ctypes handle) of the FMU's own pythonfmu library, which is already loaded, or None."""
    for library in sorted((Path(resources).parent / "binaries" / "linux64").glob("*.so")):
        try:  # RTLD_NOLOAD: only the library that is running this slave, never load one
            native = ctypes.CDLL(str(library), mode=os.RTLD_NOLOAD | os.RTLD_LOCAL)
            native.finalizePythonInterpreter
        except (OSError, AttributeError):
            continue
        return library, native
    return None


def defuse_pythonfmu_exit_fault(resources: str | None) -> str | None:
    """Work around a use-after-free of pythonfmu 0.7.0's native library at process exit; returns how, or None.

    The library keeps its interpreter guard in a static ``std::shared_ptr<PyState>``. At ``exit()`` the C++ runtime
    destroys that static (freeing the 128-byte block of the guard), and *afterwards* the library's ELF destructor
    ``finalizePythonInterpreter`` assigns ``nullptr`` to the destroyed pointer, decrementing a reference count inside
    the freed block (valgrind: "Invalid read of size 4 ... in finalizePythonInterpreter ... 8 bytes inside a block
    of size 128 free'd"). Whether glibc then aborts ("free(): corrupted unsorted chunks", SIGABRT) depends on the
    heap layout: always after a slave imported SciPy (its libgfortran's exit handlers reuse the block), rarely
    without. Both fixes call the library's own exported ``finalizePythonInterpreter`` *before* the static dies, so
    exit finds an empty pointer that it can destroy and reset harmlessly:

    * ``"released"`` (Python host, :func:`python_started_by_host`): now. The guard's worker thread ended at once
      (Python was running), so releasing it joins nothing. Repeated per instance: each instantiation makes a guard.
    * ``"at-exit"`` (C host, or cannot tell): not now, because in a C host the guard owns the interpreter and
      releasing it finalizes Python from inside this very call. Instead the release is registered with the C
      runtime's ``__cxa_atexit``: registered after the static's destructor, it runs before it, at exit, when the
      guard finalizes Python in its own thread as pythonfmu intends. The library is pinned (``RTLD_NODELETE``) so
      the handler outlives a host's ``dlclose``. In a Python host this path is harmless too (the guard's thread has
      ended; the release at exit joins nothing), which is why it is the fallback.
    """
    if not resources or sys.platform != "linux":
        return None
    try:
        from pythonfmu import __version__ as pythonfmu_version
    except ImportError:
        return None
    if pythonfmu_version != "0.7.0":
        return None
    found = _native_library(resources)
    if found is None:
        return None
    library, native = found
    release = native.finalizePythonInterpreter
    release.restype, release.argtypes = None, []
    if python_started_by_host():
        release()
        return "released"
    key = str(library.resolve())
    if key not in _RELEASED_AT_EXIT:
        ctypes.CDLL(str(library), mode=os.RTLD_NOLOAD | os.RTLD_NODELETE | os.RTLD_LOCAL)
        register = ctypes.CDLL(None).__cxa_atexit  # int __cxa_atexit(void (*)(void *), void *, void *dso)
        register.restype, register.argtypes = ctypes.c_int, [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p]
        if register(ctypes.cast(release, ctypes.c_void_p), None, None) != 0:
            return None
        _RELEASED_AT_EXIT.add(key)
    return "at-exit"


def require_modules(model: str, names) -> None:
    """Import every module in ``names``; raise ModuleNotFoundError naming the first one the host's Python lacks.

    Called from a slave's constructor: pythonfmu then logs the exception with status fmi2Fatal and
    ``fmi2Instantiate`` returns NULL, so the host stops at once instead of running on NaN outputs.
    """
    for name in names:
        try:
            importlib.import_module(name)
        except ImportError as exc:
            python = f"Python {sys.version.split()[0]} at {sys.prefix}"
            raise ModuleNotFoundError(
                f"{model}: this FMU needs the Python module {name!r}, which the host's {python} cannot import "
                f"({exc}); install it into that Python (upfc-cosim docs/fmus.md, host requirements)",
                name=name) from None
