/* The FMI 2.0 layer (Co-Simulation and Model Exchange) of the upfc-cosim native FMUs: a thin face over the model
 * API (upfc_model.h), beside the FMI 3.0 one (fmi3.c).
 *
 * State machine (FMI 2.0.4, section 4.2.4): each function names the instance states it is allowed in and refuses a
 * call in any other with fmi2Error and a logged reason, leaving the state unchanged. A failure of the model (bad
 * parameter, no steady state, non-finite input or state) or of a step (h <= 0, a communication point that does not
 * continue the last one) is fmi2Error with the reason logged, and moves the instance to the error state, where only
 * getters, FMU-state functions, fmi2Terminate, fmi2Reset and fmi2FreeInstance are allowed. Nothing here is global or mutable:
 * several instances live side by side in one process.
 *
 * Model Exchange (section 3.2.3): instantiated -> initialization mode -> event mode <-> continuous-time mode ->
 * terminated; the importer integrates the continuous states (model_derivatives); the model's time events (the
 * plant's Pm step and fault instants, a controller's reference step) are announced by fmi2NewDiscreteStates'
 * nextEventTime; there are no state events (numberOfEventIndicators="0").
 *
 * FMU state: one block, in memory and serialised alike: a header naming the FMU (model identifier, GUID, version),
 * the instance's phase and time, then the model's pointer-free data block; a checksum over the whole block. A state
 * is checked before it is used (fmi2SetFMUstate, fmi2SerializeFMUstate, fmi2DeSerializeFMUstate): another FMU's,
 * another build's, a truncated or corrupted one (checksum), or one whose content the model could not have produced
 * (model_check: counts, indices, options, phase, finite numbers) is refused with fmi2Error and a logged reason.
 */
#include <float.h>
#include <stddef.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <math.h>
#include "fmi2Functions.h"
#include "upfc_util.h"
#include "config.h"
#include "upfc_layer.c"
#include "upfc_me.c"

enum {
    PH_INSTANTIATED = 1, PH_INIT = 2, PH_STEP_COMPLETE = 4, PH_STEP_FAILED = 8, PH_TERMINATED = 16, PH_ERROR = 32,
    PH_EVENT = 64, PH_CONT = 128 /* Model Exchange's event and continuous-time modes */
};
#define PH_ANY (PH_INSTANTIATED | PH_INIT | PH_STEP_COMPLETE | PH_STEP_FAILED | PH_TERMINATED | PH_ERROR | PH_EVENT \
                | PH_CONT)
#define PH_GET (PH_INIT | PH_STEP_COMPLETE | PH_STEP_FAILED | PH_TERMINATED | PH_ERROR | PH_EVENT | PH_CONT)
#define PH_SET (PH_INSTANTIATED | PH_INIT | PH_STEP_COMPLETE | PH_EVENT | PH_CONT)
#define PH_ME_GET (PH_INIT | PH_EVENT | PH_CONT | PH_TERMINATED | PH_ERROR)


#define STATE_MAGIC "UPFCST2"

typedef struct {
    fmi2CallbackLogger logger;
    fmi2CallbackAllocateMemory allocate;
    fmi2CallbackFreeMemory release;
    fmi2ComponentEnvironment env;
    char *name;
    int phase;
    int model_exchange;     /* 1: instantiated as fmi2ModelExchange, 0: fmi2CoSimulation */
    unsigned categories;
    double time;
    ModelLogger lg;
    ModelData *model;
} Instance;


/* ---- logging ----------------------------------------------------------------------------------------------- */

static void instance_log(void *env, ModelStatus status, const char *category, const char *message) {
    Instance *S = (Instance *)env;
    char buf[2048];
    size_t i, j = 0;
    unsigned bit = category_bit(category);
    if (!S->logger || !(S->categories & bit)) return;
    for (i = 0; message[i] && j + 2 < sizeof buf; i++) { /* the logger takes a printf format: escape '%' */
        if (message[i] == '%') buf[j++] = '%';
        buf[j++] = message[i];
    }
    buf[j] = '\0';
    S->logger(S->env, S->name, (fmi2Status)status, category, buf);
}

static fmi2Status fail(Instance *S, int to_error_state, const char *fmt, ...) {
    va_list ap;
    va_start(ap, fmt);
    upfc_vlog(&S->lg, MODEL_ERROR, "logStatusError", fmt, ap);
    va_end(ap);
    if (to_error_state) S->phase = PH_ERROR;
    return fmi2Error;
}

static const char *phase_name(int phase) {
    switch (phase) {
    case PH_INSTANTIATED: return "instantiated";
    case PH_INIT: return "initialization mode";
    case PH_STEP_COMPLETE: return "step complete";
    case PH_STEP_FAILED: return "step failed";
    case PH_TERMINATED: return "terminated";
    case PH_EVENT: return "event mode";
    case PH_CONT: return "continuous-time mode";
    default: return "error";
    }
}

/* Refuse a call outside the allowed states (logged, state unchanged). */
static int refused(Instance *S, int allowed, const char *function) {
    if (S->phase & allowed) return 0;
    fail(S, 0, "%s: not allowed in the %s state (illegal call sequence)", function, phase_name(S->phase));
    return 1;
}

static fmi2Status model_result(Instance *S, ModelStatus st) {
    if (st == MODEL_ERROR) { S->phase = PH_ERROR; return fmi2Error; }
    return st == MODEL_WARNING ? fmi2Warning : fmi2OK;
}

#define BEGIN(F, ALLOWED) \
    Instance *S = (Instance *)c; \
    if (!S) return fmi2Error; \
    if (refused(S, ALLOWED, F)) return fmi2Error

/* ---- common functions -------------------------------------------------------------------------------------- */

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[]) {
    BEGIN("fmi2SetDebugLogging", PH_ANY);
    return set_categories(&S->lg, "fmi2SetDebugLogging", loggingOn, nCategories, categories, &S->categories)
        ? fmi2Error : fmi2OK;
}

static void *allocate(const Instance *S, size_t n) {
    return S->allocate ? S->allocate(1, n) : calloc(1, n);
}

static void release(const Instance *S, void *p) {
    if (!p) return;
    if (S->release) S->release(p); else free(p);
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation, const fmi2CallbackFunctions *functions,
                              fmi2Boolean visible, fmi2Boolean loggingOn) {
    Instance tmp, *S;
    size_t n;
    (void)fmuResourceLocation;
    (void)visible;
    if (!functions || !functions->logger) return NULL; /* no way to report anything */
    memset(&tmp, 0, sizeof tmp);
    tmp.logger = functions->logger;
    tmp.allocate = functions->allocateMemory;
    tmp.release = functions->freeMemory;
    tmp.env = functions->componentEnvironment;
    tmp.name = (char *)(instanceName ? instanceName : "?");
    tmp.categories = CAT_ERROR | CAT_WARNING | (loggingOn ? CAT_EVENTS : 0u);
    tmp.lg.fn = instance_log;
    tmp.lg.env = &tmp;
    if (!instanceName || !instanceName[0]) {
        fail(&tmp, 0, "fmi2Instantiate: the instance name is missing: expected a non-empty string");
        return NULL;
    }
    if (fmuType != fmi2CoSimulation && fmuType != fmi2ModelExchange) {
        fail(&tmp, 0, "fmi2Instantiate: fmuType=%d: expected fmi2ModelExchange (0) or fmi2CoSimulation (1)",
             (int)fmuType);
        return NULL;
    }
    if (!fmuGUID || strcmp(fmuGUID, MODEL_GUID) != 0) {
        fail(&tmp, 0, "fmi2Instantiate: GUID %s does not match this binary's %s (%s %s): expected the GUID of the "
             "modelDescription.xml shipped with it", fmuGUID ? fmuGUID : "(null)", MODEL_GUID, MODEL_IDENTIFIER,
             MODEL_VERSION);
        return NULL;
    }
    S = (Instance *)allocate(&tmp, sizeof(Instance));
    if (!S) { fail(&tmp, 0, "fmi2Instantiate: out of memory"); return NULL; }
    *S = tmp;
    S->lg.env = S;
    n = strlen(instanceName);
    S->name = (char *)allocate(S, n + 1);
    S->model = (ModelData *)allocate(S, model_data_size());
    if (!S->name || !S->model) {
        fail(S, 0, "fmi2Instantiate: out of memory");
        release(S, S->model);
        release(S, S->name);
        release(&tmp, S);
        return NULL;
    }
    memcpy(S->name, instanceName, n + 1);
    model_reset(S->model);
    S->phase = PH_INSTANTIATED;
    S->model_exchange = fmuType == fmi2ModelExchange;
    S->time = 0.0;
    return S;
}

void fmi2FreeInstance(fmi2Component c) {
    Instance *S = (Instance *)c;
    fmi2CallbackFreeMemory rel;
    if (!S) return;
    rel = S->release;
    release(S, S->model);
    release(S, S->name);
    if (rel) rel(S); else free(S);
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime) {
    BEGIN("fmi2SetupExperiment", PH_INSTANTIATED);
    (void)toleranceDefined; (void)tolerance;
    if (!upfc_isfinite(startTime))
        return fail(S, 1, "fmi2SetupExperiment: startTime=%g: expected a finite number of seconds", startTime);
    if (stopTimeDefined && !(stopTime >= startTime))
        return fail(S, 1, "fmi2SetupExperiment: stopTime=%.17g before startTime=%.17g", stopTime, startTime);
    S->time = startTime;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
    BEGIN("fmi2EnterInitializationMode", PH_INSTANTIATED);
    S->phase = PH_INIT;
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    fmi2Status st;
    double next;
    BEGIN("fmi2ExitInitializationMode", PH_INIT);
    st = model_result(S, model_start(S->model, S->time, &S->lg));
    if (st == fmi2Error) return st;
    model_event_update(S->model, S->time, &next); /* the discrete values from the start time on */
    S->phase = S->model_exchange ? PH_EVENT : PH_STEP_COMPLETE;
    return st;
}

fmi2Status fmi2Terminate(fmi2Component c) {
    /* also after an error: masters such as libcosim terminate every instance on the way out */
    BEGIN("fmi2Terminate", PH_STEP_COMPLETE | PH_STEP_FAILED | PH_ERROR | PH_EVENT | PH_CONT);
    S->phase = PH_TERMINATED;
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component c) {
    BEGIN("fmi2Reset", PH_ANY);
    model_reset(S->model);
    S->time = 0.0;
    S->phase = PH_INSTANTIATED;
    return fmi2OK;
}

/* ---- getters and setters ----------------------------------------------------------------------------------- */

static int bad_variable(Instance *S, const char *function, fmi2ValueReference vr, ModelVarType type,
                        const ModelVariable **var) {
    static const char *const TYPE_NAMES[] = {"Real", "Integer", "Boolean", "String"};
    *var = model_variable(vr);
    if (!*var) {
        fail(S, 0, "%s: unknown value reference %u", function, (unsigned)vr);
        return 1;
    }
    if ((*var)->type != type) {
        fail(S, 0, "%s: variable %s (value reference %u) is a %s, not a %s", function, (*var)->name, (unsigned)vr,
             TYPE_NAMES[(*var)->type], TYPE_NAMES[type]);
        return 1;
    }
    return 0;
}

static int not_settable(Instance *S, const char *function, const ModelVariable *var) {
    if (var->causality == CA_OUTPUT || var->causality == CA_LOCAL) {
        fail(S, 0, "%s: %s is an %s and cannot be set", function, var->name,
             var->causality == CA_OUTPUT ? "output" : "internal (local) variable");
        return 1;
    }
    if (var->causality == CA_PARAMETER && !(S->phase & (PH_INSTANTIATED | PH_INIT))) {
        fail(S, 0, "%s: %s is a fixed parameter and cannot change after initialisation", function, var->name);
        return 1;
    }
    return 0;
}

/* Outputs read during initialisation follow the parameters set so far. */
static fmi2Status ready_for_outputs(Instance *S) {
    if (S->phase == PH_INIT) return model_result(S, model_configure(S->model, S->time, &S->lg));
    return fmi2OK;
}

#define CHECK_ARRAYS(F) \
    if (nvr > 0 && (!vr || !value)) return fail(S, 0, "%s: NULL array with nvr=%u", F, (unsigned)nvr)

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[]) {
    size_t i;
    const ModelVariable *var;
    BEGIN("fmi2GetReal", PH_GET);
    CHECK_ARRAYS("fmi2GetReal");
    for (i = 0; i < nvr; i++) {
        if (bad_variable(S, "fmi2GetReal", vr[i], VT_REAL, &var)) return fmi2Error;
        if ((var->causality == CA_OUTPUT || var->causality == CA_LOCAL) && ready_for_outputs(S) == fmi2Error)
            return fmi2Error;
        if (upfc_get_real(S->model, vr[i], &value[i], &S->lg) != MODEL_OK) return model_result(S, MODEL_ERROR);
    }
    return fmi2OK;
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Integer value[]) {
    size_t i;
    const ModelVariable *var;
    BEGIN("fmi2GetInteger", PH_GET);
    CHECK_ARRAYS("fmi2GetInteger");
    for (i = 0; i < nvr; i++) {
        int v = 0;
        if (bad_variable(S, "fmi2GetInteger", vr[i], VT_INTEGER, &var)) return fmi2Error;
        if (model_get_integer(S->model, vr[i], &v, &S->lg) != MODEL_OK) return model_result(S, MODEL_ERROR);
        value[i] = v;
    }
    return fmi2OK;
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Boolean value[]) {
    size_t i;
    const ModelVariable *var;
    BEGIN("fmi2GetBoolean", PH_GET);
    CHECK_ARRAYS("fmi2GetBoolean");
    for (i = 0; i < nvr; i++) {
        int v = 0;
        if (bad_variable(S, "fmi2GetBoolean", vr[i], VT_BOOLEAN, &var)) return fmi2Error;
        if (model_get_integer(S->model, vr[i], &v, &S->lg) != MODEL_OK) return model_result(S, MODEL_ERROR);
        value[i] = v ? fmi2True : fmi2False;
    }
    return fmi2OK;
}

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2String value[]) {
    size_t i;
    const ModelVariable *var;
    BEGIN("fmi2GetString", PH_GET);
    CHECK_ARRAYS("fmi2GetString");
    for (i = 0; i < nvr; i++) {
        if (bad_variable(S, "fmi2GetString", vr[i], VT_STRING, &var)) return fmi2Error;
        if (model_get_string(S->model, vr[i], &value[i], &S->lg) != MODEL_OK) return model_result(S, MODEL_ERROR);
    }
    return fmi2OK;
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Real value[]) {
    size_t i;
    const ModelVariable *var;
    BEGIN("fmi2SetReal", PH_SET);
    CHECK_ARRAYS("fmi2SetReal");
    for (i = 0; i < nvr; i++) {
        if (bad_variable(S, "fmi2SetReal", vr[i], VT_REAL, &var) || not_settable(S, "fmi2SetReal", var))
            return fmi2Error;
        if (model_set_real(S->model, vr[i], value[i], &S->lg) != MODEL_OK) return model_result(S, MODEL_ERROR);
    }
    return fmi2OK;
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Integer value[]) {
    size_t i;
    const ModelVariable *var;
    BEGIN("fmi2SetInteger", PH_SET);
    CHECK_ARRAYS("fmi2SetInteger");
    for (i = 0; i < nvr; i++) {
        if (bad_variable(S, "fmi2SetInteger", vr[i], VT_INTEGER, &var) || not_settable(S, "fmi2SetInteger", var))
            return fmi2Error;
        if (model_set_integer(S->model, vr[i], value[i], &S->lg) != MODEL_OK) return model_result(S, MODEL_ERROR);
    }
    return fmi2OK;
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Boolean value[]) {
    size_t i;
    const ModelVariable *var;
    BEGIN("fmi2SetBoolean", PH_SET);
    CHECK_ARRAYS("fmi2SetBoolean");
    for (i = 0; i < nvr; i++) {
        if (bad_variable(S, "fmi2SetBoolean", vr[i], VT_BOOLEAN, &var) || not_settable(S, "fmi2SetBoolean", var))
            return fmi2Error;
        if (model_set_integer(S->model, vr[i], value[i] ? 1 : 0, &S->lg) != MODEL_OK)
            return model_result(S, MODEL_ERROR);
    }
    return fmi2OK;
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2String value[]) {
    size_t i;
    const ModelVariable *var;
    BEGIN("fmi2SetString", PH_SET);
    CHECK_ARRAYS("fmi2SetString");
    for (i = 0; i < nvr; i++) {
        if (bad_variable(S, "fmi2SetString", vr[i], VT_STRING, &var) || not_settable(S, "fmi2SetString", var))
            return fmi2Error;
        if (!value[i]) return fail(S, 0, "fmi2SetString: NULL value for %s", var->name);
        if (model_set_string(S->model, vr[i], value[i], &S->lg) != MODEL_OK) return model_result(S, MODEL_ERROR);
    }
    return fmi2OK;
}

/* ---- FMU state --------------------------------------------------------------------------------------------- */

static int valid_phase(int phase) {
    return phase == PH_INSTANTIATED || phase == PH_INIT || phase == PH_STEP_COMPLETE || phase == PH_STEP_FAILED
        || phase == PH_TERMINATED || phase == PH_ERROR || phase == PH_EVENT || phase == PH_CONT;
}

/* A phase a state of this instance may hold: a Co-Simulation instance is never in an ME mode, and a Model Exchange
 * one never in a step state. */
static int state_phase_ok(void *ctx, int phase) {
    const Instance *S = (const Instance *)ctx;
    return valid_phase(phase)
        && !(phase & (S->model_exchange ? PH_STEP_COMPLETE | PH_STEP_FAILED : PH_EVENT | PH_CONT));
}

/* A state in a Co-Simulation-only phase handed to a Model Exchange instance, or the reverse: the state's interface
 * (and this instance's in *mine), else NULL. */
static const char *state_other_interface(void *ctx, int phase, const char **mine) {
    const Instance *S = (const Instance *)ctx;
    *mine = S->model_exchange ? "Model Exchange" : "Co-Simulation";
    if (!valid_phase(phase)) return NULL;
    if (S->model_exchange && (phase & (PH_STEP_COMPLETE | PH_STEP_FAILED))) return "Co-Simulation";
    if (!S->model_exchange && (phase & (PH_EVENT | PH_CONT))) return "Model Exchange";
    return NULL;
}

static void *state_allocate(void *ctx, size_t n) { return allocate((const Instance *)ctx, n); }
static void state_release(void *ctx, void *p) { release((const Instance *)ctx, p); }

static StateOps state_ops(Instance *S) {
    StateOps ops;
    ops.lg = &S->lg;
    ops.allocate = state_allocate;
    ops.release = state_release;
    ops.ctx = S;
    ops.magic = STATE_MAGIC;
    ops.label = "";
    ops.state_word = "FMUstate";
    ops.phase_ok = state_phase_ok;
    ops.other_interface = state_other_interface;
    ops.started_phases = PH_STEP_COMPLETE | PH_STEP_FAILED | PH_EVENT | PH_CONT;
    return ops;
}

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
    StateOps ops;
    BEGIN("fmi2GetFMUstate", PH_ANY);
    if (!FMUstate) return fail(S, 0, "fmi2GetFMUstate: FMUstate is NULL");
    ops = state_ops(S);
    return state_get(&ops, "fmi2GetFMUstate", FMUstate, S->phase, S->time, S->model) ? fmi2Error : fmi2OK;
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate FMUstate) {
    StateOps ops;
    BEGIN("fmi2SetFMUstate", PH_ANY);
    if (!FMUstate) return fail(S, 0, "fmi2SetFMUstate: FMUstate is NULL");
    ops = state_ops(S);
    return state_set(&ops, "fmi2SetFMUstate", FMUstate, &S->phase, &S->time, S->model) ? fmi2Error : fmi2OK;
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
    BEGIN("fmi2FreeFMUstate", PH_ANY);
    if (!FMUstate) return fail(S, 0, "fmi2FreeFMUstate: FMUstate is NULL");
    release(S, *FMUstate);
    *FMUstate = NULL;
    return fmi2OK;
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate FMUstate, size_t *size) {
    BEGIN("fmi2SerializedFMUstateSize", PH_ANY);
    if (!FMUstate || !size) return fail(S, 0, "fmi2SerializedFMUstateSize: NULL argument");
    *size = state_size();
    return fmi2OK;
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate FMUstate, fmi2Byte serializedState[], size_t size) {
    StateOps ops;
    BEGIN("fmi2SerializeFMUstate", PH_ANY);
    if (!FMUstate || !serializedState) return fail(S, 0, "fmi2SerializeFMUstate: NULL argument");
    ops = state_ops(S);
    return state_serialize(&ops, "fmi2SerializeFMUstate", FMUstate, (unsigned char *)serializedState, size)
        ? fmi2Error : fmi2OK;
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[], size_t size,
                                   fmi2FMUstate *FMUstate) {
    StateOps ops;
    BEGIN("fmi2DeSerializeFMUstate", PH_ANY);
    if (!serializedState || !FMUstate) return fail(S, 0, "fmi2DeSerializeFMUstate: NULL argument");
    ops = state_ops(S);
    return state_deserialize(&ops, "fmi2DeSerializeFMUstate", (const unsigned char *)serializedState, size,
                             FMUstate) ? fmi2Error : fmi2OK;
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown_ref[], size_t nUnknown,
                                        const fmi2ValueReference vKnown_ref[], size_t nKnown,
                                        const fmi2Real dvKnown[], fmi2Real dvUnknown[]) {
    BEGIN("fmi2GetDirectionalDerivative", PH_ANY);
    (void)vUnknown_ref; (void)nUnknown; (void)vKnown_ref; (void)nKnown; (void)dvKnown; (void)dvUnknown;
    return fail(S, 0, "fmi2GetDirectionalDerivative: not provided (providesDirectionalDerivative=false)");
}

/* ---- Co-Simulation ----------------------------------------------------------------------------------------- */

fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                       const fmi2Integer order[], const fmi2Real value[]) {
    BEGIN("fmi2SetRealInputDerivatives", PH_ANY);
    (void)vr; (void)nvr; (void)order; (void)value;
    return fail(S, 0, "fmi2SetRealInputDerivatives: inputs are held constant over a step (canInterpolateInputs=false)");
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                        const fmi2Integer order[], fmi2Real value[]) {
    BEGIN("fmi2GetRealOutputDerivatives", PH_ANY);
    (void)vr; (void)nvr; (void)order; (void)value;
    return fail(S, 0, "fmi2GetRealOutputDerivatives: not provided (maxOutputDerivativeOrder=0)");
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint, fmi2Real communicationStepSize,
                      fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
    double t = currentCommunicationPoint, h = communicationStepSize;
    fmi2Status st;
    BEGIN("fmi2DoStep", PH_STEP_COMPLETE);
    (void)noSetFMUStatePriorToCurrentPoint;
    if (bad_step(&S->lg, "fmi2DoStep", t, h, S->time)) {
        S->phase = PH_ERROR;
        return fmi2Error;
    }
    st = model_result(S, model_step(S->model, t, h, &S->lg));
    if (st != fmi2Error) {
        double next;
        S->time = t + h;
        model_event_update(S->model, S->time, &next); /* discrete values (read through der(...)) from t + h on */
    }
    return st;
}

fmi2Status fmi2CancelStep(fmi2Component c) {
    BEGIN("fmi2CancelStep", PH_ANY);
    return fail(S, 0, "fmi2CancelStep: no asynchronous step in progress (fmi2DoStep never returns fmi2Pending)");
}

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value) {
    BEGIN("fmi2GetStatus", PH_GET);
    (void)s; (void)value;
    return fail(S, 0, "fmi2GetStatus: no asynchronous step in progress (fmi2DoStep never returns fmi2Pending)");
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value) {
    BEGIN("fmi2GetRealStatus", PH_GET);
    if (s != fmi2LastSuccessfulTime || !value)
        return fail(S, 0, "fmi2GetRealStatus: only fmi2LastSuccessfulTime is available");
    *value = S->time;
    return fmi2OK;
}

fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value) {
    BEGIN("fmi2GetIntegerStatus", PH_GET);
    (void)s; (void)value;
    return fail(S, 0, "fmi2GetIntegerStatus: no integer status is defined");
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value) {
    BEGIN("fmi2GetBooleanStatus", PH_GET);
    if (s != fmi2Terminated || !value) return fail(S, 0, "fmi2GetBooleanStatus: only fmi2Terminated is available");
    *value = fmi2False;
    return fmi2OK;
}

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value) {
    BEGIN("fmi2GetStringStatus", PH_GET);
    (void)s; (void)value;
    return fail(S, 0, "fmi2GetStringStatus: no string status is defined");
}

/* ---- Model Exchange ---------------------------------------------------------------------------------------- */

/* A Model Exchange function called on a Co-Simulation instance. */
static int not_model_exchange(Instance *S, const char *function) {
    if (S->model_exchange) return 0;
    fail(S, 0, "%s: a Model Exchange function, but this instance was instantiated for Co-Simulation", function);
    return 1;
}

#define BEGIN_ME(F, ALLOWED) \
    Instance *S = (Instance *)c; \
    if (!S) return fmi2Error; \
    if (not_model_exchange(S, F) || refused(S, ALLOWED, F)) return fmi2Error

fmi2Status fmi2EnterEventMode(fmi2Component c) {
    BEGIN_ME("fmi2EnterEventMode", PH_CONT);
    S->phase = PH_EVENT;
    return fmi2OK;
}

fmi2Status fmi2NewDiscreteStates(fmi2Component c, fmi2EventInfo *eventInfo) {
    double next = 0.0;
    int defined;
    BEGIN_ME("fmi2NewDiscreteStates", PH_EVENT);
    if (!eventInfo) return fail(S, 0, "fmi2NewDiscreteStates: eventInfo is NULL");
    defined = time_event(S->model, &S->lg, S->time, &next);
    eventInfo->newDiscreteStatesNeeded = fmi2False;
    eventInfo->terminateSimulation = fmi2False;
    eventInfo->nominalsOfContinuousStatesChanged = fmi2False;
    eventInfo->valuesOfContinuousStatesChanged = fmi2False;
    eventInfo->nextEventTimeDefined = defined ? fmi2True : fmi2False;
    eventInfo->nextEventTime = defined ? next : 0.0;
    return fmi2OK;
}

fmi2Status fmi2EnterContinuousTimeMode(fmi2Component c) {
    BEGIN_ME("fmi2EnterContinuousTimeMode", PH_EVENT);
    S->phase = PH_CONT;
    return fmi2OK;
}

fmi2Status fmi2CompletedIntegratorStep(fmi2Component c, fmi2Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi2Boolean *enterEventMode, fmi2Boolean *terminateSimulation) {
    BEGIN_ME("fmi2CompletedIntegratorStep", PH_CONT);
    (void)noSetFMUStatePriorToCurrentPoint;
    if (!enterEventMode || !terminateSimulation) return fail(S, 0, "fmi2CompletedIntegratorStep: NULL argument");
    *enterEventMode = fmi2False; /* no state events: every event is a time event */
    *terminateSimulation = fmi2False;
    return fmi2OK;
}

fmi2Status fmi2SetTime(fmi2Component c, fmi2Real time) {
    BEGIN_ME("fmi2SetTime", PH_EVENT | PH_CONT);
    if (!upfc_isfinite(time)) return fail(S, 0, "fmi2SetTime: time=%g s is not finite", time);
    S->time = time;
    model_set_time(S->model, time);
    return fmi2OK;
}

fmi2Status fmi2SetContinuousStates(fmi2Component c, const fmi2Real x[], size_t nx) {
    BEGIN_ME("fmi2SetContinuousStates", PH_CONT);
    if (bad_state_count(&S->lg, "fmi2SetContinuousStates", x, nx)) return fmi2Error;
    /* a non-finite state is refused and leaves the instance as it was: the integrator may retry a smaller step */
    return model_set_states(S->model, x, &S->lg) == MODEL_OK ? fmi2OK : fmi2Error;
}

fmi2Status fmi2GetDerivatives(fmi2Component c, fmi2Real derivatives[], size_t nx) {
    BEGIN_ME("fmi2GetDerivatives", PH_ME_GET);
    if (bad_state_count(&S->lg, "fmi2GetDerivatives", derivatives, nx)) return fmi2Error;
    if (ready_for_outputs(S) == fmi2Error) return fmi2Error;
    if (nx == 0) return fmi2OK;
    return model_result(S, model_derivatives(S->model, derivatives, &S->lg));
}

fmi2Status fmi2GetEventIndicators(fmi2Component c, fmi2Real eventIndicators[], size_t ni) {
    BEGIN_ME("fmi2GetEventIndicators", PH_ME_GET);
    (void)eventIndicators;
    if (ni != 0)
        return fail(S, 0, "fmi2GetEventIndicators: ni=%u, but %s has no event indicators (only time events)",
                    (unsigned)ni, MODEL_IDENTIFIER);
    return fmi2OK;
}

fmi2Status fmi2GetContinuousStates(fmi2Component c, fmi2Real x[], size_t nx) {
    BEGIN_ME("fmi2GetContinuousStates", PH_ME_GET);
    if (bad_state_count(&S->lg, "fmi2GetContinuousStates", x, nx)) return fmi2Error;
    if (ready_for_outputs(S) == fmi2Error) return fmi2Error;
    if (nx > 0) model_get_states(S->model, x);
    return fmi2OK;
}

fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component c, fmi2Real x_nominal[], size_t nx) {
    size_t i;
    BEGIN_ME("fmi2GetNominalsOfContinuousStates", PH_ANY);
    if (bad_state_count(&S->lg, "fmi2GetNominalsOfContinuousStates", x_nominal, nx)) return fmi2Error;
    for (i = 0; i < nx; i++) x_nominal[i] = 1.0; /* pu and rad: order 1 */
    return fmi2OK;
}
