/* Small helpers shared by the models and the FMI layer: formatted logging, a finiteness test, a checksum, a dense LU
 * solve. */
#ifndef UPFC_UTIL_H
#define UPFC_UTIL_H

#include <stdarg.h>
#include <stdint.h>
#include "upfc_model.h"

#define UPFC_PI 3.141592653589793

UPFC_INTERNAL void upfc_log(const ModelLogger *lg, ModelStatus status, const char *category, const char *fmt, ...);
UPFC_INTERNAL void upfc_vlog(const ModelLogger *lg, ModelStatus status, const char *category, const char *fmt,
                             va_list ap);
UPFC_INTERNAL ModelStatus upfc_error(const ModelLogger *lg, const char *fmt, ...);
/* 1 unless x is NaN or +-inf: a test of the IEEE 754 bits, so that -ffast-math, -ffinite-math-only or /fp:fast
 * (under which x - x == 0.0 and x == x fold to true) cannot remove it. */
UPFC_INTERNAL int upfc_isfinite(double x);
/* FNV-1a (64 bit) of n bytes, continuing from h (start with UPFC_FNV_BASIS). */
#define UPFC_FNV_BASIS UINT64_C(14695981039346656037)
UPFC_INTERNAL uint64_t upfc_fnv1a(const void *data, size_t n, uint64_t h);
/* Solve a x = b in place for an n x n row-major matrix (partial pivoting); 0 when a is singular. */
UPFC_INTERNAL int upfc_lu_solve(double *a, double *b, int n, int nrhs);

#endif
