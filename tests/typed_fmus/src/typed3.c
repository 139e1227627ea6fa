/* FMI 3.0 co-simulation wrapper of typed_model.h (Float64, Float32, Int32, Boolean, String, Enumeration as
 * Int64). The FMI functions this model does not need come from the stubs the builder generates from FMPy's
 * fmi3FunctionTypes.h (each returns fmi3Error). */
#include "fmi3Functions.h"
#include "typed_model.h"

typedef struct {
    TypedModel m;
    fmi3InstanceEnvironment env;
    fmi3LogMessageCallback log;
} Instance;

static void say(Instance *x, fmi3Status status, const char *message) {
    if (x->log) x->log(x->env, status, "logAll", message);
}

const char *fmi3GetVersion(void) { return fmi3Version; }
fmi3Status fmi3SetDebugLogging(fmi3Instance c, fmi3Boolean on, size_t n, const fmi3String cats[]) {
    (void)c; (void)on; (void)n; (void)cats; return fmi3OK;
}

fmi3Instance fmi3InstantiateCoSimulation(fmi3String name, fmi3String token, fmi3String resources,
                                         fmi3Boolean visible, fmi3Boolean logging, fmi3Boolean eventMode,
                                         fmi3Boolean earlyReturn, const fmi3ValueReference required[],
                                         size_t nRequired, fmi3InstanceEnvironment env,
                                         fmi3LogMessageCallback log, fmi3IntermediateUpdateCallback update) {
    Instance *x;
    (void)token; (void)resources; (void)visible; (void)logging; (void)eventMode; (void)earlyReturn;
    (void)required; (void)nRequired; (void)update;
    x = (Instance *)calloc(1, sizeof *x);
    if (!x) return NULL;
    typed_defaults(&x->m);
    typed_copy(x->m.name, name);
    x->env = env;
    x->log = log;
    return x;
}

void fmi3FreeInstance(fmi3Instance c) { free(c); }

fmi3Status fmi3EnterInitializationMode(fmi3Instance c, fmi3Boolean tolDefined, fmi3Float64 tol, fmi3Float64 start,
                                       fmi3Boolean stopDefined, fmi3Float64 stop) {
    (void)tolDefined; (void)tol; (void)stopDefined; (void)stop;
    ((Instance *)c)->m.time = start;
    return fmi3OK;
}
fmi3Status fmi3ExitInitializationMode(fmi3Instance c) { typed_outputs(&((Instance *)c)->m); return fmi3OK; }
fmi3Status fmi3EnterStepMode(fmi3Instance c) { (void)c; return fmi3OK; }
fmi3Status fmi3Terminate(fmi3Instance c) { (void)c; return fmi3OK; }
fmi3Status fmi3Reset(fmi3Instance c) {
    Instance *x = (Instance *)c;
    char name[64];
    memcpy(name, x->m.name, sizeof name);
    typed_defaults(&x->m);
    memcpy(x->m.name, name, sizeof name);
    return fmi3OK;
}

/* one getter and one setter per C type, over a switch of the value references of that type */
#define ACCESSORS(Type, CType, CASES)                                                                        \
    static CType *Type##_ref(TypedModel *m, fmi3ValueReference vr) {                                         \
        switch (vr) { CASES default: return NULL; }                                                          \
    }                                                                                                        \
    fmi3Status fmi3Get##Type(fmi3Instance c, const fmi3ValueReference vr[], size_t n, fmi3##Type v[],        \
                             size_t nv) {                                                                    \
        size_t i;                                                                                            \
        if (nv != n) return fmi3Error;                                                                       \
        typed_outputs(&((Instance *)c)->m); /* outputs follow the inputs set since */                       \
        for (i = 0; i < n; i++) {                                                                            \
            CType *p = Type##_ref(&((Instance *)c)->m, vr[i]);                                               \
            if (!p) return fmi3Error;                                                                        \
            v[i] = (fmi3##Type)*p;                                                                           \
        }                                                                                                    \
        return fmi3OK;                                                                                       \
    }                                                                                                        \
    fmi3Status fmi3Set##Type(fmi3Instance c, const fmi3ValueReference vr[], size_t n,                        \
                             const fmi3##Type v[], size_t nv) {                                              \
        size_t i;                                                                                            \
        if (nv != n) return fmi3Error;                                                                       \
        for (i = 0; i < n; i++) {                                                                            \
            CType *p = Type##_ref(&((Instance *)c)->m, vr[i]);                                               \
            if (!p) return fmi3Error;                                                                        \
            *p = (CType)v[i];                                                                                \
        }                                                                                                    \
        return fmi3OK;                                                                                       \
    }

ACCESSORS(Float64, double, case VR_P_REAL: return &m->p_real; case VR_U_REAL: return &m->u_real;
          case VR_Y_REAL: return &m->y_real; case VR_TERMINATE_TIME: return &m->terminate_time;
          case VR_ERROR_TIME: return &m->error_time;)
ACCESSORS(Float32, float, case VR_U_F32: return &m->u_f32; case VR_Y_F32: return &m->y_f32;)
ACCESSORS(Int32, int, case VR_P_INT: return &m->p_int; case VR_U_INT: return &m->u_int;
          case VR_Y_INT: return &m->y_int;)
ACCESSORS(Boolean, int, case VR_P_BOOL: return &m->p_bool; case VR_U_BOOL: return &m->u_bool;
          case VR_Y_BOOL: return &m->y_bool;)
ACCESSORS(Int64, long long, case VR_P_ENUM: return &m->p_enum; case VR_U_ENUM: return &m->u_enum;
          case VR_Y_ENUM: return &m->y_enum;)

static char *string_ref(TypedModel *m, fmi3ValueReference vr) {
    switch (vr) {
    case VR_P_STRING: return m->p_string; case VR_U_STRING: return m->u_string; case VR_Y_STRING: return m->y_string;
    default: return NULL;
    }
}
fmi3Status fmi3GetString(fmi3Instance c, const fmi3ValueReference vr[], size_t n, fmi3String v[], size_t nv) {
    size_t i;
    if (nv != n) return fmi3Error;
    typed_outputs(&((Instance *)c)->m);
    for (i = 0; i < n; i++) {
        char *p = string_ref(&((Instance *)c)->m, vr[i]);
        if (!p) return fmi3Error;
        v[i] = p;
    }
    return fmi3OK;
}
fmi3Status fmi3SetString(fmi3Instance c, const fmi3ValueReference vr[], size_t n, const fmi3String v[],
                         size_t nv) {
    size_t i;
    if (nv != n) return fmi3Error;
    for (i = 0; i < n; i++) {
        char *p = string_ref(&((Instance *)c)->m, vr[i]);
        if (!p) return fmi3Error;
        typed_copy(p, v[i]);
    }
    return fmi3OK;
}

fmi3Status fmi3DoStep(fmi3Instance c, fmi3Float64 t, fmi3Float64 h, fmi3Boolean noSetPrior,
                      fmi3Boolean *eventHandlingNeeded, fmi3Boolean *terminateSimulation, fmi3Boolean *earlyReturn,
                      fmi3Float64 *lastSuccessfulTime) {
    Instance *x = (Instance *)c;
    int r;
    (void)noSetPrior;
    *eventHandlingNeeded = fmi3False;
    *earlyReturn = fmi3False;
    *terminateSimulation = fmi3False;
    *lastSuccessfulTime = t;
    r = typed_step(&x->m, t, h);
    if (r < 0) {
        say(x, fmi3Error, "error_time reached: failing on purpose");
        return fmi3Error;
    }
    *lastSuccessfulTime = t + h;
    if (r > 0) {
        say(x, fmi3OK, "terminate_time reached: asking to terminate");
        *terminateSimulation = fmi3True;
    }
    return fmi3OK;
}

fmi3Status fmi3GetFMUState(fmi3Instance c, fmi3FMUState *state) {
    return typed_get_state(&((Instance *)c)->m, state) ? fmi3Error : fmi3OK;
}
fmi3Status fmi3SetFMUState(fmi3Instance c, fmi3FMUState state) {
    return typed_set_state(&((Instance *)c)->m, state) ? fmi3Error : fmi3OK;
}
fmi3Status fmi3FreeFMUState(fmi3Instance c, fmi3FMUState *state) {
    (void)c;
    free(*state);
    *state = NULL;
    return fmi3OK;
}
