"""Building the native FMUs: portable, warning-free C99; a binary that exports the fmi2 functions and nothing else;
sources an importer can compile itself (FMPy's own build tooling); a build that skips what is up to date and says in
one line what is wrong."""
import os
import shutil
import subprocess
import sys
import tempfile
import zipfile
from pathlib import Path

import numpy as np
import pytest

from controllers.definitions import available_sets
from fmus.native.build import build_native_fmus, extract_sources, native_components
from fmus.native.compiler import CompileError, Compiler, host_compiler, host_platform
from fmus_for_tests.native import native_dir
from plant.errors import UserInputError

NATIVE = sorted(native_components(available_sets()))
STRICT = ("-std=c99", "-Wall", "-Wextra", "-pedantic", "-Werror", "-O2", "-fPIC", "-shared", "-fvisibility=hidden")
FMI2_CS_FUNCTIONS = {
    "fmi2GetTypesPlatform", "fmi2GetVersion", "fmi2SetDebugLogging", "fmi2Instantiate", "fmi2FreeInstance",
    "fmi2SetupExperiment", "fmi2EnterInitializationMode", "fmi2ExitInitializationMode", "fmi2Terminate",
    "fmi2Reset", "fmi2GetReal", "fmi2GetInteger", "fmi2GetBoolean", "fmi2GetString", "fmi2SetReal",
    "fmi2SetInteger", "fmi2SetBoolean", "fmi2SetString", "fmi2GetFMUstate", "fmi2SetFMUstate",
    "fmi2FreeFMUstate", "fmi2SerializedFMUstateSize", "fmi2SerializeFMUstate", "fmi2DeSerializeFMUstate",
    "fmi2GetDirectionalDerivative", "fmi2SetRealInputDerivatives", "fmi2GetRealOutputDerivatives", "fmi2DoStep",
    "fmi2CancelStep", "fmi2GetStatus", "fmi2GetRealStatus", "fmi2GetIntegerStatus", "fmi2GetBooleanStatus",
    "fmi2GetStringStatus"}
FMI2_ME_FUNCTIONS = {
    "fmi2EnterEventMode", "fmi2NewDiscreteStates", "fmi2EnterContinuousTimeMode", "fmi2CompletedIntegratorStep",
    "fmi2SetTime", "fmi2SetContinuousStates", "fmi2GetDerivatives", "fmi2GetEventIndicators",
    "fmi2GetContinuousStates", "fmi2GetNominalsOfContinuousStates"}

needs_cc = pytest.mark.skipif(host_compiler() is None, reason="no C compiler")


@needs_cc
@pytest.mark.parametrize("name", ["upfc_plant", "upfc_damping", "upfc_published_kvdc"])
def test_sources_are_warning_free_c99(tmp_path, name):
    src = extract_sources(native_dir() / f"{name}.fmu", tmp_path)
    host_compiler().compile(src, "fmu.c", tmp_path / "strict.so", flags=STRICT, strict=True)
    text = "".join(p.read_text() for p in src.glob("*.[ch]") if not p.name.startswith("fmi2"))
    assert "complex.h" not in text and "#include <complex" not in text


def _host_binary(name, tmp_path) -> Path:
    plat, suffix = host_compiler().platform, host_compiler().suffix
    with zipfile.ZipFile(native_dir() / f"{name}.fmu") as zf:
        lib = tmp_path / f"{name}{suffix}"
        lib.write_bytes(zf.read(f"binaries/{plat}/{name}{suffix}"))
    return lib


@needs_cc
@pytest.mark.skipif(host_compiler() is None or host_compiler().suffix != ".so", reason="reads ELF binaries")
@pytest.mark.parametrize("name", NATIVE)
def test_binary_exports_the_fmi2_functions_and_nothing_else(tmp_path, name):
    from fmus.native.binaries import exported_functions, glibc_versions

    lib = _host_binary(name, tmp_path)
    assert exported_functions(lib) == FMI2_CS_FUNCTIONS | FMI2_ME_FUNCTIONS
    assert glibc_versions(lib)  # a glibc binary: validate reports the newest version it needs


@needs_cc
@pytest.mark.skipif(not shutil.which("objdump"), reason="objdump is not installed")
@pytest.mark.skipif(host_compiler() is None or host_compiler().suffix != ".so", reason="reads ELF binaries")
def test_elf_reader_agrees_with_objdump(tmp_path):
    import re

    from fmus.native.binaries import exported_functions, glibc_versions

    lib = _host_binary("upfc_plant", tmp_path)
    text = subprocess.run(["objdump", "-T", str(lib)], capture_output=True, text=True, check=True).stdout
    versions = sorted({tuple(int(p) for p in v.split(".")) for v in re.findall(r"GLIBC_([0-9.]+)", text)})
    defined = {line.split()[-1] for line in text.splitlines() if " g " in line and " DF .text" in line}
    undefined = {line.split()[-1] for line in text.splitlines() if "*UND*" in line}
    assert glibc_versions(lib) == versions
    assert exported_functions(lib) == defined
    assert not any(s.startswith(("Py", "_Py")) for s in undefined)  # no Python symbol needed


@needs_cc
@pytest.mark.skipif(not shutil.which("cmake"), reason="cmake is not installed")
@pytest.mark.parametrize("name", ["upfc_plant", "upfc_mu_kvdc"])
def test_fmpy_compiles_the_sources_into_a_working_binary(tmp_path, name):
    """An importer on another platform builds the binary from sources/ with FMPy's CMake tooling; on this platform
    that binary gives the same bits as the shipped one."""
    from fmpy import extract, simulate_fmu
    from fmpy.build import build_platform_binary

    path = native_dir() / f"{name}.fmu"
    unzip = Path(extract(str(path), unzipdir=str(tmp_path / "unzipped")))
    shipped = simulate_fmu(str(unzip), stop_time=0.3, start_values=_scenario(name))
    shutil.rmtree(unzip / "binaries")
    build_platform_binary(unzip, build_dir=None)
    assert any((unzip / "binaries").rglob(f"{name}*"))
    rebuilt = simulate_fmu(str(unzip), stop_time=0.3, start_values=_scenario(name))
    for n in shipped.dtype.names:
        assert np.array_equal(shipped[n], rebuilt[n]), n


def _scenario(name):
    return {"pm_step_time": 0.1, "pm_step_size": 0.05} if name == "upfc_plant" else \
        {"ref_step_time": 0.1, "ref_step_size": 0.1}


@needs_cc
def test_second_build_skips_what_is_up_to_date(tmp_path):
    first = build_native_fmus(tmp_path, sets=("pi",))
    stamps = {n: p.stat().st_mtime_ns for n, p in first.items()}
    second = build_native_fmus(tmp_path, sets=("pi",))
    assert set(second) == {"upfc_plant", "upfc_damping", "upfc_pi_kpe2", "upfc_pi_kvdc"}
    assert {n: p.stat().st_mtime_ns for n, p in second.items()} == stamps
    assert not list(tmp_path.glob("*.partial*"))


def test_building_every_controller_set_does_not_import_python_control():
    """Its import takes about 2 s (scipy.signal) in every process that runs, builds, reports or sweeps: the sets'
    matrices come from controllers/realisation.py instead."""
    code = ("import sys, controllers.definitions as d\n"
            "for name in d.available_sets():\n"
            "    [c.matrices for c in d.controller_set(name).values()]\n"
            "assert 'control' not in sys.modules and 'scipy.signal' not in sys.modules, sorted(sys.modules)")
    subprocess.run([sys.executable, "-c", code], check=True)


@needs_cc
def test_force_compiles_every_fmu_but_reuses_cross_check_data_whose_inputs_are_unchanged(tmp_path):
    """The cross-check data is keyed on what it is computed from (fmus.native.build.cross_check_key): --force
    recompiles, and recomputes the data only where that key changed or a file is missing."""
    import json

    from fmus.native.build import MANIFEST

    first = build_native_fmus(tmp_path, sets=("pi",))
    data = {p: p.stat().st_mtime_ns for p in tmp_path.glob("*_ref.csv")}
    fmus = {n: p.stat().st_mtime_ns for n, p in first.items()}
    built = []
    build_native_fmus(tmp_path, sets=("pi",), force=True, built=built)
    assert sorted(built) == sorted(first)
    assert all(p.stat().st_mtime_ns != t for p, t in ((first[n], t) for n, t in fmus.items()))
    assert {p: p.stat().st_mtime_ns for p in tmp_path.glob("*_ref.csv")} == data
    manifest = json.loads((tmp_path / MANIFEST).read_text())
    manifest["crosscheck:upfc_pi_kvdc"] = "another library"  # as if its inputs had changed
    (tmp_path / MANIFEST).write_text(json.dumps(manifest))
    (tmp_path / "upfc_plant_in.csv").unlink()
    built = []
    build_native_fmus(tmp_path, sets=("pi",), built=built)
    assert sorted(built) == ["upfc_pi_kvdc", "upfc_plant"]  # the FMUs themselves were up to date
    assert (tmp_path / "upfc_plant_in.csv").is_file()
    changed = {p.name for p in tmp_path.glob("*_ref.csv") if p.stat().st_mtime_ns != data[p]}
    assert changed == {"upfc_pi_kvdc_ref.csv", "upfc_plant_ref.csv"}


def test_builder_errors_are_one_line_user_errors(tmp_path, monkeypatch):
    blocker = tmp_path / "file"
    blocker.write_text("")
    with pytest.raises(UserInputError, match="cannot write"):
        build_native_fmus(blocker / "sub", sets=("pi",))
    with pytest.raises(UserInputError, match="unknown controller set"):
        build_native_fmus(tmp_path / "out", sets=("nope",))
    missing = Compiler(("/nonexistent/cc",), "linux64", ".so")
    with pytest.raises(CompileError, match="cannot run"):
        build_native_fmus(tmp_path / "out2", sets=("pi",), compiler=missing)
    assert not list((tmp_path / "out2").glob("*.fmu"))
    import fmus.native.compiler as compiler

    monkeypatch.setattr(compiler, "host_compiler", lambda: None)  # a machine without cc, gcc or clang
    with pytest.raises(UserInputError, match="no C compiler"):
        build_native_fmus(tmp_path / "out3", sets=("pi",))


@needs_cc
@pytest.mark.skipif(not shutil.which("false"), reason="needs false(1)")
def test_a_failing_compiler_is_a_one_line_user_error_and_leaves_no_temporary_folder(tmp_path, monkeypatch):
    """CC=false (no output) and an unknown flag: a UserInputError whose one line names the compiler's first error
    line; neither the stage nor the compilers' build folder stays in the temporary directory."""
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(tmp))
    plat, suffix = host_platform()
    for command, words in ((("false",), ("false", "exit 1")),
                           ((*host_compiler().command, "-Werror=nonexistent-flag"), ("nonexistent-flag", "error"))):
        with pytest.raises(CompileError) as info:
            build_native_fmus(tmp_path / "out", sets=("pi",), compiler=Compiler(command, plat, suffix),
                              cross_check=False)
        assert isinstance(info.value, UserInputError)
        message = str(info.value)
        assert "\n" not in message and all(w in message for w in words), message
        assert list(tmp.iterdir()) == []
    assert not list((tmp_path / "out").glob("*.fmu"))


def test_a_set_but_unusable_cc_is_an_error_naming_it(tmp_path, monkeypatch):
    monkeypatch.setenv("CC", "/nonexistent/cc")
    with pytest.raises(UserInputError, match="/nonexistent/cc"):
        host_compiler()
    with pytest.raises(UserInputError, match="/nonexistent/cc"):
        build_native_fmus(tmp_path, sets=("pi",))
    monkeypatch.setenv("CC", " ")  # blank: as unset
    assert host_compiler() is None or host_compiler().command[0] in ("cc", "gcc", "clang")


@needs_cc
@pytest.mark.skipif(not shutil.which("false"), reason="needs false(1)")
def test_upfc_cosim_build_with_a_failing_compiler_says_so_in_one_line(tmp_path):
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    env = dict(os.environ, CC="false", TMPDIR=str(tmp))
    proc = subprocess.run([str(Path(sys.executable).parent / "upfc-cosim"), "build", "--kind", "native", "--set", "pi",
                           "--out", str(tmp_path / "out")], env=env, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 2, proc.stderr
    assert proc.stderr.count("\n") == 1 and "false" in proc.stderr, proc.stderr  # no traceback
    assert list(tmp.iterdir()) == []


@needs_cc
def test_a_pure_gain_design_builds_and_runs(tmp_path):
    """A design file may hold an order-0 controller (D only): it compiles and gives y = D (r - u)."""
    from fmpy import simulate_fmu
    from fmpy.validation import validate_fmu

    from controllers.definitions import Controller
    from controllers.realisation import Realisation
    from fmus.native.build import NativeComponent, _sources_and_guid, _write_fmu
    from fmus.native.variables import controller_model, controller_spec

    gain = Realisation.of(np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)), [[2.0]])
    spec = controller_spec("upfc_gain_kpe2", Controller("gain", "kpe2", "K = 2", gain, "K = 2", "test"), "gain")
    comp = NativeComponent(controller_model(spec), "controller", (spec["A"], spec["B"], spec["C"], spec["D"]))
    files, guid = _sources_and_guid(comp, [host_compiler()], "test")
    _write_fmu(comp, files, guid, tmp_path, [host_compiler()], "test")
    path = tmp_path / "upfc_gain_kpe2.fmu"
    assert validate_fmu(str(path)) == []
    u = np.array([(0.0, 0.5), (1.0, 0.5)], dtype=[("time", float), ("u", float)])
    out = simulate_fmu(str(path), stop_time=0.01, input=u, start_values={"ref_step_time": 0.0, "ref_step_size": 1.0})
    assert out["y"][-1] == 2.0 * (1.0 - 0.5)


def test_build_folder_passes_the_projects_validation():
    """The native folder carries cross-check data, and fmus.validation (FMPy's validate_fmu, a fresh simulate_fmu
    against the library reference to rtol 1e-9) passes on every FMU in it."""
    from fmus.validation import validate_dir

    report = validate_dir(native_dir(), libcosim=False)
    assert report.ok, [c.line() for c in report.checks if not c.ok]
    assert {c.subject for c in report.checks if c.what == "cross-check"} == {f"{n}.fmu" for n in NATIVE}
