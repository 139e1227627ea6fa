/* Helpers shared by the models and the FMI layer (see upfc_util.h). */
#include <math.h>
#include <stdio.h>
#include <string.h>
#include "upfc_util.h"

/* The finiteness test reads a double's bits: binary64 is assumed (and checked here at compile time). */
typedef char upfc_double_is_binary64[sizeof(double) == sizeof(uint64_t) ? 1 : -1];

UPFC_INTERNAL void upfc_vlog(const ModelLogger *lg, ModelStatus status, const char *category, const char *fmt,
                             va_list ap) {
    char buf[1024];
    if (!lg || !lg->fn) return;
    vsnprintf(buf, sizeof buf, fmt, ap);
    lg->fn(lg->env, status, category, buf);
}

UPFC_INTERNAL void upfc_log(const ModelLogger *lg, ModelStatus status, const char *category, const char *fmt, ...) {
    va_list ap;
    va_start(ap, fmt);
    upfc_vlog(lg, status, category, fmt, ap);
    va_end(ap);
}

UPFC_INTERNAL ModelStatus upfc_error(const ModelLogger *lg, const char *fmt, ...) {
    va_list ap;
    va_start(ap, fmt);
    upfc_vlog(lg, MODEL_ERROR, "logStatusError", fmt, ap);
    va_end(ap);
    return MODEL_ERROR;
}

UPFC_INTERNAL int upfc_isfinite(double x) {
    /* NaN and +-inf are the values whose exponent bits are all ones; integer arithmetic on the bits is untouched by
     * fast-math options (and needs no C99 isfinite macro, which old MSVC lacks) */
    const uint64_t exponent = UINT64_C(0x7FF0000000000000);
    uint64_t bits;
    memcpy(&bits, &x, sizeof bits);
    return (bits & exponent) != exponent;
}

UPFC_INTERNAL uint64_t upfc_fnv1a(const void *data, size_t n, uint64_t h) {
    const unsigned char *p = (const unsigned char *)data;
    size_t i;
    for (i = 0; i < n; i++) {
        h ^= p[i];
        h *= UINT64_C(1099511628211);
    }
    return h;
}

UPFC_INTERNAL int upfc_lu_solve(double *a, double *b, int n, int nrhs) {
    int i, j, k, c;
    for (k = 0; k < n; k++) {
        int p = k;
        double best = fabs(a[k * n + k]);
        for (i = k + 1; i < n; i++) {
            if (fabs(a[i * n + k]) > best) { best = fabs(a[i * n + k]); p = i; }
        }
        if (!(best > 0.0)) return 0;
        if (p != k) {
            for (j = 0; j < n; j++) { double t = a[k * n + j]; a[k * n + j] = a[p * n + j]; a[p * n + j] = t; }
            for (c = 0; c < nrhs; c++) { double t = b[k * nrhs + c]; b[k * nrhs + c] = b[p * nrhs + c]; b[p * nrhs + c] = t; }
        }
        for (i = k + 1; i < n; i++) {
            double f = a[i * n + k] / a[k * n + k];
            if (f == 0.0) continue;
            for (j = k + 1; j < n; j++) a[i * n + j] -= f * a[k * n + j];
            for (c = 0; c < nrhs; c++) b[i * nrhs + c] -= f * b[k * nrhs + c];
        }
    }
    for (k = n - 1; k >= 0; k--) {
        for (c = 0; c < nrhs; c++) {
            double s = b[k * nrhs + c];
            for (j = k + 1; j < n; j++) s -= a[k * n + j] * b[j * nrhs + c];
            b[k * nrhs + c] = s / a[k * n + k];
        }
    }
    return 1;
}
