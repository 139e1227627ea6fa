"""A built FMU runs where upfc-cosim is not installed: a fresh venv (no system site-packages) holding only NumPy
and SciPy, driven by a bare ctypes FMI host (no FMPy, no pythonfmu installed), reproduces FMPy's results."""
import json
import os
import shutil
import subprocess
import sys
import sysconfig
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmpy import simulate_fmu

HOST = r'''
import ctypes, json, sys
from ctypes import CFUNCTYPE, POINTER, Structure, c_char_p, c_double, c_int, c_size_t, c_uint, c_void_p, byref
from pathlib import Path

for name in ("plant", "controllers", "fmus", "cosim", "pythonfmu", "fmpy"):
    try:
        __import__(name)
    except ImportError:
        pass
    else:
        raise SystemExit(f"{name} is importable in the clean environment")

unzip, model_id, n_steps = Path(sys.argv[1]), sys.argv[2], int(sys.argv[3])
starts = json.loads(sys.argv[4])
lib = ctypes.CDLL(str(unzip / "binaries" / "linux64" / f"{model_id}.so"))
LOGGER = CFUNCTYPE(None, c_void_p, c_char_p, c_int, c_char_p, c_char_p)
messages = []
logger = LOGGER(lambda env, inst, status, cat, msg: messages.append((status, msg.decode())))
class Callbacks(Structure):
    _fields_ = [("logger", LOGGER), ("allocateMemory", c_void_p), ("freeMemory", c_void_p),
                ("stepFinished", c_void_p), ("componentEnvironment", c_void_p)]
cb = Callbacks(logger, None, None, None, None)
lib.fmi2Instantiate.restype = c_void_p
lib.fmi2Instantiate.argtypes = [c_char_p, c_int, c_char_p, c_char_p, POINTER(Callbacks), c_int, c_int]
import re
guid = re.search(r'guid="([^"]+)"', (unzip / "modelDescription.xml").read_text()).group(1)
c = lib.fmi2Instantiate(b"x", 1, guid.encode(), (unzip / "resources").as_uri().encode(), byref(cb), 0, 1)
assert c, messages
for f in ("fmi2SetupExperiment", "fmi2EnterInitializationMode", "fmi2ExitInitializationMode", "fmi2DoStep",
          "fmi2GetReal", "fmi2SetReal", "fmi2Terminate"):
    getattr(lib, f).restype = c_int
    getattr(lib, f).argtypes = [c_void_p]  # the component is a pointer: never let ctypes pass it as a C int
lib.fmi2SetupExperiment.argtypes = [c_void_p, c_int, c_double, c_double, c_int, c_double]
lib.fmi2DoStep.argtypes = [c_void_p, c_double, c_double, c_int]
lib.fmi2GetReal.argtypes = lib.fmi2SetReal.argtypes = [c_void_p, POINTER(c_uint), c_size_t, POINTER(c_double)]
vrs = dict(re.findall(r'name="([^"]+)" valueReference="(\d+)"', (unzip / "modelDescription.xml").read_text()))
def setr(name, value):
    assert lib.fmi2SetReal(c, (c_uint * 1)(int(vrs[name])), 1, (c_double * 1)(value)) == 0
def getr(name):
    v = (c_double * 1)()
    assert lib.fmi2GetReal(c, (c_uint * 1)(int(vrs[name])), 1, v) == 0
    return v[0]
assert lib.fmi2SetupExperiment(c, 0, 0.0, 0.0, 0, 0.0) == 0
for k, v in starts.items():
    setr(k, v)
assert lib.fmi2EnterInitializationMode(c) == 0 and lib.fmi2ExitInitializationMode(c) == 0
outs = sys.argv[5].split(",")
rows = [[getr(o) for o in outs]]
for k in range(n_steps):
    assert lib.fmi2DoStep(c, k * 1e-3, 1e-3, 1) == 0, messages
    rows.append([getr(o) for o in outs])
lib.fmi2Terminate(c)
lib.fmi2FreeInstance.restype, lib.fmi2FreeInstance.argtypes = None, [c_void_p]
lib.fmi2FreeInstance(c)
import numpy
print(json.dumps({"rows": rows, "numpy": numpy.__file__, "errors": [m for s, m in messages if s >= 3]}))
'''


@pytest.fixture(scope="module")
def clean_python(tmp_path_factory):
    """A venv without pip and without system site-packages; only NumPy linked in through a .pth file (no FMU
    needs SciPy)."""
    root = tmp_path_factory.mktemp("clean")
    base = getattr(sys, "_base_executable", sys.executable)
    subprocess.run([base, "-m", "venv", "--without-pip", str(root / "venv")], check=True)
    deps = root / "deps"
    deps.mkdir()
    site = Path(sysconfig.get_paths()["purelib"])
    import numpy  # locate the installed copy

    for pkg in (Path(numpy.__file__).parent,):
        for item in (pkg, pkg.parent / f"{pkg.name}.libs"):
            if item.exists():
                (deps / item.name).symlink_to(item)
    py = root / "venv" / "bin" / "python"
    venv_site = Path(subprocess.run([str(py), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                                    capture_output=True, text=True, check=True).stdout.strip())
    (venv_site / "numpy.pth").write_text(str(deps) + "\n")
    assert site != venv_site
    return py, root


@pytest.mark.parametrize("name,starts,outputs", [
    ("upfc_plant", {"pm_step_time": 0.05, "pm_step_size": 0.02}, ["Pe2", "dw", "Vdc"]),
    ("upfc_pi_kpe2", {"ref_step_time": 0.0, "ref_step_size": 0.1}, ["y"]),
])
def test_fmu_runs_without_upfc_cosim_installed(built_fmus, clean_python, name, starts, outputs):
    py, root = clean_python
    unzip = root / name
    with zipfile.ZipFile(built_fmus / f"{name}.fmu") as zf:
        zf.extractall(unzip)
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME", "VIRTUAL_ENV")}
    proc = subprocess.run([str(py), "-c", HOST, str(unzip), name, "100", json.dumps(starts), ",".join(outputs)],
                          capture_output=True, text=True, cwd=root, env=env, timeout=120)
    # pythonfmu 0.7.0's native library frees its interpreter guard twice at exit (heap corruption: SIGABRT "free():
    # corrupted unsorted chunks" after correct results, in every run of this host before the slaves defused it).
    assert proc.returncode == 0, proc.stderr[-2000:]
    out = json.loads(proc.stdout.strip().splitlines()[-1])
    assert out["errors"] == [] and str(root / "deps") in out["numpy"]
    ref = simulate_fmu(str(built_fmus / f"{name}.fmu"), stop_time=0.1, output_interval=1e-3,
                       start_values=starts, output=outputs)
    got = np.array(out["rows"])
    for i, o in enumerate(outputs):  # the host's time points are k * 1e-3, FMPy's differ in the last bits
        # the same code, so only those time bits (dt ~ 1e-19 s, |dy/dt| dt << 1e-15) and summation order differ
        assert np.allclose(got[:, i], ref[o], rtol=1e-12, atol=1e-15), o
    assert np.ptp(got[:, 0]) > 1e-6  # the scenario moved the output


C_HOST = r"""
/* Minimal non-Python FMI 2.0 co-simulation host, driving an FMU the way fmuCheck does: instantiate, set start
   values, initialise, N steps of h, read outputs, terminate, free the instance, dlclose the library, exit.
   argv: so-path resource-uri guid n-steps h out-vrs(comma separated) [vr=value ...] (set before initialisation)
   stdout: the outputs after the last step, "%.17g" separated by spaces.
   stderr: one line per logged message, "LOG <status> <message>".
   exit:   0 ok, 2 usage, 3 dlopen, 4 fmi2Instantiate returned NULL, 5 initialisation, 6 doStep, 7 getReal,
           8 setReal. */
#include <dlfcn.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

typedef void* fmi2Component;
typedef struct {
    void (*logger)(void*, const char*, int, const char*, const char*, ...);
    void* (*allocateMemory)(size_t, size_t);
    void (*freeMemory)(void*);
    void* stepFinished;
    void* componentEnvironment;
} fmi2CallbackFunctions;

static void logger(void* env, const char* inst, int status, const char* cat, const char* msg, ...) {
    char text[4096];
    va_list ap;
    va_start(ap, msg);
    vsnprintf(text, sizeof text, msg, ap);
    va_end(ap);
    for (char* p = text; *p; ++p) if (*p == '\n') *p = ' ';
    fprintf(stderr, "LOG %d %s\n", status, text);
}

int main(int argc, char** argv) {
    if (argc < 7) return 2;
    void* h = dlopen(argv[1], RTLD_NOW | RTLD_LOCAL);
    if (!h) { fprintf(stderr, "dlopen: %s\n", dlerror()); return 3; }
    fmi2Component (*inst)(const char*, int, const char*, const char*, const fmi2CallbackFunctions*, int, int) =
        dlsym(h, "fmi2Instantiate");
    int (*setup)(fmi2Component, int, double, double, int, double) = dlsym(h, "fmi2SetupExperiment");
    int (*enter)(fmi2Component) = dlsym(h, "fmi2EnterInitializationMode");
    int (*exit_)(fmi2Component) = dlsym(h, "fmi2ExitInitializationMode");
    int (*step)(fmi2Component, double, double, int) = dlsym(h, "fmi2DoStep");
    int (*get)(fmi2Component, const unsigned*, size_t, double*) = dlsym(h, "fmi2GetReal");
    int (*set)(fmi2Component, const unsigned*, size_t, const double*) = dlsym(h, "fmi2SetReal");
    int (*term)(fmi2Component) = dlsym(h, "fmi2Terminate");
    void (*freei)(fmi2Component) = dlsym(h, "fmi2FreeInstance");
    fmi2CallbackFunctions cb = {logger, calloc, free, NULL, NULL};
    fmi2Component c = inst("chost", 1, argv[3], argv[2], &cb, 0, 1);
    if (!c) return 4;
    for (int i = 7; i < argc; ++i) {
        unsigned vr = (unsigned)strtoul(argv[i], NULL, 10);
        double value = atof(strchr(argv[i], '=') + 1);
        if (set(c, &vr, 1, &value)) return 8;
    }
    if (setup(c, 0, 0.0, 0.0, 0, 0.0) || enter(c) || exit_(c)) return 5;
    int n = atoi(argv[4]);
    double dt = atof(argv[5]);
    for (int k = 0; k < n; ++k) {
        if (step(c, k * dt, dt, 1)) return 6;
    }
    for (char* tok = strtok(argv[6], ","); tok; tok = strtok(NULL, ",")) {
        unsigned vr = (unsigned)strtoul(tok, NULL, 10);
        double y;
        if (get(c, &vr, 1, &y)) return 7;
        printf("%.17g ", y);
    }
    printf("\n");
    term(c);
    freei(c);
    dlclose(h);
    return 0;
}
"""

#: Scenario per kind of FMU: start values set before initialisation, outputs read after N_STEPS steps of 1 ms.
N_STEPS = 200
PLANT_CASE = ({"dmB_kpe2": 0.01}, ["Pe2", "dw"])
CONTROLLER_CASE = ({"u": 0.1}, ["y", "e"])
#: Runs per FMU in a fresh host process: pythonfmu 0.7's exit fault depended on the heap layout (it aborted in
#: 10 of 10 runs with SciPy loaded, rarely without), so one clean exit proves little.
REPEATS = 20


def _fmu_names(built_fmus) -> list[str]:
    return sorted(p.stem for p in built_fmus.glob("upfc_*.fmu"))


@pytest.fixture(scope="module")
def c_host(tmp_path_factory):
    """The C host, compiled once."""
    if shutil.which("gcc") is None:
        pytest.skip("needs a C compiler (gcc)")
    root = tmp_path_factory.mktemp("chost")
    (root / "host.c").write_text(C_HOST)
    subprocess.run(["gcc", "-O1", "-o", str(root / "host"), str(root / "host.c"), "-ldl"], check=True)
    return root / "host"


def _host_env(deps: Path | None, block: str = "", blocker: Path | None = None) -> dict:
    """Environment of a C host with a preloaded shared libpython; ``deps`` on PYTHONPATH; modules in ``block``
    made unimportable by a sitecustomize in ``blocker`` (as if not installed)."""
    env = {k: v for k, v in os.environ.items() if not k.startswith(("PYTHON", "VIRTUAL_ENV", "LD_"))}
    libpython = Path(sysconfig.get_config_var("LIBDIR")) / sysconfig.get_config_var("INSTSONAME")
    paths = [str(p) for p in (blocker, deps) if p is not None]
    env.update(LD_PRELOAD=str(libpython), PYTHONHOME=sys.base_prefix, PYTHONPATH=os.pathsep.join(paths),
               PYTHONNOUSERSITE="1", UPFC_TEST_BLOCKED_MODULES=block)
    return env


BLOCKER = '''
"""Test helper: the modules named in UPFC_TEST_BLOCKED_MODULES cannot be imported (as if not installed)."""
import os
import sys

BLOCKED = set(filter(None, os.environ.get("UPFC_TEST_BLOCKED_MODULES", "").split(",")))


class Blocker:
    def find_spec(self, name, path=None, target=None):
        if name.partition(".")[0] in BLOCKED:
            raise ModuleNotFoundError(f"No module named {name!r} (blocked by the test)", name=name)
        return None


sys.meta_path.insert(0, Blocker())
'''


@pytest.fixture(scope="module")
def blocker(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("blocker")
    (root / "sitecustomize.py").write_text(BLOCKER)
    return root


class HostRun:
    """One run of the C host on one FMU: exit code, outputs, logged (status, message) pairs."""

    def __init__(self, proc):
        self.returncode = proc.returncode
        self.values = [float(v) for v in proc.stdout.split()]
        self.log = [(int(line.split(" ", 2)[1]), line.split(" ", 2)[2] if line.count(" ") >= 2 else "")
                    for line in proc.stderr.splitlines() if line.startswith("LOG ")]
        self.stderr = proc.stderr


@pytest.fixture(scope="module")
def run_in_c_host(built_fmus, c_host, clean_python, tmp_path_factory):
    """``run(name, env=None, wrapper=())`` -> HostRun of the FMU's case (PLANT_CASE or CONTROLLER_CASE)."""
    from fmpy import read_model_description

    _, clean_root = clean_python
    unzip_root = tmp_path_factory.mktemp("unzipped_for_chost")
    cache = {}

    def run(name, env=None, wrapper=(), timeout=120):
        if name not in cache:
            with zipfile.ZipFile(built_fmus / f"{name}.fmu") as zf:
                zf.extractall(unzip_root / name)
            md = read_model_description(str(built_fmus / f"{name}.fmu"))
            cache[name] = md, {v.name: v.valueReference for v in md.modelVariables}
        md, vr = cache[name]
        starts, outputs = PLANT_CASE if name == "upfc_plant" else CONTROLLER_CASE
        args = [*wrapper, str(c_host), str(unzip_root / name / "binaries" / "linux64" / f"{name}.so"),
                (unzip_root / name / "resources").as_uri(), md.guid, str(N_STEPS), "0.001",
                ",".join(str(vr[o]) for o in outputs), *(f"{vr[k]}={v!r}" for k, v in starts.items())]
        proc = subprocess.run(args, capture_output=True, text=True, timeout=timeout,
                              env=env if env is not None else _host_env(clean_root / "deps"))
        return HostRun(proc)

    return run


def _reference(built_fmus, name) -> list[float]:
    """The outputs the C host must print: the LTI kernel stepped directly (controllers, same doubles, so equal to
    rounding), FMPy running the FMU (plant)."""
    starts, outputs = PLANT_CASE if name == "upfc_plant" else CONTROLLER_CASE
    if name == "upfc_plant":
        inputs = np.array([(0.0, starts["dmB_kpe2"]), (1.0, starts["dmB_kpe2"])],
                          dtype=[("time", float), ("dmB_kpe2", float)])
        ref = simulate_fmu(str(built_fmus / "upfc_plant.fmu"), stop_time=N_STEPS * 1e-3, output_interval=1e-3,
                           output=outputs, input=inputs)
        return [float(ref[o][-1]) for o in outputs]
    from controllers.lti_kernel import LtiKernel
    from fmus.components import components_for

    ctrl = components_for(("published", "pi", "mu") if (built_fmus / "upfc_mu_kpe2.fmu").exists()
                          else ("published", "pi"))[name].controller
    kernel = LtiKernel(*ctrl.matrices)
    e = -starts["u"]  # r = 0 (no reference step): e = r - u
    for _ in range(N_STEPS):
        kernel.step(e, 1e-3)
    return [kernel.output(e), e]


def _check_numbers(built_fmus, name, run: HostRun) -> None:
    expected = _reference(built_fmus, name)
    # Same code on the same doubles (controllers) or FMPy at time points k * 1e-3 that differ from the C host's
    # in the last bits (plant): agreement to ~1e3 roundings.
    assert run.values == pytest.approx(expected, rel=1e-12, abs=1e-15), name
    assert abs(expected[0]) > 1e-6  # the input moved the output


def test_a_c_host_cannot_load_a_python_fmu_without_a_preloaded_libpython(run_in_c_host):
    """The documented trap (docs/fmus.md): pythonfmu's library does not link libpython."""
    env = {k: v for k, v in os.environ.items() if not k.startswith(("PYTHON", "VIRTUAL_ENV", "LD_"))}
    run = run_in_c_host("upfc_pi_kpe2", env=env)
    assert run.returncode == 3 and "undefined symbol: _Py" in run.stderr


def test_every_python_fmu_runs_in_a_c_host_with_correct_numbers(built_fmus, run_in_c_host):
    names = _fmu_names(built_fmus)
    assert "upfc_plant" in names and len(names) >= 6  # plant, damping and two per set
    for name in names:
        run = run_in_c_host(name)
        assert run.returncode == 0, (name, run.stderr[-2000:])
        assert not [m for s, m in run.log if s >= 3], name  # nothing logged as error or fatal
        _check_numbers(built_fmus, name, run)


def _repeat(built_fmus, run_in_c_host, name, repeats=REPEATS):
    expected = _reference(built_fmus, name)
    codes = []
    for _ in range(repeats):
        run = run_in_c_host(name)
        codes.append(run.returncode)
        if run.returncode == 0:
            assert run.values == pytest.approx(expected, rel=1e-12, abs=1e-15), name
    assert codes == [0] * repeats, (name, codes)  # 134 was SIGABRT: "free(): corrupted unsorted chunks"


@pytest.mark.parametrize("name", ["upfc_plant", "upfc_published_kpe2"])
def test_a_c_host_exits_0_in_each_of_5_runs(built_fmus, run_in_c_host, name):
    """One FMU of each slave class (PlantSlave; ControllerSlave, whose FMUs differ only in their matrices): 5
    fresh host processes each (the abort at exit this guards against came in 10 of 10 runs; with an abort rate
    of even 1/2 five clean runs happen by chance 3 % of the time). Every FMU 20 times is
    test_every_fmu_exits_0_in_each_of_20_runs (slow)."""
    _repeat(built_fmus, run_in_c_host, name, repeats=5)


@pytest.mark.slow
def test_every_fmu_exits_0_in_each_of_20_runs(built_fmus, run_in_c_host):
    for name in _fmu_names(built_fmus):
        _repeat(built_fmus, run_in_c_host, name)


@pytest.mark.parametrize("name,missing", [("upfc_pi_kpe2", "numpy"), ("upfc_plant", "numpy")])
def test_a_missing_module_fails_instantiation_in_a_c_host(run_in_c_host, clean_python, blocker, name, missing):
    """fmi2Instantiate returns NULL (host exit 4) with the reason logged as fmi2Fatal, naming the module; and the
    host still exits cleanly (no abort at exit after the failed instantiation)."""
    _, clean_root = clean_python
    run = run_in_c_host(name, env=_host_env(clean_root / "deps", block=missing, blocker=blocker))
    assert run.returncode == 4, run.stderr[-2000:]
    fatal = [m for s, m in run.log if s == 4]  # fmi2Fatal
    assert any("ModuleNotFoundError" in m and repr(missing) in m for m in fatal), run.log


FMPY_HOST = r'''
import json, sys
from fmpy import extract, read_model_description
from fmpy.fmi1 import calloc, free
from fmpy.fmi2 import (FMU2Slave, fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE,
                       fmi2CallbackFunctions, fmi2CallbackLoggerTYPE)
fmu, steps, starts = sys.argv[1], int(sys.argv[2]), json.loads(sys.argv[3])
md = read_model_description(fmu)
vr = {v.name: v.valueReference for v in md.modelVariables}
log = []
callbacks = fmi2CallbackFunctions()
callbacks.logger = fmi2CallbackLoggerTYPE(lambda env, inst, status, cat, msg: log.append((status, msg.decode())))
callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
slave = FMU2Slave(guid=md.guid, unzipDirectory=extract(fmu), modelIdentifier=md.coSimulation.modelIdentifier,
                  instanceName="x")
try:
    slave.instantiate(loggingOn=True, callbacks=callbacks)
except Exception:  # FMPy raises when fmi2Instantiate returns NULL
    print(json.dumps({"instantiated": False, "log": log, "scipy": "scipy" in sys.modules}))
    raise SystemExit(0)
slave.setupExperiment(startTime=0.0)
slave.setReal([vr[k] for k in starts], list(starts.values()))
slave.enterInitializationMode()
slave.exitInitializationMode()
for k in range(steps):
    slave.doStep(k * 1e-3, 1e-3)
out = slave.getReal([vr[sys.argv[4]]])
slave.terminate()
slave.freeInstance()
print(json.dumps({"instantiated": True, "y": out[0], "log": log, "scipy": "scipy" in sys.modules}))
'''


def _fmpy_host(fmu: Path, cwd: Path, env=None, read: str = "y") -> dict:
    starts = CONTROLLER_CASE[0] if read == "y" else PLANT_CASE[0]
    proc = subprocess.run([sys.executable, "-c", FMPY_HOST, str(fmu), str(N_STEPS), json.dumps(starts), read],
                          capture_output=True, text=True, timeout=120, cwd=cwd, env=env)
    assert proc.returncode == 0, proc.stderr[-2000:]
    return json.loads(proc.stdout.strip().splitlines()[-1])


def test_no_fmu_needs_scipy_in_an_fmpy_host(built_fmus, blocker, tmp_path):
    """With SciPy unimportable (FMPy itself needs NumPy, so only SciPy can be hidden there) every FMU still
    instantiates, steps and gives the numbers of an unblocked run: none of them needs SciPy."""
    env = dict(os.environ, PYTHONPATH=str(blocker), UPFC_TEST_BLOCKED_MODULES="scipy")
    for name in ("upfc_plant", "upfc_mu_kvdc"):
        out = _fmpy_host(built_fmus / f"{name}.fmu", tmp_path, env, read="Pe2" if name == "upfc_plant" else "y")
        assert out["instantiated"] and out["scipy"] is False, (name, out["log"])
        free = _fmpy_host(built_fmus / f"{name}.fmu", tmp_path, read="Pe2" if name == "upfc_plant" else "y")
        assert out["y"] == free["y"], name  # the same code on the same inputs: bit-identical


def test_controller_fmus_never_import_scipy_in_an_fmpy_host(built_fmus, tmp_path):
    """Loaded, instantiated and stepped in a fresh FMPy process, no controller FMU puts SciPy in sys.modules."""
    for name in _fmu_names(built_fmus):
        if name == "upfc_plant":
            continue
        out = _fmpy_host(built_fmus / f"{name}.fmu", tmp_path)
        assert out["instantiated"] and out["scipy"] is False, name
        assert out["y"] == pytest.approx(_reference(built_fmus, name)[0], rel=1e-12, abs=1e-15), name


def _imports(source: str) -> set[str]:
    """Top-level names of the absolute imports in a Python source (relative ones stay inside the FMU)."""
    import ast

    names = set()
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            names.update(alias.name.partition(".")[0] for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            names.add(node.module.partition(".")[0])
    return names


def test_bundled_modules_never_import_scipy(built_fmus):
    """Every Python file an FMU bundles (slave script, runtime package, physics, pythonfmu's copy) read from the
    archive: no FMU imports SciPy anywhere (the plant's operating point uses plant/newton.py)."""
    for name in _fmu_names(built_fmus):
        with zipfile.ZipFile(built_fmus / f"{name}.fmu") as zf:
            users = {n for n in zf.namelist() if n.startswith("resources/") and n.endswith(".py")
                     and "scipy" in _imports(zf.read(n).decode())}
        assert users == set(), (name, users)


def test_host_detection_needs_no_sys_orig_argv(monkeypatch):
    """Python 3.9 has no sys.orig_argv (3.10+): the feature test answers False, the choice safe in both hosts."""
    from fmus.runtime.native_host import python_started_by_host

    monkeypatch.setattr(sys, "orig_argv", ["python", "-c", "..."], raising=False)
    assert python_started_by_host() is True
    monkeypatch.setattr(sys, "orig_argv", [])  # what Py_Initialize in pythonfmu's worker thread leaves
    assert python_started_by_host() is False
    monkeypatch.delattr(sys, "orig_argv")
    assert python_started_by_host() is False


def _oldest_python() -> str | None:
    """An interpreter older than 3.10 (no sys.orig_argv) found on this machine, or None."""
    candidates = [shutil.which(f"python3.{minor}") for minor in (9, 8)]
    candidates += sorted((str(p) for p in Path("/root/.pyenv/versions").glob("3.[89].*/bin/python")), reverse=True)
    for exe in filter(None, candidates):
        probe = subprocess.run([exe, "-c", "import sys; print(hasattr(sys, 'orig_argv'))"], capture_output=True,
                               text=True)
        if probe.returncode == 0 and probe.stdout.strip() == "False":
            return exe
    return None


FLOOR_PROBE = r'''
import importlib, json, sys
resources = sys.argv[1]
sys.path.insert(0, resources)
module = open(resources + "/slavemodule.txt").read().strip()
slave = importlib.import_module(module)  # the script, its runtime package and pythonfmu's bundled copy
native_host = [sys.modules[m] for m in sys.modules if m.endswith(".native_host")][0]
out = {"version": list(sys.version_info[:2]), "started_by_host": native_host.python_started_by_host()}
cls = [v for v in vars(slave).values() if isinstance(v, type) and v.__module__ == module][0]
try:
    cls(instance_name="x", resources=resources)
except ModuleNotFoundError as exc:
    out["missing"] = exc.name
print(json.dumps(out))
'''


def test_the_bundled_code_imports_and_reports_a_missing_numpy_on_python_3_8_or_3_9(built_fmus, tmp_path):
    """On an interpreter without sys.orig_argv and without NumPy (the pyenv builds here), the controller FMU's
    bundled script and runtime import, the host test answers False, and instantiation names the missing NumPy."""
    exe = _oldest_python()
    if exe is None:
        pytest.skip("no Python 3.8 or 3.9 on this machine")
    with zipfile.ZipFile(built_fmus / "upfc_pi_kpe2.fmu") as zf:
        zf.extractall(tmp_path)
    env = {k: v for k, v in os.environ.items() if not k.startswith(("PYTHON", "VIRTUAL_ENV"))}
    proc = subprocess.run([exe, "-I", "-c", FLOOR_PROBE, str(tmp_path / "resources")], capture_output=True,
                          text=True, env=env, timeout=60)
    assert proc.returncode == 0, proc.stderr[-2000:]
    out = json.loads(proc.stdout)
    assert out["version"] < [3, 10] and out["started_by_host"] is False
    has_numpy = subprocess.run([exe, "-I", "-c", "import numpy"], capture_output=True).returncode == 0
    assert out.get("missing") == (None if has_numpy else "numpy")


def _floor_env(floor_python: str) -> tuple[dict, Path]:
    """C-host environment for another CPython (a venv's python with NumPy): its libpython, home and site."""
    q = subprocess.run([floor_python, "-c", "import json, sys, sysconfig; print(json.dumps([sys.base_prefix, "
                        "sysconfig.get_config_var('LIBDIR'), sysconfig.get_config_var('INSTSONAME'), "
                        "sysconfig.get_paths()['purelib'], sys.version_info[:2]]))"],
                       capture_output=True, text=True, check=True)
    base, libdir, soname, site, version = json.loads(q.stdout)
    env = {k: v for k, v in os.environ.items() if not k.startswith(("PYTHON", "VIRTUAL_ENV", "LD_"))}
    env.update(LD_PRELOAD=str(Path(libdir) / soname), PYTHONHOME=base, PYTHONPATH=site, PYTHONNOUSERSITE="1")
    return env, tuple(version)


@pytest.mark.skipif(not os.environ.get("UPFC_FLOOR_PYTHON"), reason="set UPFC_FLOOR_PYTHON to a Python 3.9 "
                    "(shared libpython) with NumPy, and SciPy for the plant")
def test_the_fmus_run_on_the_floor_python(built_fmus, run_in_c_host, tmp_path):
    """The whole FMU, pythonfmu's native library included, on the oldest supported Python (3.9: NumPy 2.0's
    floor, no sys.orig_argv, so the exit fix takes its at-exit path in both kinds of host): in the C host and in
    the bare ctypes Python host, exit 0 in 20 runs each, the same numbers as on this Python."""
    floor = os.environ["UPFC_FLOOR_PYTHON"]
    env, version = _floor_env(floor)
    assert version < (3, 10)
    cases = {"upfc_pi_kpe2": ({"ref_step_time": 0.0, "ref_step_size": 0.1}, ["y"]),
             "upfc_plant": ({"pm_step_time": 0.05, "pm_step_size": 0.02}, ["Pe2"])}
    for name in ["upfc_pi_kpe2", "upfc_plant"]:
        expected = _reference(built_fmus, name)
        for _ in range(REPEATS):
            run = run_in_c_host(name, env=env)
            assert run.returncode == 0, (name, run.stderr[-2000:])
            assert run.values == pytest.approx(expected, rel=1e-12, abs=1e-15), name
        with zipfile.ZipFile(built_fmus / f"{name}.fmu") as zf:
            zf.extractall(tmp_path / name)
        starts, outputs = cases[name]
        py_env = {k: v for k, v in os.environ.items() if not k.startswith(("PYTHON", "VIRTUAL_ENV"))}
        rows = None
        for _ in range(REPEATS):
            proc = subprocess.run([floor, "-c", HOST, str(tmp_path / name), name, "100", json.dumps(starts),
                                   ",".join(outputs)], capture_output=True, text=True, cwd=tmp_path, env=py_env,
                                  timeout=120)
            assert proc.returncode == 0, (name, proc.stderr[-2000:])
            got = json.loads(proc.stdout.strip().splitlines()[-1])["rows"]
            assert rows is None or got == rows  # bit-identical from run to run
            rows = got
        ref = simulate_fmu(str(built_fmus / f"{name}.fmu"), stop_time=0.1, output_interval=1e-3,
                           start_values=starts, output=outputs)
        # NumPy 2.0 vs 2.4 (different BLAS builds) on the same algorithm: a few roundings per step
        assert np.allclose(np.array(rows)[:, 0], ref[outputs[0]], rtol=1e-12, atol=1e-15), name


@pytest.mark.slow
@pytest.mark.skipif(shutil.which("valgrind") is None, reason="needs valgrind")
@pytest.mark.parametrize("name", ["upfc_published_kpe2", "upfc_plant"])
def test_no_invalid_memory_access_at_exit_under_valgrind(built_fmus, run_in_c_host, clean_python, tmp_path, name):
    """valgrind memcheck over one C-host run: no invalid read, write or free involving pythonfmu's library or the
    exit handlers (before the fix: "Invalid read of size 4 ... finalizePythonInterpreter ... inside a block of size
    128 free'd"). The dynamic loader's vectorised strncmp over-reads (is_dst in ld.so) are valgrind's known false
    positives and not counted. SciPy's own use-after-free when Python finalizes (_uarray's globals_free) is
    reported for the plant, which still imports SciPy; it is counted for the controllers only."""
    import xml.etree.ElementTree as ET

    _, clean_root = clean_python
    xml = tmp_path / "vg.xml"
    env = dict(_host_env(clean_root / "deps"), PYTHONMALLOC="malloc")
    run = run_in_c_host(name, env=env, timeout=600,
                        wrapper=["valgrind", "--xml=yes", f"--xml-file={xml}", "--leak-check=no"])
    assert run.returncode == 0, run.stderr[-2000:]
    bad = []
    for error in ET.parse(xml).getroot().iter("error"):
        kind = error.findtext("kind")
        if not kind.startswith("Invalid"):
            continue  # "uninitialised value" reports inside CPython's own code are not memory corruption
        frames = [(f.findtext("fn") or "", f.findtext("obj") or "") for f in error.iter("frame")]
        if any(fn == "is_dst" for fn, _ in frames):
            continue
        bad.append((kind, frames[:6]))
    assert bad == [], bad
