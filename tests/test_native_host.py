"""No Python needed: a small C host (tests/native_host/host.c) loads each native FMU's binary in an empty
environment (``env -i``: no PYTHONPATH, no LD_PRELOAD), runs two instances side by side 20 times, and prints what
an FMPy run of the same inputs prints; under valgrind, no invalid access and no leak. The error and state paths
(stress.c, also on a -ffast-math build) and thousands of corrupted or crafted FMU states (fuzz.c) run in C hosts
too, in subprocesses: a crash fails the test instead of killing pytest."""
import os
import re
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from controllers.definitions import available_sets
from fmus.native.build import native_components
from fmus.native.compiler import host_compiler
from fmus.native.generate import fmi_headers_dir
from fmus_for_tests.native import extracted, native_dir

NATIVE = sorted(native_components(available_sets()))
HOST_SOURCE = Path(__file__).parent / "native_host" / "host.c"
STEPS, H = 1000, 1e-3
RUNS = 20

pytestmark = pytest.mark.skipif(host_compiler() is None or not shutil.which("env"),
                                reason="needs a C compiler and env(1)")


@pytest.fixture(scope="module")
def host(tmp_path_factory):
    cc = host_compiler()
    exe = tmp_path_factory.mktemp("host") / "host"
    subprocess.run([*cc.command, "-std=c99", "-D_POSIX_C_SOURCE=200809L", "-O2", f"-I{fmi_headers_dir()}",
                    str(HOST_SOURCE), "-o", str(exe), "-ldl", "-lm"], check=True, capture_output=True)
    return exe


def _io(name):
    """(input, output) value references the host drives and reads."""
    md, _ = extracted(name)
    vr = {v.name: v.valueReference for v in md.modelVariables}
    return (vr["dmB_kpe2"], vr["Pe2"]) if name == "upfc_plant" else (vr["u"], vr["y"])


def _args(name):
    md, unzip = extracted(name)
    library = Path(unzip) / "binaries" / host_compiler().platform / f"{name}{host_compiler().suffix}"
    vr_in, vr_out = _io(name)
    return [str(library), md.guid, str(STEPS), repr(H), str(vr_in), str(vr_out)]


def _fmpy_value(name) -> float:
    """The same run through FMPy: input 1e-3 sin(t_k) at t_k = k h, doStep(t_k, h), output after the last step."""
    from fmus_for_tests.native import open_native

    vr_in, vr_out = _io(name)
    inst = open_native(name)
    try:
        inst.initialize()
        for k in range(STEPS):
            inst.fmu.setReal([vr_in], [1e-3 * np.sin(k * H)])
            inst.fmu.doStep(currentCommunicationPoint=k * H, communicationStepSize=H)
        return inst.fmu.getReal([vr_out])[0]
    finally:
        inst.free()


@pytest.mark.parametrize("name", NATIVE)
def test_c_host_runs_each_fmu_without_python(host, name):
    outputs = set()
    for _ in range(RUNS):
        proc = subprocess.run(["env", "-i", str(host), *_args(name)], capture_output=True, text=True, timeout=60)
        assert proc.returncode == 0, proc.stderr
        outputs.add(proc.stdout.strip())
    assert len(outputs) == 1  # deterministic
    assert float(outputs.pop()) == _fmpy_value(name)  # the same bits as through FMPy


@pytest.mark.skipif(not shutil.which("valgrind"), reason="valgrind is not installed")
@pytest.mark.parametrize("name", ["upfc_plant", "upfc_published_kvdc"])
def test_no_invalid_access_and_no_leak_under_valgrind(host, name):
    args = _args(name)
    args[2] = "100"
    proc = subprocess.run(["env", "-i", shutil.which("valgrind"), "--error-exitcode=9", "--leak-check=full",
                           "--errors-for-leak-kinds=definite,indirect,possible", "-q", str(host), *args],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert os.path.isfile(args[0])


STRESS_SOURCE = Path(__file__).parent / "native_host" / "stress.c"
FUZZ_SOURCE = Path(__file__).parent / "native_host" / "fuzz.c"


def _c_program(tmp_path_factory, source: Path) -> Path:
    cc = host_compiler()
    exe = tmp_path_factory.mktemp(source.stem) / source.stem
    subprocess.run([*cc.command, "-std=c99", "-D_POSIX_C_SOURCE=200809L", "-O2", f"-I{fmi_headers_dir()}",
                    str(source), "-o", str(exe), "-ldl", "-lm"], check=True, capture_output=True)
    return exe


@pytest.fixture(scope="module")
def stress(tmp_path_factory):
    return _c_program(tmp_path_factory, STRESS_SOURCE)


@pytest.fixture(scope="module")
def fuzz(tmp_path_factory):
    return _c_program(tmp_path_factory, FUZZ_SOURCE)


def _stress_args(name):
    library, guid, _, _, vr_in, vr_out = _args(name)
    return [library, guid, vr_in, vr_out]


@pytest.mark.parametrize("name", NATIVE)
def test_error_and_state_paths_from_c(stress, name):
    """Wrong GUID, calls out of order, NaN input, h <= 0, a gap in time, state across instances (bit-identical),
    corrupt serialised state: every call answers as FMI 2.0 says (tests/native_host/stress.c)."""
    proc = subprocess.run(["env", "-i", str(stress), *_stress_args(name)], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr


@pytest.mark.skipif(not shutil.which("valgrind"), reason="valgrind is not installed")
@pytest.mark.parametrize("name", ["upfc_plant", "upfc_mu_kvdc"])
def test_error_and_state_paths_are_clean_under_valgrind(stress, name):
    proc = subprocess.run(["env", "-i", shutil.which("valgrind"), "--error-exitcode=9", "--leak-check=full",
                           "--errors-for-leak-kinds=definite,indirect,possible", "-q", str(stress),
                           *_stress_args(name)], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr


@pytest.mark.parametrize("name", ["upfc_plant", "upfc_published_kvdc"])
def test_a_fast_math_build_still_refuses_non_finite_values(stress, tmp_path, name):
    """An importer may compile sources/ with -ffast-math (x - x == 0.0 then folds to true): NaN and inf inputs and
    h = NaN are refused all the same (the test reads the IEEE bits), and the state paths still restore
    bit-identically."""
    from fmus.native.build import extract_sources

    cc = host_compiler()
    src = extract_sources(native_dir() / f"{name}.fmu", tmp_path)
    lib = tmp_path / f"{name}{cc.suffix}"
    probe = subprocess.run([*cc.command, "-std=c99", "-O2", "-ffast-math", "-fPIC", "-shared", f"-I{src}",
                            str(src / "fmu.c"), "-o", str(lib), "-lm"], capture_output=True, text=True)
    if probe.returncode != 0:
        pytest.skip(f"the compiler takes no -ffast-math: {probe.stderr.strip()[:200]}")
    args = _stress_args(name)
    args[0] = str(lib)
    proc = subprocess.run(["env", "-i", str(stress), *args], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr


FUZZ_ITERATIONS = 3000


def _fuzz_args(name, iterations, seed):
    """fuzz.c's arguments: the run's scenario puts events (plant) or a reference step (controllers) into the state."""
    library, guid, _, _, vr_in, vr_out = _args(name)
    md, _ = extracted(name)
    vr = {v.name: v.valueReference for v in md.modelVariables}
    params = ({"pm_step_time": 0.02, "pm_step_size": 0.05, "fault_start": 0.03, "fault_duration": 0.01}
              if name == "upfc_plant" else {"ref_step_time": 0.02, "ref_step_size": 0.1})
    return [library, guid, vr_in, vr_out, str(iterations), str(seed), *(f"{vr[k]}={v!r}" for k, v in params.items())]


def _fuzz(cmd):
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, (proc.returncode, proc.stderr[-2000:])  # a crash: a negative return code
    accepted, refused = map(int, re.fullmatch(r"accepted (\d+) refused (\d+)\s*", proc.stdout).groups())
    assert accepted > 0 and refused > 0  # both kinds of answer were exercised


@pytest.mark.parametrize("name", NATIVE)
def test_corrupted_and_crafted_fmu_states_are_refused_or_run_but_never_crash(fuzz, name):
    """3000 mutated copies of valid states (flipped bits, truncated, extended, randomised; crafted fields with the
    checksum recomputed) through fmi2DeSerializeFMUstate and fmi2SetFMUstate: each answer is fmi2OK or fmi2Error,
    a corrupted state is always refused, an accepted one steps without a crash (tests/native_host/fuzz.c)."""
    _fuzz(["env", "-i", str(fuzz), *_fuzz_args(name, FUZZ_ITERATIONS, NATIVE.index(name) + 1)])


@pytest.mark.skipif(not shutil.which("valgrind"), reason="valgrind is not installed")
@pytest.mark.parametrize("name", ["upfc_plant", "upfc_mu_kvdc"])
def test_fuzzed_fmu_states_are_clean_under_valgrind(fuzz, name):
    """An accepted crafted state reads and writes nothing outside the FMU's memory, even where that would not crash."""
    _fuzz(["env", "-i", shutil.which("valgrind"), "--error-exitcode=9", "--leak-check=full",
           "--errors-for-leak-kinds=definite,indirect,possible", "-q", str(fuzz), *_fuzz_args(name, 600, 7)])


@pytest.mark.slow
@pytest.mark.parametrize("name", ["upfc_plant", "upfc_published_kpe2"])
def test_sources_and_hosts_are_clean_under_address_and_undefined_behaviour_sanitizers(tmp_path, name):
    """The FMU's sources and both C programs built with -fsanitize=address,undefined: the normal run and the
    error and state paths finish without a report (slow: three sanitized builds)."""
    from fmus.native.build import extract_sources

    cc = host_compiler()
    san = ["-O1", "-g", "-fsanitize=address,undefined", "-fno-sanitize-recover=all"]
    src = extract_sources(native_dir() / f"{name}.fmu", tmp_path)
    lib = tmp_path / f"{name}{cc.suffix}"
    probe = subprocess.run([*cc.command, "-std=c99", *san, "-fPIC", "-shared", f"-I{src}", str(src / "fmu.c"), "-o",
                            str(lib), "-lm"], capture_output=True, text=True)
    if probe.returncode != 0:
        pytest.skip(f"the compiler has no sanitizers: {probe.stderr.strip()[:200]}")
    exes = {}
    for prog, source in (("host", HOST_SOURCE), ("stress", STRESS_SOURCE), ("fuzz", FUZZ_SOURCE)):
        exes[prog] = tmp_path / prog
        subprocess.run([*cc.command, "-std=c99", "-D_POSIX_C_SOURCE=200809L", *san, f"-I{fmi_headers_dir()}",
                        str(source), "-o", str(exes[prog]), "-ldl", "-lm"], check=True, capture_output=True)
    args = _args(name)
    args[0] = str(lib)
    fuzz_args = _fuzz_args(name, 2000, 11)
    fuzz_args[0] = str(lib)
    for prog, argv in (("host", args), ("stress", [args[0], args[1], args[4], args[5]]), ("fuzz", fuzz_args)):
        proc = subprocess.run([str(exes[prog]), *argv], capture_output=True, text=True, timeout=300)
        assert proc.returncode == 0, (prog, proc.stderr[-2000:])
