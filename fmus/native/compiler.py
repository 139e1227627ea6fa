"""C compilers for the native FMUs: the host's (``$CC``, ``cc``, ``gcc``, ``clang``) and, optionally, zig's cross
compiler (``python -m ziglang cc -target T``, the ``ziglang`` package) for the other FMI 2.0 platforms.

The FMU's one translation unit ``fmu.c`` is compiled as portable C99 with every internal function static, and with
``-fvisibility=hidden`` so the shared library exports the ``fmi2`` functions and nothing else.

A compiler that fails, or a ``$CC`` that names no usable compiler, is a :class:`CompileError`: a
:class:`plant.errors.UserInputError` whose message is one line (the command and the compiler's first error line;
its whole output is in ``output``), so ``upfc-cosim build`` reports it in one line.
"""
from __future__ import annotations

import os
import platform
import shlex
import shutil
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

from plant.errors import UserInputError

CFLAGS = ("-std=c99", "-O2", "-fPIC", "-shared", "-fvisibility=hidden", "-Wall", "-Wextra", "-pedantic")

#: Platform folder -> (zig target, shared-library suffix). Linux pinned to glibc 2.17. FMI 2.0 names only linux64,
#: win64 and darwin64 (all x86_64 here; darwin64 is no universal binary); the aarch64 binaries go under FMI 3.0's
#: platform tuples, where FMI 2.0 importers (FMPy's FMI 2.0 loader included) do not look (docs/native.md).
CROSS_TARGETS = {
    "linux64": ("x86_64-linux-gnu.2.17", ".so"),
    "aarch64-linux": ("aarch64-linux-gnu.2.17", ".so"),
    "win64": ("x86_64-windows-gnu", ".dll"),
    "darwin64": ("x86_64-macos", ".dylib"),
    "aarch64-darwin": ("aarch64-macos", ".dylib"),
}


#: FMI 3.0's platform tuple of each cross target's folder (FMI 2.0 name -> <arch>-<os>).
FMI3_CROSS_PLATFORMS = {"linux64": "x86_64-linux", "aarch64-linux": "aarch64-linux", "win64": "x86_64-windows",
                        "darwin64": "x86_64-darwin", "aarch64-darwin": "aarch64-darwin"}


def fmi3_platform(compiler: "Compiler") -> str:
    """The FMI 3.0 platform tuple (``binaries/<arch>-<os>``) of a compiler's output: a cross target's from
    :data:`FMI3_CROSS_PLATFORMS`; the host compiler's from this machine's processor and operating system (FMI 3.0,
    unlike 2.0, names arm64: an arm64 host's build goes into ``aarch64-linux`` / ``aarch64-darwin``)."""
    if len(compiler.command) > 2 and compiler.command[1:3] == ("-m", "ziglang"):
        return FMI3_CROSS_PLATFORMS[compiler.platform]
    machine = platform.machine().lower()
    arch = {"amd64": "x86_64", "x64": "x86_64", "arm64": "aarch64", "i386": "x86", "i686": "x86"}.get(machine, machine)
    system = {"linux": "linux", "darwin": "darwin", "win": "windows"}
    os_name = next((v for k, v in system.items() if sys.platform.startswith(k)), sys.platform)
    return f"{arch}-{os_name}"


class CompileError(UserInputError):
    """The C compiler failed or cannot be used: a one-line message; the compiler's whole output in ``output``."""

    def __init__(self, message: str, output: str = "") -> None:
        super().__init__(message)
        self.output = output


def _first_error(output: str) -> str:
    """The line of a compiler's output that says what went wrong: the first naming an error, else the first."""
    lines = [line.strip() for line in output.splitlines() if line.strip()]
    for line in lines:
        if "error" in line.lower():
            return line
    return lines[0] if lines else "no output"


@dataclass(frozen=True)
class Compiler:
    """A C compiler command (argv prefix) and the FMI 2.0 platform folder its output belongs in."""

    command: tuple[str, ...]
    platform: str
    suffix: str
    extra: tuple[str, ...] = ()

    def compile(self, sources: Path, unit: str, out: Path, flags: tuple[str, ...] = CFLAGS,
                strict: bool = False) -> Path:
        """Compile ``sources/unit`` into the shared library ``out``; ``strict``: a warning is an error too."""
        out.parent.mkdir(parents=True, exist_ok=True)
        argv = [*self.command, *flags, *self.extra, f"-I{sources}", str(sources / unit), "-o", str(out), "-lm"]
        try:
            proc = subprocess.run(argv, capture_output=True, text=True)
        except OSError as exc:
            raise CompileError(f"C compiler {self.command[0]} cannot run: {exc.strerror}") from None
        output = (proc.stderr + proc.stdout).strip()
        if proc.returncode != 0:
            raise CompileError(f"C compiler {shlex.join(self.command)} failed on {unit} (exit {proc.returncode}): "
                               f"{_first_error(output)}", output)
        if strict and proc.stderr.strip():
            raise CompileError(f"C compiler {shlex.join(self.command)} warned on {unit}: "
                               f"{_first_error(proc.stderr)}", output)
        return out


def host_platform() -> tuple[str, str]:
    """(FMI 2.0 platform folder, shared-library suffix) of this machine: operating system and word size, whatever
    the processor. FMI 2.0 has no arm64 name, and FMI 2.0 importers on arm64 load these folders (FMPy:
    ``binaries/linux64`` on aarch64 Linux, ``binaries/darwin64`` on Apple silicon), so an arm64 host's build goes
    where they look; its binary runs on hosts like this one only."""
    bits = "64" if sys.maxsize > 2 ** 32 else "32"
    if sys.platform.startswith("linux"):
        return f"linux{bits}", ".so"
    if sys.platform == "darwin":
        return f"darwin{bits}", ".dylib"
    if sys.platform.startswith("win"):
        return f"win{bits}", ".dll"
    raise CompileError(f"no FMI 2.0 platform name for {sys.platform} {platform.machine()}")


def host_compiler() -> Compiler | None:
    """The system C compiler: ``$CC`` when it is set (a :class:`CompileError` when it names no program on PATH: a
    user who set it meant that compiler), else the first of ``cc``, ``gcc``, ``clang``; None when there is none."""
    plat, suffix = host_platform()
    cc = os.environ.get("CC", "").strip()
    if cc:
        try:
            argv = shlex.split(cc)
        except ValueError as exc:
            raise CompileError(f"$CC={cc!r} cannot be read as a command ({exc})") from None
        if not argv or not shutil.which(argv[0]):
            raise CompileError(f"$CC={cc!r}: no such compiler on PATH; set CC to a C compiler, or unset it to use "
                               "cc, gcc or clang")
        return Compiler(tuple(argv), plat, suffix)
    for cand in ("cc", "gcc", "clang"):
        if shutil.which(cand):
            return Compiler((cand,), plat, suffix)
    return None


def cross_compilers() -> list[Compiler]:
    """zig's cross compilers for every platform of :data:`CROSS_TARGETS` (empty without the ziglang package)."""
    try:
        import ziglang  # noqa: F401
    except ImportError:
        return []
    return [Compiler((sys.executable, "-m", "ziglang", "cc", "-target", target), plat, suffix)
            for plat, (target, suffix) in CROSS_TARGETS.items()]
