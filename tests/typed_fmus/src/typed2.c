/* FMI 2.0 co-simulation wrapper of typed_model.h. The FMI functions this model does not need come from the
 * stubs the builder generates from FMPy's fmi2FunctionTypes.h (each returns fmi2Error). */
#include "fmi2Functions.h"
#include "typed_model.h"

typedef struct {
    TypedModel m;
    fmi2CallbackFunctions cb;
} Instance;

static void say(Instance *x, fmi2Status status, const char *message) {
    if (x->cb.logger) x->cb.logger(x->cb.componentEnvironment, x->m.name, status, "logAll", message);
}

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }
fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean on, size_t n, const fmi2String cats[]) {
    (void)c; (void)on; (void)n; (void)cats; return fmi2OK;
}

fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid, fmi2String resources,
                              const fmi2CallbackFunctions *cb, fmi2Boolean visible, fmi2Boolean logging) {
    Instance *x;
    (void)guid; (void)resources; (void)visible; (void)logging;
    if (type != fmi2CoSimulation) return NULL;
    x = (Instance *)calloc(1, sizeof *x);
    if (!x) return NULL;
    typed_defaults(&x->m);
    typed_copy(x->m.name, name);
    if (cb) x->cb = *cb;
    return x;
}

void fmi2FreeInstance(fmi2Component c) { free(c); }

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean tolDefined, fmi2Real tol, fmi2Real start,
                               fmi2Boolean stopDefined, fmi2Real stop) {
    (void)tolDefined; (void)tol; (void)stopDefined; (void)stop;
    ((Instance *)c)->m.time = start;
    return fmi2OK;
}
fmi2Status fmi2EnterInitializationMode(fmi2Component c) { (void)c; return fmi2OK; }
fmi2Status fmi2ExitInitializationMode(fmi2Component c) { typed_outputs(&((Instance *)c)->m); return fmi2OK; }
fmi2Status fmi2Terminate(fmi2Component c) { (void)c; return fmi2OK; }
fmi2Status fmi2Reset(fmi2Component c) {
    Instance *x = (Instance *)c;
    char name[64];
    memcpy(name, x->m.name, sizeof name);
    typed_defaults(&x->m);
    memcpy(x->m.name, name, sizeof name);
    return fmi2OK;
}

static double *real_ref(TypedModel *m, fmi2ValueReference vr) {
    switch (vr) {
    case VR_P_REAL: return &m->p_real; case VR_U_REAL: return &m->u_real; case VR_Y_REAL: return &m->y_real;
    case VR_TERMINATE_TIME: return &m->terminate_time; case VR_ERROR_TIME: return &m->error_time;
    default: return NULL;
    }
}
static int *int_ref(TypedModel *m, fmi2ValueReference vr) {
    switch (vr) {
    case VR_P_INT: return &m->p_int; case VR_U_INT: return &m->u_int; case VR_Y_INT: return &m->y_int;
    case VR_P_BOOL: return &m->p_bool; case VR_U_BOOL: return &m->u_bool; case VR_Y_BOOL: return &m->y_bool;
    default: return NULL;
    }
}
static long long *enum_ref(TypedModel *m, fmi2ValueReference vr) {
    switch (vr) {
    case VR_P_ENUM: return &m->p_enum; case VR_U_ENUM: return &m->u_enum; case VR_Y_ENUM: return &m->y_enum;
    default: return NULL;
    }
}
static char *string_ref(TypedModel *m, fmi2ValueReference vr) {
    switch (vr) {
    case VR_P_STRING: return m->p_string; case VR_U_STRING: return m->u_string; case VR_Y_STRING: return m->y_string;
    default: return NULL;
    }
}

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Real v[]) {
    size_t i;
    typed_outputs(&((Instance *)c)->m);  /* outputs follow the inputs set since */
    for (i = 0; i < n; i++) {
        double *p = real_ref(&((Instance *)c)->m, vr[i]);
        if (!p) return fmi2Error;
        v[i] = *p;
    }
    return fmi2OK;
}
fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Real v[]) {
    size_t i;
    for (i = 0; i < n; i++) {
        double *p = real_ref(&((Instance *)c)->m, vr[i]);
        if (!p) return fmi2Error;
        *p = v[i];
    }
    return fmi2OK;
}
/* Integer covers the Integer, Boolean (fmi2Boolean is an int) and Enumeration variables */
fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Integer v[]) {
    size_t i;
    typed_outputs(&((Instance *)c)->m);  /* outputs follow the inputs set since */
    for (i = 0; i < n; i++) {
        TypedModel *m = &((Instance *)c)->m;
        int *p = int_ref(m, vr[i]);
        long long *e = enum_ref(m, vr[i]);
        if (p) v[i] = *p; else if (e) v[i] = (int)*e; else return fmi2Error;
    }
    return fmi2OK;
}
fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer v[]) {
    size_t i;
    for (i = 0; i < n; i++) {
        TypedModel *m = &((Instance *)c)->m;
        int *p = int_ref(m, vr[i]);
        long long *e = enum_ref(m, vr[i]);
        if (p) *p = v[i]; else if (e) *e = v[i]; else return fmi2Error;
    }
    return fmi2OK;
}
fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Boolean v[]) {
    return fmi2GetInteger(c, vr, n, v);
}
fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Boolean v[]) {
    size_t i;
    for (i = 0; i < n; i++) {
        int *p = int_ref(&((Instance *)c)->m, vr[i]);
        if (!p) return fmi2Error;
        *p = v[i] != 0;
    }
    return fmi2OK;
}
fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2String v[]) {
    size_t i;
    typed_outputs(&((Instance *)c)->m);  /* outputs follow the inputs set since */
    for (i = 0; i < n; i++) {
        char *p = string_ref(&((Instance *)c)->m, vr[i]);
        if (!p) return fmi2Error;
        v[i] = p;
    }
    return fmi2OK;
}
fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2String v[]) {
    size_t i;
    for (i = 0; i < n; i++) {
        char *p = string_ref(&((Instance *)c)->m, vr[i]);
        if (!p) return fmi2Error;
        typed_copy(p, v[i]);
    }
    return fmi2OK;
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean noSetPrior) {
    Instance *x = (Instance *)c;
    int r;
    (void)noSetPrior;
    if (x->m.terminated) {
        say(x, fmi2Discard, "terminate_time reached: asking to terminate");
        return fmi2Discard;
    }
    r = typed_step(&x->m, t, h);
    if (r < 0) {
        say(x, fmi2Error, "error_time reached: failing on purpose");
        return fmi2Error;
    }
    if (r > 0) x->m.terminated = 1;  /* the next step is refused with fmi2Terminated true */
    return fmi2OK;
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value) {
    if (s != fmi2Terminated) return fmi2Discard;
    *value = ((Instance *)c)->m.terminated;
    return fmi2OK;
}

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *state) {
    return typed_get_state(&((Instance *)c)->m, state) ? fmi2Error : fmi2OK;
}
fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate state) {
    return typed_set_state(&((Instance *)c)->m, state) ? fmi2Error : fmi2OK;
}
fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *state) {
    (void)c;
    free(*state);
    *state = NULL;
    return fmi2OK;
}
