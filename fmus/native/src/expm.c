/* Matrix exponential by scaling and squaring with the degree-13 Pade approximant (Higham 2005, "The scaling and
 * squaring method for the matrix exponential revisited"): the backward error is at most the unit roundoff for a
 * 1-norm up to theta13 = 5.37 after scaling by 2^-s. Dense, row-major, n <= EXPM_N (set by the including model). */
#include <math.h>
#include <string.h>
#include "upfc_util.h"

#ifndef EXPM_N
#error EXPM_N (largest matrix dimension) must be defined before expm.c is included
#endif

static void mat_mul(const double *a, const double *b, double *c, int n) {
    int i, j, k;
    for (i = 0; i < n; i++) {
        for (j = 0; j < n; j++) {
            double s = 0.0;
            for (k = 0; k < n; k++) s += a[i * n + k] * b[k * n + j];
            c[i * n + j] = s;
        }
    }
}

/* out = exp(a) for an n x n matrix; 0 when the Pade denominator is singular (never for finite input). */
UPFC_INTERNAL int upfc_expm(const double *a_in, int n, double *out) {
    static const double b[14] = {64764752532480000.0, 32382376266240000.0, 7771770303897600.0,
                                 1187353796428800.0, 129060195264000.0, 10559470521600.0, 670442572800.0,
                                 33522128640.0, 1323241920.0, 40840800.0, 960960.0, 16380.0, 182.0, 1.0};
    const double theta13 = 5.371920351148152;
    double a[EXPM_N * EXPM_N], a2[EXPM_N * EXPM_N], a4[EXPM_N * EXPM_N], a6[EXPM_N * EXPM_N];
    double t[EXPM_N * EXPM_N], u[EXPM_N * EXPM_N], v[EXPM_N * EXPM_N], p[EXPM_N * EXPM_N], q[EXPM_N * EXPM_N];
    double norm = 0.0, scale = 1.0;
    int i, j, s = 0, nn = n * n;
    if (n <= 0 || n > EXPM_N) return 0;
    for (j = 0; j < n; j++) {
        double col = 0.0;
        for (i = 0; i < n; i++) col += fabs(a_in[i * n + j]);
        if (col > norm) norm = col;
    }
    if (!upfc_isfinite(norm)) return 0;
    if (norm > theta13) {
        s = (int)ceil(log(norm / theta13) / log(2.0));
        if (s < 0) s = 0;
        scale = ldexp(1.0, -s);
    }
    for (i = 0; i < nn; i++) a[i] = a_in[i] * scale;
    mat_mul(a, a, a2, n);
    mat_mul(a2, a2, a4, n);
    mat_mul(a2, a4, a6, n);
    /* u = a (a6 (b13 a6 + b11 a4 + b9 a2) + b7 a6 + b5 a4 + b3 a2 + b1 I) */
    for (i = 0; i < nn; i++) t[i] = b[13] * a6[i] + b[11] * a4[i] + b[9] * a2[i];
    mat_mul(a6, t, p, n);
    for (i = 0; i < nn; i++) p[i] += b[7] * a6[i] + b[5] * a4[i] + b[3] * a2[i];
    for (i = 0; i < n; i++) p[i * n + i] += b[1];
    mat_mul(a, p, u, n);
    /* v = a6 (b12 a6 + b10 a4 + b8 a2) + b6 a6 + b4 a4 + b2 a2 + b0 I */
    for (i = 0; i < nn; i++) t[i] = b[12] * a6[i] + b[10] * a4[i] + b[8] * a2[i];
    mat_mul(a6, t, v, n);
    for (i = 0; i < nn; i++) v[i] += b[6] * a6[i] + b[4] * a4[i] + b[2] * a2[i];
    for (i = 0; i < n; i++) v[i * n + i] += b[0];
    /* (v - u) r = (v + u) */
    for (i = 0; i < nn; i++) { p[i] = v[i] - u[i]; q[i] = v[i] + u[i]; }
    if (!upfc_lu_solve(p, q, n, n)) return 0;
    for (; s > 0; s--) {
        mat_mul(q, q, t, n);
        memcpy(q, t, sizeof(double) * (size_t)nn);
    }
    memcpy(out, q, sizeof(double) * (size_t)nn);
    return 1;
}
