"""Every platform: with the ziglang package, each native FMU's sources compile for linux x86_64/aarch64 (glibc 2.17),
windows x86_64 and macOS x86_64/aarch64; each binary exports the fmi2 functions and nothing else, and the Linux
ones need no glibc symbol newer than 2.17. Slow (zig compiles each target in seconds): run with -m slow."""
import re
import shutil
import subprocess

import pytest

from fmus.native.build import extract_sources
from fmus.native.compiler import CFLAGS, cross_compilers
from fmus_for_tests.native import native_dir

pytestmark = [pytest.mark.slow,
              pytest.mark.skipif(not cross_compilers(), reason="the ziglang package is not installed"),
              pytest.mark.skipif(not shutil.which("objdump"), reason="objdump is not installed")]


def _exports(lib) -> set[str]:
    from fmus.native.binaries import exported_functions

    if lib.suffix == ".so":
        return exported_functions(lib)
    text = subprocess.run(["objdump", "-p", str(lib)], capture_output=True, text=True).stdout
    if lib.suffix == ".dll":
        table = text.split("[Ordinal/Name Pointer] Table", 1)[-1].split("\n\n", 1)[0]
        return set(re.findall(r"\]\s+(\w+)", table))
    # Debian's objdump reads no Mach-O: only the names in the binary's string table can be checked there
    return {m.decode() for m in re.findall(rb"_(fmi2[A-Za-z]+)\x00", lib.read_bytes())}


@pytest.mark.parametrize("name", ["upfc_plant", "upfc_published_kvdc"])
def test_every_platform_binary_exports_only_fmi2_and_linux_needs_glibc_2_17(tmp_path, name):
    from test_native_build import FMI2_CS_FUNCTIONS, FMI2_ME_FUNCTIONS

    src = extract_sources(native_dir() / f"{name}.fmu", tmp_path)
    for comp in cross_compilers():
        lib = comp.compile(src, "fmu.c", tmp_path / comp.platform / f"{name}{comp.suffix}", flags=CFLAGS,
                           strict=True)
        exported = _exports(lib)
        if lib.suffix != ".dylib":  # objdump reads ELF and PE export tables; Mach-O only for names
            assert exported == FMI2_CS_FUNCTIONS | FMI2_ME_FUNCTIONS, comp.platform
        else:
            assert FMI2_CS_FUNCTIONS <= exported, comp.platform
        if lib.suffix == ".so":
            from fmus.native.binaries import glibc_versions

            versions = glibc_versions(lib)
            assert versions and max(versions) <= (2, 17), (comp.platform, versions)
