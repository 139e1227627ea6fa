"""C compilers for the native FMUs: the host's (``$CC``, ``cc``, ``gcc``, ``clang``) and, optionally, zig's cross
compiler (``python -m ziglang cc -target T``, the ``ziglang`` package) for the other FMI 2.0 platforms.

The FMU's one translation unit ``fmu.c`` is compiled as portable C99 with every internal function static, and with
``-fvisibility=hidden`` so the shared library exports the ``fmi2`` functions and nothing else.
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

CFLAGS = ("-std=c99", "-O2", "-fPIC", "-shared", "-fvisibility=hidden", "-Wall", "-Wextra", "-pedantic")

#: Platform folder -> (zig target, shared-library suffix). Linux pinned to glibc 2.17. FMI 2.0 names only linux64,
#: win64 and darwin64 (all x86_64 here); the aarch64 binaries go under FMI 3.0's platform tuples, which FMI 2.0
#: importers that look for them (and FMI 3.0 tools) understand.
CROSS_TARGETS = {
    "linux64": ("x86_64-linux-gnu.2.17", ".so"),
    "aarch64-linux": ("aarch64-linux-gnu.2.17", ".so"),
    "win64": ("x86_64-windows-gnu", ".dll"),
    "darwin64": ("x86_64-macos", ".dylib"),
    "aarch64-darwin": ("aarch64-macos", ".dylib"),
}


class CompileError(RuntimeError):
    """The C compiler failed; the message holds its command and output."""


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
        if proc.returncode != 0:
            raise CompileError(f"{shlex.join(argv)} failed (exit {proc.returncode}):\n{proc.stderr.strip()}")
        if strict and proc.stderr.strip():
            raise CompileError(f"{shlex.join(argv)} printed warnings:\n{proc.stderr.strip()}")
        return out


def host_platform() -> tuple[str, str]:
    """(FMI 2.0 platform folder, shared-library suffix) of this machine."""
    bits = "64" if sys.maxsize > 2 ** 32 else "32"
    if sys.platform.startswith("linux"):
        return f"linux{bits}", ".so"
    if sys.platform == "darwin":
        return f"darwin{bits}", ".dylib"
    if sys.platform.startswith("win"):
        return f"win{bits}", ".dll"
    raise CompileError(f"no FMI 2.0 platform name for {sys.platform} {platform.machine()}")


def host_compiler() -> Compiler | None:
    """The system C compiler (``$CC`` first), or None when there is none."""
    plat, suffix = host_platform()
    candidates = [os.environ["CC"]] if os.environ.get("CC") else []
    candidates += ["cc", "gcc", "clang"]
    for cand in candidates:
        argv = shlex.split(cand)
        if argv and shutil.which(argv[0]):
            return Compiler(tuple(argv), plat, suffix)
    return None


def cross_compilers() -> list[Compiler]:
    """zig's cross compilers for every platform of :data:`CROSS_TARGETS` (empty without the ziglang package)."""
    try:
        import ziglang  # noqa: F401
    except ImportError:
        return []
    return [Compiler((sys.executable, "-m", "ziglang", "cc", "-target", target), plat, suffix)
            for plat, (target, suffix) in CROSS_TARGETS.items()]
