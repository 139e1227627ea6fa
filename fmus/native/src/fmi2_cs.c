/* The FMI 2.0 Co-Simulation layer of the upfc-cosim native FMUs: a thin face over the model API (upfc_model.h).
 *
 * State machine (FMI 2.0.4, section 4.2.4): each function names the instance states it is allowed in and refuses a
 * call in any other with fmi2Error and a logged reason, leaving the state unchanged. A failure of the model (bad
 * parameter, no steady state, non-finite input or state) or of a step (h <= 0, a communication point that does not
 * continue the last one) is fmi2Error with the reason logged, and moves the instance to the error state, where only
 * getters, FMU-state functions, fmi2Terminate, fmi2Reset and fmi2FreeInstance are allowed. Nothing here is global or mutable:
 * several instances live side by side in one process.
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

enum {
    PH_INSTANTIATED = 1, PH_INIT = 2, PH_STEP_COMPLETE = 4, PH_STEP_FAILED = 8, PH_TERMINATED = 16, PH_ERROR = 32
};
#define PH_ANY (PH_INSTANTIATED | PH_INIT | PH_STEP_COMPLETE | PH_STEP_FAILED | PH_TERMINATED | PH_ERROR)
#define PH_GET (PH_INIT | PH_STEP_COMPLETE | PH_STEP_FAILED | PH_TERMINATED | PH_ERROR)
#define PH_SET (PH_INSTANTIATED | PH_INIT | PH_STEP_COMPLETE)

enum { CAT_EVENTS = 1, CAT_WARNING = 2, CAT_ERROR = 4, CAT_ALL = 7 };
static const char *const CATEGORIES[] = {"logEvents", "logStatusWarning", "logStatusError", "logAll"};
static const unsigned CATEGORY_BITS[] = {CAT_EVENTS, CAT_WARNING, CAT_ERROR, CAT_ALL};

#define STATE_MAGIC "UPFCST2"
#define TIME_TOL_STEPS 1e-6 /* a communication point continues the last one within this fraction of h ... */
#define TIME_TOL_ULPS 4.0   /* ... plus this many DBL_EPSILON of |t| */
#define STATE_LAYOUT 2u

typedef struct {
    fmi2CallbackLogger logger;
    fmi2CallbackAllocateMemory allocate;
    fmi2CallbackFreeMemory release;
    fmi2ComponentEnvironment env;
    char *name;
    int phase;
    unsigned categories;
    double time;
    ModelLogger lg;
    ModelData *model;
} Instance;

/* An FMU state, in memory and serialised (the same bytes; the layout is the binary's own, so a serialised state
 * moves between instances and processes of one build, not between platforms). 184 bytes, then the model data. */
typedef struct {
    char magic[8];              /* STATE_MAGIC */
    uint64_t checksum;          /* FNV-1a (64 bit) of the whole block, these 8 bytes counted as zero */
    char identifier[64];        /* MODEL_IDENTIFIER */
    char guid[48];              /* MODEL_GUID */
    char version[32];           /* MODEL_VERSION */
    unsigned layout;            /* STATE_LAYOUT */
    unsigned model_size;        /* model_data_size() */
    int phase;                  /* the instance's phase (one PH_ bit) */
    int reserved;               /* zero */
    double time;                /* the last communication point (s) */
    /* followed by model_size bytes of model data */
} FmuState;

/* ---- logging ----------------------------------------------------------------------------------------------- */

static void instance_log(void *env, ModelStatus status, const char *category, const char *message) {
    Instance *S = (Instance *)env;
    char buf[2048];
    size_t i, j = 0;
    unsigned bit = strcmp(category, "logStatusError") == 0 ? CAT_ERROR
                 : strcmp(category, "logStatusWarning") == 0 ? CAT_WARNING : CAT_EVENTS;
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
    size_t i;
    BEGIN("fmi2SetDebugLogging", PH_ANY);
    if (nCategories == 0) {
        S->categories = loggingOn ? CAT_ALL : 0u;
        return fmi2OK;
    }
    if (!categories) return fail(S, 0, "fmi2SetDebugLogging: categories is NULL with nCategories=%u", (unsigned)nCategories);
    for (i = 0; i < nCategories; i++) {
        size_t k;
        unsigned bit = 0;
        for (k = 0; k < sizeof CATEGORIES / sizeof CATEGORIES[0]; k++)
            if (categories[i] && strcmp(categories[i], CATEGORIES[k]) == 0) bit = CATEGORY_BITS[k];
        if (!bit)
            return fail(S, 0, "fmi2SetDebugLogging: unknown log category '%s': expected logEvents, logStatusWarning, "
                        "logStatusError or logAll", categories[i] ? categories[i] : "(null)");
        if (loggingOn) S->categories |= bit; else S->categories &= ~bit;
    }
    return fmi2OK;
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
    if (fmuType != fmi2CoSimulation) {
        fail(&tmp, 0, "fmi2Instantiate: %s supports Co-Simulation only, not Model Exchange", MODEL_IDENTIFIER);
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
    BEGIN("fmi2ExitInitializationMode", PH_INIT);
    st = model_result(S, model_start(S->model, S->time, &S->lg));
    if (st != fmi2Error) S->phase = PH_STEP_COMPLETE;
    return st;
}

fmi2Status fmi2Terminate(fmi2Component c) {
    /* also after an error: masters such as libcosim terminate every instance on the way out */
    BEGIN("fmi2Terminate", PH_STEP_COMPLETE | PH_STEP_FAILED | PH_ERROR);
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
    if (var->causality == CA_OUTPUT) {
        fail(S, 0, "%s: %s is an output and cannot be set", function, var->name);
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
        if (var->causality == CA_OUTPUT && ready_for_outputs(S) == fmi2Error) return fmi2Error;
        if (model_get_real(S->model, vr[i], &value[i], &S->lg) != MODEL_OK) return model_result(S, MODEL_ERROR);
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

static size_t state_size(void) { return sizeof(FmuState) + model_data_size(); }

static uint64_t state_checksum(const unsigned char *block, size_t size) {
    static const unsigned char zero[sizeof(uint64_t)] = {0};
    const size_t at = offsetof(FmuState, checksum), after = at + sizeof(uint64_t);
    uint64_t h = upfc_fnv1a(block, at, UPFC_FNV_BASIS);
    h = upfc_fnv1a(zero, sizeof zero, h);
    return upfc_fnv1a(block + after, size - after, h);
}

/* Where the checks of a state send their messages: prefixed with "<function>: state refused by <FMU>: ". */
typedef struct {
    Instance *S;
    const char *function;
} StateCheck;

static void state_check_log(void *env, ModelStatus status, const char *category, const char *message) {
    const StateCheck *c = (const StateCheck *)env;
    char buf[1400];
    snprintf(buf, sizeof buf, "%s: state refused by %s: %s", c->function, MODEL_IDENTIFIER, message);
    instance_log(c->S, status, category, buf);
}

static int valid_phase(int phase) {
    return phase == PH_INSTANTIATED || phase == PH_INIT || phase == PH_STEP_COMPLETE || phase == PH_STEP_FAILED
        || phase == PH_TERMINATED || phase == PH_ERROR;
}

/* 0 when the size bytes at block (any alignment) are a state of this FMU as far as its header tells: identity,
 * size and checksum; else 1, with the reason logged. */
static int bad_header(Instance *S, const char *function, const unsigned char *block, size_t size) {
    StateCheck c;
    ModelLogger lg;
    FmuState h;
    c.S = S; c.function = function;
    lg.fn = state_check_log; lg.env = &c;
    if (size < sizeof h) {
        upfc_error(&lg, "%u bytes are no upfc-cosim FMU state (expected %u)", (unsigned)size, (unsigned)state_size());
        return 1;
    }
    memcpy(&h, block, sizeof h);
    h.identifier[sizeof h.identifier - 1] = h.guid[sizeof h.guid - 1] = h.version[sizeof h.version - 1] = '\0';
    if (memcmp(h.magic, STATE_MAGIC, sizeof STATE_MAGIC) != 0) {
        upfc_error(&lg, "not an upfc-cosim FMU state (no header)");
        return 1;
    }
    if (strcmp(h.identifier, MODEL_IDENTIFIER) != 0) {
        upfc_error(&lg, "it is a state of FMU %s %s, not of %s", h.identifier, h.version, MODEL_IDENTIFIER);
        return 1;
    }
    if (strcmp(h.guid, MODEL_GUID) != 0 || h.layout != STATE_LAYOUT || h.model_size != model_data_size()) {
        upfc_error(&lg, "it is a state of another build of %s (GUID %s, version %s, layout %u, %u bytes of model "
                   "data; this one is %s, %s, layout %u, %u bytes)", MODEL_IDENTIFIER, h.guid, h.version, h.layout,
                   h.model_size, MODEL_GUID, MODEL_VERSION, STATE_LAYOUT, (unsigned)model_data_size());
        return 1;
    }
    if (size != state_size()) {
        upfc_error(&lg, "%u bytes, expected %u (truncated or extended)", (unsigned)size, (unsigned)state_size());
        return 1;
    }
    if (state_checksum(block, size) != h.checksum) {
        upfc_error(&lg, "corrupt: its checksum does not match its content");
        return 1;
    }
    return 0;
}

/* 0 when the content of a state whose header passed (aligned: one of ours) is one the instance could have been in. */
static int bad_content(Instance *S, const char *function, const FmuState *st) {
    StateCheck c;
    ModelLogger lg;
    c.S = S; c.function = function;
    lg.fn = state_check_log; lg.env = &c;
    if (!valid_phase(st->phase) || st->reserved != 0 || !upfc_isfinite(st->time)) {
        upfc_error(&lg, "phase %d or time %g out of range", st->phase, st->time);
        return 1;
    }
    return model_check((const ModelData *)(const void *)(st + 1),
                       (st->phase & (PH_STEP_COMPLETE | PH_STEP_FAILED)) != 0, &lg) != MODEL_OK;
}

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
    FmuState *st;
    BEGIN("fmi2GetFMUstate", PH_ANY);
    if (!FMUstate) return fail(S, 0, "fmi2GetFMUstate: FMUstate is NULL");
    st = (FmuState *)*FMUstate;
    if (!st) {
        st = (FmuState *)allocate(S, state_size());
        if (!st) return fail(S, 0, "fmi2GetFMUstate: out of memory");
    } else if (bad_header(S, "fmi2GetFMUstate (the *FMUstate to overwrite)", (const unsigned char *)st,
                          state_size())) {
        return fmi2Error;
    }
    memset(st, 0, sizeof *st);
    memcpy(st->magic, STATE_MAGIC, sizeof STATE_MAGIC);
    strncpy(st->identifier, MODEL_IDENTIFIER, sizeof st->identifier - 1);
    strncpy(st->guid, MODEL_GUID, sizeof st->guid - 1);
    strncpy(st->version, MODEL_VERSION, sizeof st->version - 1);
    st->layout = STATE_LAYOUT;
    st->model_size = (unsigned)model_data_size();
    st->phase = S->phase;
    st->time = S->time;
    memcpy(st + 1, S->model, model_data_size());
    st->checksum = state_checksum((const unsigned char *)st, state_size());
    *FMUstate = st;
    return fmi2OK;
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate FMUstate) {
    const FmuState *st = (const FmuState *)FMUstate;
    BEGIN("fmi2SetFMUstate", PH_ANY);
    if (!st) return fail(S, 0, "fmi2SetFMUstate: FMUstate is NULL");
    /* identity first: the block is read past its header (checksum) only when it names this FMU and its size */
    if (bad_header(S, "fmi2SetFMUstate", (const unsigned char *)st, state_size())
        || bad_content(S, "fmi2SetFMUstate", st))
        return fmi2Error;
    S->phase = st->phase;
    S->time = st->time;
    memcpy(S->model, st + 1, model_data_size());
    return fmi2OK;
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
    BEGIN("fmi2SerializeFMUstate", PH_ANY);
    if (!FMUstate || !serializedState) return fail(S, 0, "fmi2SerializeFMUstate: NULL argument");
    if (bad_header(S, "fmi2SerializeFMUstate", (const unsigned char *)FMUstate, state_size())) return fmi2Error;
    if (size < state_size())
        return fail(S, 0, "fmi2SerializeFMUstate: buffer of %u bytes, expected %u", (unsigned)size,
                    (unsigned)state_size());
    memcpy(serializedState, FMUstate, state_size());
    return fmi2OK;
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[], size_t size,
                                   fmi2FMUstate *FMUstate) {
    FmuState *st;
    BEGIN("fmi2DeSerializeFMUstate", PH_ANY);
    if (!serializedState || !FMUstate) return fail(S, 0, "fmi2DeSerializeFMUstate: NULL argument");
    if (*FMUstate && bad_header(S, "fmi2DeSerializeFMUstate (the *FMUstate to overwrite)",
                                (const unsigned char *)*FMUstate, state_size()))
        return fmi2Error;
    if (bad_header(S, "fmi2DeSerializeFMUstate", (const unsigned char *)serializedState, size)) return fmi2Error;
    st = (FmuState *)allocate(S, state_size()); /* aligned for the model's content check */
    if (!st) return fail(S, 0, "fmi2DeSerializeFMUstate: out of memory");
    memcpy(st, serializedState, state_size());
    if (bad_content(S, "fmi2DeSerializeFMUstate", st)) {
        release(S, st);
        return fmi2Error;
    }
    if (*FMUstate) { /* reuse the host's state: only now that the new one is known good */
        memcpy(*FMUstate, st, state_size());
        release(S, st);
    } else {
        *FMUstate = st;
    }
    return fmi2OK;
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
    if (!(upfc_isfinite(h) && h > 0.0))
        return fail(S, 1, "fmi2DoStep at t=%.17g s: communication step h=%g s rejected, expected a finite positive "
                    "number", t, h);
    /* the master's t may differ from this FMU's last t + h by its own rounding: a few units in the last place of t,
     * never a fraction of a step (a tolerance relative to t alone accepted a 1 s jump at t = 1e9 s) */
    if (!(upfc_isfinite(t) && fabs(t - S->time) <= TIME_TOL_STEPS * h + TIME_TOL_ULPS * DBL_EPSILON
                                                      * (fabs(t) > fabs(S->time) ? fabs(t) : fabs(S->time))))
        return fail(S, 1, "fmi2DoStep: currentCommunicationPoint=%.17g s does not continue the last communication "
                    "point %.17g s (tolerance %g h + %g ulp)", t, S->time, TIME_TOL_STEPS, TIME_TOL_ULPS);
    st = model_result(S, model_step(S->model, t, h, &S->lg));
    if (st != fmi2Error) S->time = t + h;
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

/* ---- Model Exchange: not supported (exported so that every fmi2 symbol resolves) --------------------------- */

static fmi2Status no_model_exchange(fmi2Component c, const char *function) {
    if (!c) return fmi2Error;
    return fail((Instance *)c, 0, "%s: %s is a Co-Simulation FMU (no Model Exchange)", function, MODEL_IDENTIFIER);
}

fmi2Status fmi2EnterEventMode(fmi2Component c) { return no_model_exchange(c, "fmi2EnterEventMode"); }

fmi2Status fmi2NewDiscreteStates(fmi2Component c, fmi2EventInfo *fmi2eventInfo) {
    (void)fmi2eventInfo;
    return no_model_exchange(c, "fmi2NewDiscreteStates");
}

fmi2Status fmi2EnterContinuousTimeMode(fmi2Component c) {
    return no_model_exchange(c, "fmi2EnterContinuousTimeMode");
}

fmi2Status fmi2CompletedIntegratorStep(fmi2Component c, fmi2Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi2Boolean *enterEventMode, fmi2Boolean *terminateSimulation) {
    (void)noSetFMUStatePriorToCurrentPoint; (void)enterEventMode; (void)terminateSimulation;
    return no_model_exchange(c, "fmi2CompletedIntegratorStep");
}

fmi2Status fmi2SetTime(fmi2Component c, fmi2Real time) {
    (void)time;
    return no_model_exchange(c, "fmi2SetTime");
}

fmi2Status fmi2SetContinuousStates(fmi2Component c, const fmi2Real x[], size_t nx) {
    (void)x; (void)nx;
    return no_model_exchange(c, "fmi2SetContinuousStates");
}

fmi2Status fmi2GetDerivatives(fmi2Component c, fmi2Real derivatives[], size_t nx) {
    (void)derivatives; (void)nx;
    return no_model_exchange(c, "fmi2GetDerivatives");
}

fmi2Status fmi2GetEventIndicators(fmi2Component c, fmi2Real eventIndicators[], size_t ni) {
    (void)eventIndicators; (void)ni;
    return no_model_exchange(c, "fmi2GetEventIndicators");
}

fmi2Status fmi2GetContinuousStates(fmi2Component c, fmi2Real x[], size_t nx) {
    (void)x; (void)nx;
    return no_model_exchange(c, "fmi2GetContinuousStates");
}

fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component c, fmi2Real x_nominal[], size_t nx) {
    (void)x_nominal; (void)nx;
    return no_model_exchange(c, "fmi2GetNominalsOfContinuousStates");
}
