/* Error and state paths of a native FMU from plain C, for valgrind: a wrong GUID, calls out of order, a NaN and an
 * infinite input, h <= 0 or NaN, a communication point that does not continue, get/set/serialise/deserialise FMU
 * state across two instances (checked bit-identical), reset, and a corrupt serialised state. Also run on a build of
 * the sources with -ffast-math, whose non-finite values must be refused all the same.
 *
 * usage: stress LIBRARY GUID VR_IN VR_OUT
 * exit: 0 every call answered as expected; 2 loading failure; 3 a call answered unexpectedly (named on stderr).
 * Compiled by tests/test_native_host.py.
 */
#include <dlfcn.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include "fmi2Functions.h"

static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status, fmi2String category,
                   fmi2String message, ...) {
    (void)env; (void)name; (void)status; (void)category; (void)message; /* quiet: the statuses are checked */
}

#define LOAD(name) name##TYPE *name = (name##TYPE *)dlsym(lib, #name); \
    if (!name) { fprintf(stderr, "missing %s\n", #name); return 2; }
#define EXPECT(call, want) do { if ((call) != (want)) { \
    fprintf(stderr, "line %d: %s did not return %s\n", __LINE__, #call, #want); return 3; } } while (0)

int main(int argc, char **argv) {
    void *lib;
    fmi2CallbackFunctions cb = {logger, calloc, free, NULL, NULL};
    fmi2Component a, b;
    fmi2FMUstate s = NULL, s2 = NULL;
    fmi2ValueReference vr_in, vr_out;
    fmi2Real nan_value, inf_value, u = 1e-3, ya, yb, t = 0.0;
    fmi2Byte *blob;
    size_t size;
    int k;
    if (argc != 5) { fprintf(stderr, "usage: stress LIBRARY GUID VR_IN VR_OUT\n"); return 2; }
    vr_in = (fmi2ValueReference)strtol(argv[3], NULL, 10);
    vr_out = (fmi2ValueReference)strtol(argv[4], NULL, 10);
    nan_value = strtod("nan", NULL);
    inf_value = strtod("inf", NULL);
    lib = dlopen(argv[1], RTLD_NOW | RTLD_LOCAL);
    if (!lib) { fprintf(stderr, "dlopen: %s\n", dlerror()); return 2; }
    {
        LOAD(fmi2Instantiate) LOAD(fmi2FreeInstance) LOAD(fmi2SetupExperiment) LOAD(fmi2EnterInitializationMode)
        LOAD(fmi2ExitInitializationMode) LOAD(fmi2SetReal) LOAD(fmi2GetReal) LOAD(fmi2DoStep) LOAD(fmi2Reset)
        LOAD(fmi2Terminate) LOAD(fmi2GetFMUstate) LOAD(fmi2SetFMUstate) LOAD(fmi2FreeFMUstate)
        LOAD(fmi2SerializedFMUstateSize) LOAD(fmi2SerializeFMUstate) LOAD(fmi2DeSerializeFMUstate)
        if (fmi2Instantiate("x", fmi2CoSimulation, "{not-the-guid}", "", &cb, fmi2False, fmi2True) != NULL) return 3;
        {   /* Model Exchange is provided: an ME instance refuses Co-Simulation's fmi2DoStep */
            fmi2Component me = fmi2Instantiate("x", fmi2ModelExchange, argv[2], "", &cb, fmi2False, fmi2True);
            if (!me) return 3;
            EXPECT(fmi2SetupExperiment(me, fmi2False, 0.0, 0.0, fmi2False, 0.0), fmi2OK);
            EXPECT(fmi2EnterInitializationMode(me), fmi2OK);
            EXPECT(fmi2ExitInitializationMode(me), fmi2OK);
            EXPECT(fmi2DoStep(me, 0.0, 1e-3, fmi2True), fmi2Error);    /* not allowed in event mode */
            fmi2FreeInstance(me);
        }
        a = fmi2Instantiate("a", fmi2CoSimulation, argv[2], "", &cb, fmi2False, fmi2True);
        b = fmi2Instantiate("b", fmi2CoSimulation, argv[2], "", &cb, fmi2False, fmi2True);
        if (!a || !b) return 3;
        EXPECT(fmi2GetReal(a, &vr_out, 1, &ya), fmi2Error);          /* not initialised */
        EXPECT(fmi2DoStep(a, 0.0, 1e-3, fmi2True), fmi2Error);
        EXPECT(fmi2SetupExperiment(a, fmi2False, 0.0, 0.0, fmi2False, 0.0), fmi2OK);
        EXPECT(fmi2EnterInitializationMode(a), fmi2OK);
        EXPECT(fmi2ExitInitializationMode(a), fmi2OK);
        EXPECT(fmi2DoStep(a, 0.0, 0.0, fmi2True), fmi2Error);         /* h <= 0: error state ... */
        EXPECT(fmi2DoStep(a, 0.0, 1e-3, fmi2True), fmi2Error);        /* ... until reset */
        EXPECT(fmi2Reset(a), fmi2OK);
        EXPECT(fmi2EnterInitializationMode(a), fmi2OK);
        EXPECT(fmi2ExitInitializationMode(a), fmi2OK);
        EXPECT(fmi2DoStep(a, 0.0, nan_value, fmi2True), fmi2Error);   /* h = NaN */
        EXPECT(fmi2Reset(a), fmi2OK);
        EXPECT(fmi2EnterInitializationMode(a), fmi2OK);
        EXPECT(fmi2SetReal(a, &vr_in, 1, &inf_value), fmi2Error);     /* an infinite input */
        EXPECT(fmi2Reset(a), fmi2OK);
        EXPECT(fmi2EnterInitializationMode(a), fmi2OK);
        EXPECT(fmi2ExitInitializationMode(a), fmi2OK);
        EXPECT(fmi2EnterInitializationMode(b), fmi2OK);
        EXPECT(fmi2ExitInitializationMode(b), fmi2OK);
        for (k = 0; k < 50; k++) {
            u = 1e-3 * sin(t);
            EXPECT(fmi2SetReal(a, &vr_in, 1, &u), fmi2OK);
            EXPECT(fmi2DoStep(a, t, 1e-3, fmi2True), fmi2OK);
            t = (k + 1) * 1e-3;
        }
        EXPECT(fmi2GetFMUstate(a, &s), fmi2OK);
        EXPECT(fmi2GetFMUstate(a, &s), fmi2OK);                        /* overwrite in place */
        EXPECT(fmi2SerializedFMUstateSize(a, s, &size), fmi2OK);
        blob = (fmi2Byte *)malloc(size);
        EXPECT(fmi2SerializeFMUstate(a, s, blob, size), fmi2OK);
        EXPECT(fmi2SerializeFMUstate(a, s, blob, size - 1), fmi2Error); /* buffer too small */
        EXPECT(fmi2DeSerializeFMUstate(b, blob, size - 1, &s2), fmi2Error);
        blob[0] ^= 0x55;
        EXPECT(fmi2DeSerializeFMUstate(b, blob, size, &s2), fmi2Error); /* corrupt header */
        blob[0] ^= 0x55;
        EXPECT(fmi2DeSerializeFMUstate(b, blob, size, &s2), fmi2OK);
        EXPECT(fmi2SetFMUstate(b, s2), fmi2OK);
        for (k = 0; k < 50; k++) {                                     /* both continue identically */
            u = 1e-3 * sin(t);
            EXPECT(fmi2SetReal(a, &vr_in, 1, &u), fmi2OK);
            EXPECT(fmi2SetReal(b, &vr_in, 1, &u), fmi2OK);
            EXPECT(fmi2DoStep(a, t, 1e-3, fmi2True), fmi2OK);
            EXPECT(fmi2DoStep(b, t, 1e-3, fmi2True), fmi2OK);
            t = (k + 51) * 1e-3;
            EXPECT(fmi2GetReal(a, &vr_out, 1, &ya), fmi2OK);
            EXPECT(fmi2GetReal(b, &vr_out, 1, &yb), fmi2OK);
            if (memcmp(&ya, &yb, sizeof ya) != 0) { fprintf(stderr, "restored state differs\n"); return 3; }
        }
        EXPECT(fmi2DoStep(a, t + 1.0, 1e-3, fmi2True), fmi2Error);    /* does not continue */
        EXPECT(fmi2SetReal(b, &vr_in, 1, &nan_value), fmi2Error);     /* NaN input */
        EXPECT(fmi2SetFMUstate(b, s), fmi2OK);                          /* back from the error state */
        EXPECT(fmi2DoStep(b, 0.05, 1e-3, fmi2True), fmi2OK);
        EXPECT(fmi2Terminate(a), fmi2OK);                              /* also after an error */
        EXPECT(fmi2Terminate(b), fmi2OK);
        EXPECT(fmi2FreeFMUstate(a, &s), fmi2OK);
        EXPECT(fmi2FreeFMUstate(b, &s2), fmi2OK);
        free(blob);
        fmi2FreeInstance(a);
        fmi2FreeInstance(b);
        fmi2FreeInstance(NULL);
    }
    dlclose(lib);
    return 0;
}
