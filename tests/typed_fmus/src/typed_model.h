/* The typed test model shared by the FMI 2.0 and FMI 3.0 wrappers (typed2.c, typed3.c): one variable of every
 * type as parameter, input and output, plus a time at which it asks to terminate and one at which it fails.
 *
 * Whenever read (outputs follow the inputs with direct feed-through; k steps done, t the time reached):
 *   y_real   = p_real * t + u_real
 *   y_int    = p_int * k + u_int
 *   y_bool   = (k odd) != (p_bool != u_bool)
 *   y_enum   = 1 + (p_enum + u_enum + k) % 3          (items 1 red, 2 green, 3 blue)
 *   y_string = p_string "/" k "/" u_string             (at most TYPED_STRLEN - 1 characters)
 * A step that ends after terminate_time asks to terminate; one that ends after error_time fails.
 * Portable C99, no globals: every value lives in the instance. */
#ifndef TYPED_MODEL_H
#define TYPED_MODEL_H

#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#define TYPED_STRLEN 256

enum { VR_P_REAL = 1, VR_P_INT, VR_P_BOOL, VR_P_STRING, VR_P_ENUM, VR_TERMINATE_TIME, VR_ERROR_TIME,
       VR_U_REAL = 11, VR_U_INT, VR_U_BOOL, VR_U_STRING, VR_U_ENUM,
       VR_Y_REAL = 21, VR_Y_INT, VR_Y_BOOL, VR_Y_STRING, VR_Y_ENUM, VR_Y_F32, VR_U_F32 };

typedef struct {
    double p_real, u_real, y_real, terminate_time, error_time, time;
    float u_f32, y_f32;
    int p_int, u_int, y_int, p_bool, u_bool, y_bool;
    long long p_enum, u_enum, y_enum, k;
    char p_string[TYPED_STRLEN], u_string[TYPED_STRLEN], y_string[TYPED_STRLEN];
    int terminated;
    char name[64];
} TypedModel;

static void typed_defaults(TypedModel *m) {
    memset(m, 0, sizeof *m);
    m->p_real = 1.5; m->p_int = 3; m->p_enum = 1; m->u_enum = 1;
    m->terminate_time = 1e300; m->error_time = 1e300;
    strcpy(m->p_string, "hello");
}

static void typed_copy(char *dst, const char *src) {
    size_t n = src ? strlen(src) : 0;
    if (n > TYPED_STRLEN - 1) n = TYPED_STRLEN - 1;
    if (n) memcpy(dst, src, n);
    dst[n] = '\0';
}

static void typed_outputs(TypedModel *m) {
    m->y_real = m->p_real * m->time + m->u_real;
    m->y_int = (int)(m->p_int * m->k) + m->u_int;
    m->y_bool = ((m->k % 2) == 1) != ((m->p_bool != 0) != (m->u_bool != 0));
    m->y_enum = 1 + (m->p_enum + m->u_enum + m->k) % 3;
    m->y_f32 = 2.0f * m->u_f32;
    snprintf(m->y_string, TYPED_STRLEN, "%s/%lld/%s", m->p_string, m->k, m->u_string);
}

/* 0: stepped; 1: asks to terminate at the step's end (step taken); -1: refuses the step (error_time passed) */
static int typed_step(TypedModel *m, double t, double h) {
    double end = t + h, eps = 1e-9 * h;
    if (end > m->error_time + eps) return -1;
    m->time = end;
    m->k += 1;
    typed_outputs(m);
    return end >= m->terminate_time - eps ? 1 : 0;
}

/* FMU state (rollback): a copy of the whole model; *state is reused when it holds one already */
static int typed_get_state(const TypedModel *m, void **state) {
    if (!*state) *state = malloc(sizeof(TypedModel));
    if (!*state) return -1;
    memcpy(*state, m, sizeof *m);
    return 0;
}

static int typed_set_state(TypedModel *m, const void *state) {
    if (!state) return -1;
    memcpy(m, state, sizeof *m);
    return 0;
}

#endif
