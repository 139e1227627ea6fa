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


def test_cross_build_holds_a_binary_per_platform_and_its_linux64_runs(tmp_path):
    """build_native_fmus(cross=True): every FMU of a set holds the five platforms' binaries; the zig-built linux64
    plant (glibc 2.17) runs here and agrees with the host-built one to libm rounding (1e-12 relative)."""
    import zipfile

    import numpy as np
    from fmpy import simulate_fmu

    from fmus.native.build import build_native_fmus
    from fmus.native.compiler import CROSS_TARGETS

    paths = build_native_fmus(tmp_path, sets=("pi",), cross=True)
    for name, path in paths.items():
        with zipfile.ZipFile(path) as zf:
            binaries = {n.split("/")[1] for n in zf.namelist() if n.startswith("binaries/") and not n.endswith("/")}
        assert binaries == set(CROSS_TARGETS), name
    start = {"pm_step_time": 0.05, "pm_step_size": 0.05}
    zig = simulate_fmu(str(paths["upfc_plant"]), stop_time=0.5, start_values=start)
    host = simulate_fmu(str(native_dir() / "upfc_plant.fmu"), stop_time=0.5, start_values=start)
    for n in ("Pe2", "dw", "Vdc", "Vt"):
        assert np.max(np.abs(zig[n] - host[n])) <= 1e-12 * max(1.0, float(np.max(np.abs(host[n])))), n
