/* Fuzzing of a native FMU's FMU-state functions from plain C. Two valid serialised states (one in initialisation mode,
 * one after steps of varying length), then ITERATIONS mutated copies of them: bits flipped, truncated, extended, a
 * range randomised, and (as a crafted state would be) bits flipped, a 4-byte field set to an edge integer, an 8-byte
 * field to an edge double or a range randomised with the checksum recomputed. Each copy goes to
 * fmi2DeSerializeFMUstate and, written over an in-memory state, to fmi2SetFMUstate. Every call must return fmi2OK,
 * fmi2Warning or fmi2Error and never crash; a changed copy whose checksum was not recomputed must be refused; an
 * accepted one is stepped and read (any status), and the instance restored from a good state must step on.
 *
 * The host knows the state block's layout (fmus/native/src/fmi2_cs.c, FmuState): the in-memory state and the
 * serialised one are the same bytes, with an FNV-1a (64 bit) checksum at offset 8 computed with those 8 bytes zero.
 *
 * usage: fuzz LIBRARY GUID VR_IN VR_OUT ITERATIONS SEED [VR=VALUE ...]   (real parameters set before initialising)
 * exit: 0 every call answered as expected (prints the counts); 2 usage or loading failure; 3 an unexpected answer
 *       (named on stderr). Compiled by tests/test_native_host.py.
 */
#include <dlfcn.h>
#include <float.h>
#include <limits.h>
#include <math.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include "fmi2Functions.h"

static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status, fmi2String category,
                   fmi2String message, ...) {
    (void)env; (void)name; (void)status; (void)category; (void)message; /* quiet: the statuses are checked */
}

#define CHECKSUM_AT 8
#define HEADER_SIZE 184

static uint64_t rng_state = 88172645463325252ull;
static uint64_t rnd(void) { /* xorshift64 */
    rng_state ^= rng_state << 13;
    rng_state ^= rng_state >> 7;
    rng_state ^= rng_state << 17;
    return rng_state;
}
static size_t below(size_t n) { return n ? (size_t)(rnd() % n) : 0; }

static void reseal(unsigned char *block, size_t n) {
    uint64_t h = 14695981039346656037ull;
    size_t i;
    memset(block + CHECKSUM_AT, 0, 8);
    for (i = 0; i < n; i++) { h ^= block[i]; h *= 1099511628211ull; }
    memcpy(block + CHECKSUM_AT, &h, 8);
}

static int valid_status(fmi2Status s) { return s == fmi2OK || s == fmi2Warning || s == fmi2Error; }

#define LOAD(name) name##TYPE *name = (name##TYPE *)dlsym(lib, #name); \
    if (!name) { fprintf(stderr, "missing %s\n", #name); return 2; }
#define EXPECT(cond, what) do { if (!(cond)) { \
    fprintf(stderr, "iteration %d (mode %d): %s\n", it, mode, what); return 3; } } while (0)

int main(int argc, char **argv) {
    void *lib;
    fmi2CallbackFunctions cb = {logger, calloc, free, NULL, NULL};
    fmi2Component a, b;
    fmi2FMUstate good[2] = {NULL, NULL}, s2 = NULL, sm = NULL;
    fmi2ValueReference vr_in, vr_out, pvr[16];
    fmi2Real pval[16], u, y, t = 0.0, h;
    unsigned char *blob[2], *buf;
    size_t n;
    int iterations, k, it = -1, mode = -1, npar = 0, accepted = 0, refused = 0;
    static const int EDGE_INTS[] = {0, 1, -1, 2, 3, 7, 8, 9, 16, 32, 64, 12345, 100000, 100001, 100000000, INT_MAX,
                                    INT_MIN};
    double edge_doubles[14];
    if (argc < 7 || argc > 7 + 16) {
        fprintf(stderr, "usage: fuzz LIBRARY GUID VR_IN VR_OUT ITERATIONS SEED [VR=VALUE ...]\n");
        return 2;
    }
    vr_in = (fmi2ValueReference)strtol(argv[3], NULL, 10);
    vr_out = (fmi2ValueReference)strtol(argv[4], NULL, 10);
    iterations = atoi(argv[5]);
    rng_state ^= (uint64_t)strtoull(argv[6], NULL, 10) * 2654435761ull;
    for (k = 7; k < argc; k++) {
        char *eq = strchr(argv[k], '=');
        if (!eq) { fprintf(stderr, "bad parameter %s\n", argv[k]); return 2; }
        pvr[npar] = (fmi2ValueReference)strtol(argv[k], NULL, 10);
        pval[npar++] = strtod(eq + 1, NULL);
    }
    edge_doubles[0] = 0.0; edge_doubles[1] = -1.0; edge_doubles[2] = 1.0; edge_doubles[3] = 1e-300;
    edge_doubles[4] = 1e300; edge_doubles[5] = strtod("nan", NULL); edge_doubles[6] = strtod("inf", NULL);
    edge_doubles[7] = -edge_doubles[6]; edge_doubles[8] = 1e-9; edge_doubles[9] = DBL_MAX;
    edge_doubles[10] = 4.9e-324; edge_doubles[11] = 0.5; edge_doubles[12] = 1e7; edge_doubles[13] = -1e-12;
    lib = dlopen(argv[1], RTLD_NOW | RTLD_LOCAL);
    if (!lib) { fprintf(stderr, "dlopen: %s\n", dlerror()); return 2; }
    {
        LOAD(fmi2Instantiate) LOAD(fmi2FreeInstance) LOAD(fmi2SetupExperiment) LOAD(fmi2EnterInitializationMode)
        LOAD(fmi2ExitInitializationMode) LOAD(fmi2SetReal) LOAD(fmi2GetReal) LOAD(fmi2DoStep) LOAD(fmi2Reset)
        LOAD(fmi2GetFMUstate) LOAD(fmi2SetFMUstate) LOAD(fmi2FreeFMUstate) LOAD(fmi2GetRealStatus)
        LOAD(fmi2SerializedFMUstateSize) LOAD(fmi2SerializeFMUstate) LOAD(fmi2DeSerializeFMUstate)
        a = fmi2Instantiate("a", fmi2CoSimulation, argv[2], "", &cb, fmi2False, fmi2False);
        b = fmi2Instantiate("b", fmi2CoSimulation, argv[2], "", &cb, fmi2False, fmi2False);
        if (!a || !b) { fprintf(stderr, "fmi2Instantiate failed\n"); return 3; }
        EXPECT(fmi2SetupExperiment(a, fmi2False, 0.0, 0.0, fmi2False, 0.0) == fmi2OK, "setup");
        EXPECT(fmi2EnterInitializationMode(a) == fmi2OK, "enter initialisation");
        EXPECT(npar == 0 || fmi2SetReal(a, pvr, (size_t)npar, pval) == fmi2OK, "parameters");
        EXPECT(fmi2GetFMUstate(a, &good[0]) == fmi2OK, "state in initialisation mode");
        EXPECT(fmi2ExitInitializationMode(a) == fmi2OK, "exit initialisation");
        for (k = 0; k < 40; k++) { /* steps of 12 lengths: the controllers' discretisation cache fills and wraps */
            h = 1e-3 * (1.0 + 0.1 * (k % 12));
            u = 1e-3 * sin(10.0 * t);
            EXPECT(fmi2SetReal(a, &vr_in, 1, &u) == fmi2OK, "input");
            EXPECT(fmi2DoStep(a, t, h, fmi2True) == fmi2OK, "good step");
            t += h;
        }
        EXPECT(fmi2GetFMUstate(a, &good[1]) == fmi2OK, "state after steps");
        EXPECT(fmi2SerializedFMUstateSize(a, good[1], &n) == fmi2OK, "size");
        blob[0] = (unsigned char *)malloc(n);
        blob[1] = (unsigned char *)malloc(n);
        buf = (unsigned char *)malloc(n + 64);
        EXPECT(fmi2SerializeFMUstate(a, good[0], (fmi2Byte *)blob[0], n) == fmi2OK, "serialise 0");
        EXPECT(fmi2SerializeFMUstate(a, good[1], (fmi2Byte *)blob[1], n) == fmi2OK, "serialise 1");
        EXPECT(fmi2DeSerializeFMUstate(b, (const fmi2Byte *)blob[1], n, &s2) == fmi2OK, "good state refused");
        EXPECT(fmi2SetFMUstate(b, s2) == fmi2OK, "good state not set");
        EXPECT(fmi2GetFMUstate(b, &sm) == fmi2OK, "in-memory state");
        for (it = 0; it < iterations; it++) {
            int which = (int)below(2), resealed, changed;
            fmi2Status st;
            size_t len = n, at, m, i;
            mode = (int)below(8);
            memcpy(buf, blob[which], n);
            switch (mode) {
            case 0: /* bits flipped anywhere */
                for (i = 1 + below(4); i > 0; i--) buf[below(n)] ^= (unsigned char)(1u << below(8));
                break;
            case 1: len = below(n); break;                                    /* truncated */
            case 2: len = n + 1 + below(63); for (i = n; i < len; i++) buf[i] = (unsigned char)rnd(); break;
            case 3: /* a range randomised */
                at = below(n); m = 1 + below(32); if (at + m > n) m = n - at;
                for (i = 0; i < m; i++) buf[at + i] = (unsigned char)rnd();
                break;
            case 4: /* crafted: bits flipped past the checksum */
                for (i = 1 + below(4); i > 0; i--) buf[16 + below(n - 16)] ^= (unsigned char)(1u << below(8));
                break;
            case 5: /* crafted: an aligned 4-byte field set to an edge integer (header or model data) */
                at = 16 + 4 * below((n - 16) / 4);
                memcpy(buf + at, &EDGE_INTS[below(sizeof EDGE_INTS / sizeof EDGE_INTS[0])], 4);
                break;
            case 6: /* crafted: an aligned 8-byte field set to an edge double */
                at = 16 + 8 * below((n - 16) / 8);
                memcpy(buf + at, &edge_doubles[below(sizeof edge_doubles / sizeof edge_doubles[0])], 8);
                break;
            default: /* crafted: a range of the model data randomised */
                at = HEADER_SIZE + below(n - HEADER_SIZE); m = 1 + below(16); if (at + m > n) m = n - at;
                for (i = 0; i < m; i++) buf[at + i] = (unsigned char)rnd();
                break;
            }
            resealed = mode >= 4;
            if (resealed) reseal(buf, n);
            changed = len != n || memcmp(buf, blob[which], n) != 0;
            /* serialised: into a fresh state, or over an existing one (which must stay intact when refused) */
            if (below(2)) {
                fmi2FMUstate fresh = NULL;
                st = fmi2DeSerializeFMUstate(b, (const fmi2Byte *)buf, len, &fresh);
                EXPECT(valid_status(st), "fmi2DeSerializeFMUstate: invalid status");
                EXPECT(st == fmi2Error || !changed || resealed, "a corrupted state was accepted (deserialise)");
                EXPECT(st == fmi2OK || fresh == NULL, "a refused deserialisation returned a state");
                if (fresh) {
                    EXPECT(fmi2SetFMUstate(b, fresh) == fmi2OK, "a deserialised state was not set");
                    EXPECT(fmi2FreeFMUstate(b, &fresh) == fmi2OK, "free");
                }
            } else {
                st = fmi2DeSerializeFMUstate(b, (const fmi2Byte *)buf, len, &s2);
                EXPECT(valid_status(st), "fmi2DeSerializeFMUstate: invalid status");
                EXPECT(st == fmi2Error || !changed || resealed, "a corrupted state was accepted (deserialise)");
                if (st == fmi2OK) EXPECT(fmi2SetFMUstate(b, s2) == fmi2OK, "a deserialised state was not set");
                else EXPECT(fmi2SetFMUstate(b, s2) == fmi2OK, "a refused deserialisation damaged the state it "
                                                               "would have overwritten");
            }
            if (st == fmi2OK) accepted++; else refused++;
            /* in memory: the same bytes over an in-memory state */
            if (len == n) {
                fmi2Status s3;
                memcpy(sm, buf, n);
                s3 = fmi2SetFMUstate(b, sm);
                EXPECT(valid_status(s3), "fmi2SetFMUstate: invalid status");
                EXPECT(s3 == fmi2Error || !changed || resealed, "a corrupted state was accepted (set)");
                EXPECT(s3 == st, "fmi2SetFMUstate and fmi2DeSerializeFMUstate disagree");
            }
            /* whatever b now holds: step and read (any status, no crash) */
            {
                fmi2Real tb = 0.0;
                if (fmi2GetRealStatus(b, fmi2LastSuccessfulTime, &tb) != fmi2OK) tb = 0.0;
                for (k = 0; k < 3; k++) {
                    EXPECT(valid_status(fmi2DoStep(b, tb, 1e-5, fmi2True)), "fmi2DoStep: invalid status");
                    EXPECT(valid_status(fmi2GetReal(b, &vr_out, 1, &y)), "fmi2GetReal: invalid status");
                    tb += 1e-5;
                }
            }
            if (below(8) == 0) EXPECT(fmi2Reset(b) == fmi2OK, "reset");
            /* back to a good state: it runs on */
            memcpy(sm, blob[1], n);
            EXPECT(fmi2SetFMUstate(b, sm) == fmi2OK, "the good state was refused");
            if (it % 64 == 0) {
                EXPECT(fmi2DoStep(b, t, 1e-3, fmi2True) == fmi2OK, "the restored instance does not step");
                EXPECT(fmi2SetFMUstate(b, good[1]) == fmi2OK, "the good in-memory state was refused");
            }
        }
        it = -1; mode = -1;
        EXPECT(fmi2SetFMUstate(b, good[1]) == fmi2OK, "the good state was refused at the end");
        EXPECT(fmi2DoStep(b, t, 1e-3, fmi2True) == fmi2OK, "the restored instance does not step at the end");
        fmi2FreeFMUstate(a, &good[0]);
        fmi2FreeFMUstate(a, &good[1]);
        fmi2FreeFMUstate(b, &s2);
        fmi2FreeFMUstate(b, &sm);
        free(blob[0]);
        free(blob[1]);
        free(buf);
        fmi2FreeInstance(a);
        fmi2FreeInstance(b);
    }
    dlclose(lib);
    printf("accepted %d refused %d\n", accepted, refused);
    return 0;
}
