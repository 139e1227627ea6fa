"""The C-host test on other platforms' binaries where an emulator exists here: the win64 build under wine, the
aarch64-linux build under qemu-user (with Debian's aarch64 glibc). Each runs the plant and a controller and must print what the linux64 build
prints, to the rounding of another libm. Slow (cross-compiling, wine's start-up): run with -m slow."""
import shutil
import subprocess
from pathlib import Path

import pytest

from fmus.native.build import extract_sources
from fmus.native.compiler import CFLAGS, cross_compilers
from fmus.native.generate import fmi_headers_dir
from fmus_for_tests.native import extracted, native_dir

HOST = Path(__file__).parent / "native_host" / "host.c"
STEPS = "1000"
#: Another libm (mingw's, or glibc on aarch64 with fused multiply-adds) rounds sin, cos and hypot differently in
#: the last bit; over 1000 stable steps that stays within ~1e-15 relative: 1e-12 leaves room.
LIBM_RTOL = 1e-12

pytestmark = [pytest.mark.slow, pytest.mark.skipif(not cross_compilers(), reason="the ziglang package is not installed")]


def _compiler(platform):
    return next(c for c in cross_compilers() if c.platform == platform)


def _io(name):
    md, _ = extracted(name)
    vr = {v.name: v.valueReference for v in md.modelVariables}
    return (vr["dmB_kpe2"], vr["Pe2"]) if name == "upfc_plant" else (vr["u"], vr["y"])


def _run(runner, host, lib, name):
    md, _ = extracted(name)
    vr_in, vr_out = _io(name)
    proc = subprocess.run([*runner, str(host), str(lib), md.guid, STEPS, "0.001", str(vr_in), str(vr_out)],
                          capture_output=True, text=True, timeout=300, env={"WINEDEBUG": "-all", "PATH": "/usr/bin"})
    assert proc.returncode == 0, proc.stderr
    return float(proc.stdout.split()[0])


def _native_value(tmp_path, name):
    md, unzip = extracted(name)
    host = tmp_path / "host-linux"
    subprocess.run(["cc", "-std=c99", "-D_POSIX_C_SOURCE=200809L", "-O2", f"-I{fmi_headers_dir()}", str(HOST), "-o",
                    str(host), "-ldl", "-lm"], check=True, capture_output=True)
    return _run([], host, Path(unzip) / "binaries" / "linux64" / f"{name}.so", name)


@pytest.mark.skipif(not shutil.which("wine"), reason="wine is not installed (apt-get install wine64)")
@pytest.mark.parametrize("name", ["upfc_plant", "upfc_published_kvdc"])
def test_win64_binary_runs_under_wine(tmp_path, name):
    win = _compiler("win64")
    host = tmp_path / "host.exe"
    subprocess.run([*win.command, "-std=c99", "-O2", f"-I{fmi_headers_dir()}", str(HOST), "-o", str(host)],
                   check=True, capture_output=True)
    src = extract_sources(native_dir() / f"{name}.fmu", tmp_path)
    lib = win.compile(src, "fmu.c", tmp_path / "win64" / f"{name}.dll", flags=CFLAGS)
    got = [_run(["wine"], host, lib, name) for _ in range(2)]
    want = _native_value(tmp_path, name)
    assert got[0] == got[1]
    assert abs(got[0] - want) <= LIBM_RTOL * max(abs(want), 1e-300)


AARCH64_SYSROOT = Path("/usr/aarch64-linux-gnu")  # Debian's libc6-arm64-cross


@pytest.mark.skipif(not shutil.which("qemu-aarch64"), reason="qemu-user is not installed (apt-get install qemu-user)")
@pytest.mark.skipif(not (AARCH64_SYSROOT / "lib").is_dir(),
                    reason="no aarch64 glibc for qemu-aarch64 -L (apt-get install libc6-arm64-cross)")
@pytest.mark.parametrize("name", ["upfc_plant", "upfc_published_kvdc"])
def test_aarch64_linux_binary_runs_under_qemu(tmp_path, name):
    arm = _compiler("aarch64-linux")
    host = tmp_path / "host-aarch64"
    subprocess.run([*arm.command, "-std=c99", "-D_POSIX_C_SOURCE=200809L", "-O2", f"-I{fmi_headers_dir()}",
                    str(HOST), "-o", str(host), "-ldl", "-lm"], check=True, capture_output=True)
    src = extract_sources(native_dir() / f"{name}.fmu", tmp_path)
    lib = arm.compile(src, "fmu.c", tmp_path / "aarch64" / f"{name}.so", flags=CFLAGS)
    got = [_run(["qemu-aarch64", "-L", str(AARCH64_SYSROOT)], host, lib, name) for _ in range(2)]
    want = _native_value(tmp_path, name)
    assert got[0] == got[1]
    assert abs(got[0] - want) <= LIBM_RTOL * max(abs(want), 1e-300)
