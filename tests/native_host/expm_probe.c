/* Test probe: exports the native FMUs' matrix exponential (fmus/native/src/expm.c) as upfc_probe_expm, so a test
 * can compare it with an independent high-precision reference. Compiled by tests/test_native_expm.py. */
#define EXPM_N 32
#define UPFC_INTERNAL /* external linkage: the probe exports and calls them */
#include "upfc_util.c"
#include "expm.c"

#if defined(_WIN32)
#define PROBE_EXPORT __declspec(dllexport)
#else
#define PROBE_EXPORT __attribute__((visibility("default")))
#endif

PROBE_EXPORT int upfc_probe_expm(const double *a, int n, double *out) { return upfc_expm(a, n, out); }
