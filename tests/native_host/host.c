/* A minimal FMI 2.0 co-simulation host in plain C (no Python): loads a native FMU's shared library, runs two
 * instances side by side for N steps of h seconds with input vr_in = 1e-3 * sin(t) (or none), and prints
 * output vr_out of the first instance at the end as %.17g.
 *
 * usage: host LIBRARY GUID STEPS H VR_IN VR_OUT [time]      (VR_IN = -1: no input)
 * With "time", a second line gives the microseconds per step per instance, set + doStep + get measured in C
 * (benchmarks/bench_native.py: the FMU's own cost, without Python's call overhead).
 * exit: 0 ok; 2 usage or loading failure; 3 an FMI call did not return fmi2OK; 4 the instances disagree;
 *       5 a non-finite output. Compiled by tests/test_native_host.py against FMPy's FMI 2.0 headers.
 */
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include "fmi2Functions.h"

#ifdef _WIN32
#include <windows.h>
typedef HMODULE Library;
static Library open_library(const char *path) { return LoadLibraryA(path); }
static void *symbol(Library lib, const char *name) { return (void *)GetProcAddress(lib, name); }
static void close_library(Library lib) { FreeLibrary(lib); }
static const char *load_error(void) { return "LoadLibrary failed"; }
static double now_us(void) {
    LARGE_INTEGER f, c;
    QueryPerformanceFrequency(&f);
    QueryPerformanceCounter(&c);
    return (double)c.QuadPart * 1e6 / (double)f.QuadPart;
}
#else
#include <dlfcn.h>
#include <time.h>
typedef void *Library;
static Library open_library(const char *path) { return dlopen(path, RTLD_NOW | RTLD_LOCAL); }
static void *symbol(Library lib, const char *name) { return dlsym(lib, name); }
static void close_library(Library lib) { dlclose(lib); }
static const char *load_error(void) { return dlerror(); }
static double now_us(void) {
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return ts.tv_sec * 1e6 + ts.tv_nsec * 1e-3;
}
#endif

static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status, fmi2String category,
                   fmi2String message, ...) {
    va_list ap;
    (void)env;
    fprintf(stderr, "[%s %d %s] ", name, (int)status, category);
    va_start(ap, message);
    vfprintf(stderr, message, ap);
    va_end(ap);
    fputc('\n', stderr);
}

#define LOAD(T, name) T name = (T)symbol(lib, #name); if (!name) { fprintf(stderr, "missing %s\n", #name); return 2; }
#define CHECK(call) do { if ((call) != fmi2OK) { fprintf(stderr, "failed: %s\n", #call); return 3; } } while (0)

int main(int argc, char **argv) {
    Library lib;
    double t_start = 0.0, t_end = 0.0;
    fmi2CallbackFunctions cb;
    fmi2Component a, b;
    long steps, k;
    double h, t = 0.0, ya = 0.0, yb = 0.0;
    long vr_in_l;
    fmi2ValueReference vr_in, vr_out;
    if (argc != 7 && argc != 8) { fprintf(stderr, "usage: host LIBRARY GUID STEPS H VR_IN VR_OUT [time]\n"); return 2; }
    steps = strtol(argv[3], NULL, 10);
    h = strtod(argv[4], NULL);
    vr_in_l = strtol(argv[5], NULL, 10);
    vr_in = (fmi2ValueReference)vr_in_l;
    vr_out = (fmi2ValueReference)strtol(argv[6], NULL, 10);
    lib = open_library(argv[1]);
    if (!lib) { fprintf(stderr, "cannot load %s: %s\n", argv[1], load_error()); return 2; }
    {
        LOAD(fmi2InstantiateTYPE *, fmi2Instantiate)
        LOAD(fmi2FreeInstanceTYPE *, fmi2FreeInstance)
        LOAD(fmi2SetupExperimentTYPE *, fmi2SetupExperiment)
        LOAD(fmi2EnterInitializationModeTYPE *, fmi2EnterInitializationMode)
        LOAD(fmi2ExitInitializationModeTYPE *, fmi2ExitInitializationMode)
        LOAD(fmi2SetRealTYPE *, fmi2SetReal)
        LOAD(fmi2GetRealTYPE *, fmi2GetReal)
        LOAD(fmi2DoStepTYPE *, fmi2DoStep)
        LOAD(fmi2TerminateTYPE *, fmi2Terminate)
        cb.logger = logger;
        cb.allocateMemory = calloc;
        cb.freeMemory = free;
        cb.stepFinished = NULL;
        cb.componentEnvironment = NULL;
        a = fmi2Instantiate("a", fmi2CoSimulation, argv[2], "file:///tmp", &cb, fmi2False, fmi2False);
        b = fmi2Instantiate("b", fmi2CoSimulation, argv[2], "file:///tmp", &cb, fmi2False, fmi2False);
        if (!a || !b) { fprintf(stderr, "fmi2Instantiate returned NULL\n"); return 3; }
        CHECK(fmi2SetupExperiment(a, fmi2False, 0.0, 0.0, fmi2False, 0.0));
        CHECK(fmi2SetupExperiment(b, fmi2False, 0.0, 0.0, fmi2False, 0.0));
        CHECK(fmi2EnterInitializationMode(a));
        CHECK(fmi2EnterInitializationMode(b));
        CHECK(fmi2ExitInitializationMode(a));
        CHECK(fmi2ExitInitializationMode(b));
        t_start = now_us();
        for (k = 0; k < steps; k++) {
            double u = 1e-3 * sin(t);
            if (vr_in_l >= 0) {
                CHECK(fmi2SetReal(a, &vr_in, 1, &u));
                CHECK(fmi2SetReal(b, &vr_in, 1, &u));
            }
            CHECK(fmi2DoStep(a, t, h, fmi2True));
            CHECK(fmi2DoStep(b, t, h, fmi2True));
            t = (k + 1) * h;
            CHECK(fmi2GetReal(a, &vr_out, 1, &ya));
            CHECK(fmi2GetReal(b, &vr_out, 1, &yb));
            if (ya != yb) { fprintf(stderr, "instances disagree at step %ld: %.17g %.17g\n", k, ya, yb); return 4; }
            if (!(ya - ya == 0.0)) { fprintf(stderr, "non-finite output %g\n", ya); return 5; }
        }
        t_end = now_us();
        CHECK(fmi2Terminate(a));
        CHECK(fmi2Terminate(b));
        fmi2FreeInstance(a);
        fmi2FreeInstance(b);
    }
    printf("%.17g\n", ya);
    if (argc == 8)
        printf("%.4f\n", (t_end - t_start) / (2.0 * (double)steps));
    close_library(lib);
    return 0;
}
