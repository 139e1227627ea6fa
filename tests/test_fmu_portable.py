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
import numpy, scipy
print(json.dumps({"rows": rows, "numpy": numpy.__file__, "errors": [m for s, m in messages if s >= 3]}))
'''


@pytest.fixture(scope="module")
def clean_python(tmp_path_factory):
    """A venv without pip and without system site-packages; NumPy and SciPy linked in through a .pth file."""
    root = tmp_path_factory.mktemp("clean")
    base = getattr(sys, "_base_executable", sys.executable)
    subprocess.run([base, "-m", "venv", "--without-pip", str(root / "venv")], check=True)
    deps = root / "deps"
    deps.mkdir()
    site = Path(sysconfig.get_paths()["purelib"])
    import numpy, scipy  # noqa: E401 - locate the installed copies

    for pkg in (Path(numpy.__file__).parent, Path(scipy.__file__).parent):
        for item in (pkg, pkg.parent / f"{pkg.name}.libs"):
            if item.exists():
                (deps / item.name).symlink_to(item)
    py = root / "venv" / "bin" / "python"
    venv_site = Path(subprocess.run([str(py), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                                    capture_output=True, text=True, check=True).stdout.strip())
    (venv_site / "numpy_scipy.pth").write_text(str(deps) + "\n")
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
/* Minimal non-Python FMI 2.0 co-simulation host: runs one FMU for N steps, prints one output. */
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
    fprintf(stderr, "[%s %d] %s\n", inst, status, msg);
}

int main(int argc, char** argv) {
    /* argv: so-path resource-uri guid vr-out n-steps vr-in value-in */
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
    void (*freei)(fmi2Component) = dlsym(h, "fmi2FreeInstance");
    fmi2CallbackFunctions cb = {logger, calloc, free, NULL, NULL};
    fmi2Component c = inst("chost", 1, argv[3], argv[2], &cb, 0, 1);
    if (!c) { fprintf(stderr, "instantiate failed\n"); return 4; }
    if (setup(c, 0, 0.0, 0.0, 0, 0.0) || enter(c) || exit_(c)) return 5;
    unsigned vr = (unsigned)atoi(argv[4]);
    int n = atoi(argv[5]);
    double y = 0.0;
    unsigned vr_in = (unsigned)atoi(argv[6]);
    double u = atof(argv[7]);
    if (set(c, &vr_in, 1, &u)) return 8;
    for (int k = 0; k < n; ++k) {
        if (step(c, k * 1e-3, 1e-3, 1)) return 6;
    }
    if (get(c, &vr, 1, &y)) return 7;
    printf("%.17g\n", y);
    freei(c);
    return 0;
}
"""


@pytest.mark.skipif(shutil.which("gcc") is None, reason="needs a C compiler")
def test_fmu_runs_in_a_non_python_host(built_fmus, clean_python, tmp_path):
    """A C host: without a preloaded libpython the FMU cannot load (the documented trap); with it, and with the
    interpreter pointed at its stdlib and at NumPy/SciPy, the plant FMU gives FMPy's numbers."""
    _, root = clean_python
    (tmp_path / "host.c").write_text(C_HOST)
    subprocess.run(["gcc", "-O1", "-o", str(tmp_path / "host"), str(tmp_path / "host.c"), "-ldl"], check=True)
    unzip = tmp_path / "plant"
    with zipfile.ZipFile(built_fmus / "upfc_plant.fmu") as zf:
        zf.extractall(unzip)
    from fmpy import read_model_description

    md = read_model_description(str(built_fmus / "upfc_plant.fmu"))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    args = [str(tmp_path / "host"), str(unzip / "binaries" / "linux64" / "upfc_plant.so"),
            (unzip / "resources").as_uri(), md.guid, str(vr["Pe2"]), "200", str(vr["dmB_kpe2"]), "0.01"]
    env = {k: v for k, v in os.environ.items() if not k.startswith(("PYTHON", "VIRTUAL_ENV", "LD_"))}
    bare = subprocess.run(args, capture_output=True, text=True, env=env, timeout=60)
    assert bare.returncode != 0 and "undefined symbol: _Py" in bare.stderr
    libpython = Path(sysconfig.get_config_var("LIBDIR")) / sysconfig.get_config_var("INSTSONAME")
    env.update(LD_PRELOAD=str(libpython), PYTHONHOME=sys.base_prefix, PYTHONPATH=str(root / "deps"),
               PYTHONNOUSERSITE="1")
    proc = subprocess.run(args, capture_output=True, text=True, env=env, timeout=120)
    assert proc.returncode == 0, proc.stderr[-2000:]
    inputs = np.array([(0.0, 0.01), (0.2, 0.01)], dtype=[("time", float), ("dmB_kpe2", float)])
    ref = simulate_fmu(str(built_fmus / "upfc_plant.fmu"), stop_time=0.2, output_interval=1e-3, output=["Pe2"],
                       input=inputs)
    # the same FMU binary in two hosts: only last-bit time differences (and the printed repr, exact) differ
    assert float(proc.stdout.strip()) == pytest.approx(ref["Pe2"][-1], rel=1e-12)
    from plant import PlantParams, operating_point

    assert abs(ref["Pe2"][-1] - operating_point(PlantParams()).Pe2) > 1e-3  # the input moved Pe2
