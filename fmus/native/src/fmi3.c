/* The FMI 3.0 layer of the upfc-cosim native FMUs (Co-Simulation and Model Exchange): a thin face over the model API
 * (upfc_model.h), beside the FMI 2.0 one (fmi2.c) over the same model code.
 *
 * State machine (FMI 3.0, section 3.2 and 4.2): each function names the states it is allowed in and refuses a call
 * in any other with fmi3Error and a logged reason, leaving the state unchanged. Co-Simulation: Instantiated ->
 * Initialization Mode -> Step Mode (no event mode: hasEventMode="false"; the plant's and the controller's time
 * events are handled inside fmi3DoStep, so eventHandlingNeeded, terminateSimulation and earlyReturn are always
 * false) -> Terminated. Model Exchange: Instantiated -> Initialization Mode -> Event Mode <-> Continuous-Time Mode
 * -> Terminated; the importer integrates the continuous states; the time events (Pm step, fault on and off,
 * reference step) are announced by fmi3UpdateDiscreteStates' nextEventTime. A failure of the model or of a step is
 * fmi3Error with the reason logged and moves the instance to the error state, where only getters, the FMU-state
 * functions, fmi3Terminate, fmi3Reset and fmi3FreeInstance are allowed. Nothing is global and mutable.
 *
 * FMU state: upfc_layer.c's block with the magic "UPFCST3", checked before it is used (another FMU's, an FMI 2.0
 * state, another build's, a truncated, corrupted or impossible one is refused with a logged reason).
 */
#include <float.h>
#include <stddef.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <math.h>
#include "fmi3Functions.h"
#include "upfc_util.h"
#include "config.h"
#include "upfc_layer.c"
#include "upfc_me.c"

enum {
    PH_INSTANTIATED = 1, PH_INIT = 2, PH_STEP = 4, PH_EVENT = 8, PH_CONT = 16, PH_TERMINATED = 32, PH_ERROR = 64
};
#define PH_ANY (PH_INSTANTIATED | PH_INIT | PH_STEP | PH_EVENT | PH_CONT | PH_TERMINATED | PH_ERROR)
#define PH_GET (PH_INIT | PH_STEP | PH_EVENT | PH_CONT | PH_TERMINATED | PH_ERROR)
#define PH_SET (PH_INSTANTIATED | PH_INIT | PH_STEP | PH_EVENT | PH_CONT)
#define PH_ME_GET (PH_INIT | PH_EVENT | PH_CONT | PH_TERMINATED | PH_ERROR)


#define STATE_MAGIC "UPFCST3"

typedef struct {
    fmi3LogMessageCallback logger;
    fmi3InstanceEnvironment env;
    char *name;
    int phase;
    int model_exchange;     /* 1: instantiated for Model Exchange, 0: Co-Simulation */
    unsigned categories;
    double time;            /* s: the last communication point (CS), the time set (ME) */
    ModelLogger lg;
    ModelData *model;
} Instance;

/* ---- logging ----------------------------------------------------------------------------------------------- */

static void instance_log(void *env, ModelStatus status, const char *category, const char *message) {
    Instance *S = (Instance *)env;
    unsigned bit = category_bit(category);
    if (!S->logger || !(S->categories & bit)) return;
    S->logger(S->env, (fmi3Status)status, category, message); /* FMI 3.0: the message is no format string */
}

static fmi3Status fail(Instance *S, int to_error_state, const char *fmt, ...) {
    va_list ap;
    va_start(ap, fmt);
    upfc_vlog(&S->lg, MODEL_ERROR, "logStatusError", fmt, ap);
    va_end(ap);
    if (to_error_state) S->phase = PH_ERROR;
    return fmi3Error;
}

static const char *phase_name(int phase) {
    switch (phase) {
    case PH_INSTANTIATED: return "Instantiated";
    case PH_INIT: return "Initialization Mode";
    case PH_STEP: return "Step Mode";
    case PH_EVENT: return "Event Mode";
    case PH_CONT: return "Continuous-Time Mode";
    case PH_TERMINATED: return "Terminated";
    default: return "error";
    }
}

static int refused(Instance *S, int allowed, const char *function) {
    if (S->phase & allowed) return 0;
    fail(S, 0, "%s: not allowed in the %s state (illegal call sequence)", function, phase_name(S->phase));
    return 1;
}

static fmi3Status model_result(Instance *S, ModelStatus st) {
    if (st == MODEL_ERROR) { S->phase = PH_ERROR; return fmi3Error; }
    return st == MODEL_WARNING ? fmi3Warning : fmi3OK;
}

#define BEGIN_IN(F, ALLOWED, INTERFACE) \
    Instance *S = (Instance *)instance; \
    if (!S) return fmi3Error; \
    if ((INTERFACE) >= 0 && wrong_interface(S, INTERFACE, F)) return fmi3Error; \
    if (refused(S, ALLOWED, F)) return fmi3Error
#define BEGIN(F, ALLOWED) BEGIN_IN(F, ALLOWED, -1)

/* A Co-Simulation-only or Model-Exchange-only function called on the other interface type. */
static int wrong_interface(Instance *S, int model_exchange, const char *function) {
    if (S->model_exchange == model_exchange) return 0;
    fail(S, 0, "%s: a %s function, but this instance was instantiated for %s", function,
         model_exchange ? "Model Exchange" : "Co-Simulation", S->model_exchange ? "Model Exchange" : "Co-Simulation");
    return 1;
}

#define BEGIN_ME(F, ALLOWED) BEGIN_IN(F, ALLOWED, 1)
#define BEGIN_CS(F, ALLOWED) BEGIN_IN(F, ALLOWED, 0)

/* ---- common functions -------------------------------------------------------------------------------------- */

const char *fmi3GetVersion(void) { return fmi3Version; }

fmi3Status fmi3SetDebugLogging(fmi3Instance instance, fmi3Boolean loggingOn, size_t nCategories,
                               const fmi3String categories[]) {
    BEGIN("fmi3SetDebugLogging", PH_ANY);
    return set_categories(&S->lg, "fmi3SetDebugLogging", loggingOn, nCategories, categories, &S->categories)
        ? fmi3Error : fmi3OK;
}

static Instance *instantiate(const char *function, fmi3String instanceName, fmi3String instantiationToken,
                             fmi3Boolean loggingOn, fmi3InstanceEnvironment env, fmi3LogMessageCallback logMessage,
                             int model_exchange) {
    Instance tmp, *S;
    size_t n;
    if (!logMessage) return NULL; /* no way to report anything */
    memset(&tmp, 0, sizeof tmp);
    tmp.logger = logMessage;
    tmp.env = env;
    tmp.name = (char *)(instanceName ? instanceName : "?");
    tmp.categories = CAT_ERROR | CAT_WARNING | (loggingOn ? CAT_EVENTS : 0u);
    tmp.lg.fn = instance_log;
    tmp.lg.env = &tmp;
    if (!instanceName || !instanceName[0]) {
        fail(&tmp, 0, "%s: the instance name is missing: expected a non-empty string", function);
        return NULL;
    }
    if (!instantiationToken || strcmp(instantiationToken, MODEL_GUID) != 0) {
        fail(&tmp, 0, "%s: instantiationToken %s does not match this binary's %s (%s %s): expected the token of the "
             "modelDescription.xml shipped with it", function, instantiationToken ? instantiationToken : "(null)",
             MODEL_GUID, MODEL_IDENTIFIER, MODEL_VERSION);
        return NULL;
    }
    S = (Instance *)calloc(1, sizeof(Instance));
    if (!S) { fail(&tmp, 0, "%s: out of memory", function); return NULL; }
    *S = tmp;
    S->lg.env = S;
    n = strlen(instanceName);
    S->name = (char *)calloc(1, n + 1);
    S->model = (ModelData *)calloc(1, model_data_size());
    if (!S->name || !S->model) {
        fail(S, 0, "%s: out of memory", function);
        free(S->model);
        free(S->name);
        free(S);
        return NULL;
    }
    memcpy(S->name, instanceName, n + 1);
    model_reset(S->model);
    S->phase = PH_INSTANTIATED;
    S->model_exchange = model_exchange;
    return S;
}

fmi3Instance fmi3InstantiateModelExchange(fmi3String instanceName, fmi3String instantiationToken,
                                          fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                          fmi3InstanceEnvironment instanceEnvironment,
                                          fmi3LogMessageCallback logMessage) {
    (void)resourcePath; (void)visible;
    return instantiate("fmi3InstantiateModelExchange", instanceName, instantiationToken, loggingOn,
                       instanceEnvironment, logMessage, 1);
}

fmi3Instance fmi3InstantiateCoSimulation(fmi3String instanceName, fmi3String instantiationToken,
                                         fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                         fmi3Boolean eventModeUsed, fmi3Boolean earlyReturnAllowed,
                                         const fmi3ValueReference requiredIntermediateVariables[],
                                         size_t nRequiredIntermediateVariables,
                                         fmi3InstanceEnvironment instanceEnvironment,
                                         fmi3LogMessageCallback logMessage,
                                         fmi3IntermediateUpdateCallback intermediateUpdate) {
    Instance *S;
    (void)resourcePath; (void)visible; (void)earlyReturnAllowed; (void)requiredIntermediateVariables;
    (void)intermediateUpdate;
    S = instantiate("fmi3InstantiateCoSimulation", instanceName, instantiationToken, loggingOn, instanceEnvironment,
                    logMessage, 0);
    if (S && (eventModeUsed || nRequiredIntermediateVariables > 0)) {
        fail(S, 0, "fmi3InstantiateCoSimulation: %s has no event mode and no intermediate update "
             "(hasEventMode=false, providesIntermediateUpdate=false): eventModeUsed=%d, %u intermediate variables",
             MODEL_IDENTIFIER, eventModeUsed ? 1 : 0, (unsigned)nRequiredIntermediateVariables);
        free(S->model); free(S->name); free(S);
        return NULL;
    }
    return S;
}

fmi3Instance fmi3InstantiateScheduledExecution(fmi3String instanceName, fmi3String instantiationToken,
                                               fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                               fmi3InstanceEnvironment instanceEnvironment,
                                               fmi3LogMessageCallback logMessage, fmi3ClockUpdateCallback clockUpdate,
                                               fmi3LockPreemptionCallback lockPreemption,
                                               fmi3UnlockPreemptionCallback unlockPreemption) {
    (void)resourcePath; (void)visible; (void)clockUpdate; (void)lockPreemption; (void)unlockPreemption;
    if (logMessage) {
        Instance tmp;
        memset(&tmp, 0, sizeof tmp);
        tmp.logger = logMessage; tmp.env = instanceEnvironment;
        tmp.name = (char *)(instanceName ? instanceName : "?");
        tmp.categories = CAT_ALL;
        tmp.lg.fn = instance_log; tmp.lg.env = &tmp;
        (void)instantiationToken; (void)loggingOn;
        fail(&tmp, 0, "fmi3InstantiateScheduledExecution: %s supports Co-Simulation and Model Exchange, not "
             "Scheduled Execution", MODEL_IDENTIFIER);
    }
    return NULL;
}

void fmi3FreeInstance(fmi3Instance instance) {
    Instance *S = (Instance *)instance;
    if (!S) return;
    free(S->model);
    free(S->name);
    free(S);
}

fmi3Status fmi3EnterInitializationMode(fmi3Instance instance, fmi3Boolean toleranceDefined, fmi3Float64 tolerance,
                                       fmi3Float64 startTime, fmi3Boolean stopTimeDefined, fmi3Float64 stopTime) {
    BEGIN("fmi3EnterInitializationMode", PH_INSTANTIATED);
    (void)toleranceDefined; (void)tolerance;
    if (!upfc_isfinite(startTime))
        return fail(S, 1, "fmi3EnterInitializationMode: startTime=%g: expected a finite number of seconds", startTime);
    if (stopTimeDefined && !(stopTime >= startTime))
        return fail(S, 1, "fmi3EnterInitializationMode: stopTime=%.17g before startTime=%.17g", stopTime, startTime);
    S->time = startTime;
    S->phase = PH_INIT;
    return fmi3OK;
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance instance) {
    fmi3Status st;
    double next;
    BEGIN("fmi3ExitInitializationMode", PH_INIT);
    st = model_result(S, model_start(S->model, S->time, &S->lg));
    if (st == fmi3Error) return st;
    model_event_update(S->model, S->time, &next); /* the discrete values from the start time on */
    S->phase = S->model_exchange ? PH_EVENT : PH_STEP;
    return st;
}

fmi3Status fmi3Terminate(fmi3Instance instance) {
    BEGIN("fmi3Terminate", PH_STEP | PH_EVENT | PH_CONT | PH_ERROR);
    S->phase = PH_TERMINATED;
    return fmi3OK;
}

fmi3Status fmi3Reset(fmi3Instance instance) {
    BEGIN("fmi3Reset", PH_ANY);
    model_reset(S->model);
    S->time = 0.0;
    S->phase = PH_INSTANTIATED;
    return fmi3OK;
}

/* ---- getters and setters ----------------------------------------------------------------------------------- */

static const char *const TYPE_NAMES[] = {"Float64", "Int32", "Boolean", "String"};

static int bad_variable(Instance *S, const char *function, fmi3ValueReference vr, ModelVarType type,
                        const ModelVariable **var) {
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

static fmi3Status ready_for_outputs(Instance *S) {
    if (S->phase == PH_INIT) return model_result(S, model_configure(S->model, S->time, &S->lg));
    return fmi3OK;
}

/* Array arguments: non-NULL when used, and one value per value reference (every variable is a scalar). */
static int bad_arrays(Instance *S, const char *function, const void *vr, size_t nvr, const void *values,
                      size_t nValues) {
    if (nvr > 0 && (!vr || !values)) {
        fail(S, 0, "%s: NULL array with nValueReferences=%u", function, (unsigned)nvr);
        return 1;
    }
    if (nValues != nvr) {
        fail(S, 0, "%s: nValues=%u for %u value references: every variable is a scalar", function,
             (unsigned)nValues, (unsigned)nvr);
        return 1;
    }
    return 0;
}

#define CHECK_ARRAYS(F) if (bad_arrays(S, F, valueReferences, nValueReferences, values, nValues)) return fmi3Error

fmi3Status fmi3GetFloat64(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                          fmi3Float64 values[], size_t nValues) {
    size_t i;
    const ModelVariable *var;
    BEGIN("fmi3GetFloat64", PH_GET);
    CHECK_ARRAYS("fmi3GetFloat64");
    for (i = 0; i < nValueReferences; i++) {
        if (bad_variable(S, "fmi3GetFloat64", valueReferences[i], VT_REAL, &var)) return fmi3Error;
        if (valueReferences[i] == VR_time) { values[i] = S->time; continue; } /* the independent variable (s) */
        if ((var->causality == CA_OUTPUT || var->causality == CA_LOCAL) && ready_for_outputs(S) == fmi3Error)
            return fmi3Error;
        if (upfc_get_real(S->model, valueReferences[i], &values[i], &S->lg) != MODEL_OK)
            return model_result(S, MODEL_ERROR);
    }
    return fmi3OK;
}

fmi3Status fmi3GetInt32(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                        fmi3Int32 values[], size_t nValues) {
    size_t i;
    const ModelVariable *var;
    BEGIN("fmi3GetInt32", PH_GET);
    CHECK_ARRAYS("fmi3GetInt32");
    for (i = 0; i < nValueReferences; i++) {
        int v = 0;
        if (bad_variable(S, "fmi3GetInt32", valueReferences[i], VT_INTEGER, &var)) return fmi3Error;
        if (model_get_integer(S->model, valueReferences[i], &v, &S->lg) != MODEL_OK)
            return model_result(S, MODEL_ERROR);
        values[i] = (fmi3Int32)v;
    }
    return fmi3OK;
}

fmi3Status fmi3GetBoolean(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                          fmi3Boolean values[], size_t nValues) {
    size_t i;
    const ModelVariable *var;
    BEGIN("fmi3GetBoolean", PH_GET);
    CHECK_ARRAYS("fmi3GetBoolean");
    for (i = 0; i < nValueReferences; i++) {
        int v = 0;
        if (bad_variable(S, "fmi3GetBoolean", valueReferences[i], VT_BOOLEAN, &var)) return fmi3Error;
        if (model_get_integer(S->model, valueReferences[i], &v, &S->lg) != MODEL_OK)
            return model_result(S, MODEL_ERROR);
        values[i] = v ? fmi3True : fmi3False;
    }
    return fmi3OK;
}

fmi3Status fmi3GetString(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                         fmi3String values[], size_t nValues) {
    size_t i;
    const ModelVariable *var;
    BEGIN("fmi3GetString", PH_GET);
    CHECK_ARRAYS("fmi3GetString");
    for (i = 0; i < nValueReferences; i++) {
        if (bad_variable(S, "fmi3GetString", valueReferences[i], VT_STRING, &var)) return fmi3Error;
        if (model_get_string(S->model, valueReferences[i], &values[i], &S->lg) != MODEL_OK)
            return model_result(S, MODEL_ERROR);
    }
    return fmi3OK;
}

fmi3Status fmi3SetFloat64(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                          const fmi3Float64 values[], size_t nValues) {
    size_t i;
    const ModelVariable *var;
    BEGIN("fmi3SetFloat64", PH_SET);
    CHECK_ARRAYS("fmi3SetFloat64");
    for (i = 0; i < nValueReferences; i++) {
        if (bad_variable(S, "fmi3SetFloat64", valueReferences[i], VT_REAL, &var)
            || not_settable(S, "fmi3SetFloat64", var))
            return fmi3Error;
        if (model_set_real(S->model, valueReferences[i], values[i], &S->lg) != MODEL_OK)
            return model_result(S, MODEL_ERROR);
    }
    return fmi3OK;
}

fmi3Status fmi3SetInt32(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                        const fmi3Int32 values[], size_t nValues) {
    size_t i;
    const ModelVariable *var;
    BEGIN("fmi3SetInt32", PH_SET);
    CHECK_ARRAYS("fmi3SetInt32");
    for (i = 0; i < nValueReferences; i++) {
        if (bad_variable(S, "fmi3SetInt32", valueReferences[i], VT_INTEGER, &var)
            || not_settable(S, "fmi3SetInt32", var))
            return fmi3Error;
        if (model_set_integer(S->model, valueReferences[i], (int)values[i], &S->lg) != MODEL_OK)
            return model_result(S, MODEL_ERROR);
    }
    return fmi3OK;
}

fmi3Status fmi3SetBoolean(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                          const fmi3Boolean values[], size_t nValues) {
    size_t i;
    const ModelVariable *var;
    BEGIN("fmi3SetBoolean", PH_SET);
    CHECK_ARRAYS("fmi3SetBoolean");
    for (i = 0; i < nValueReferences; i++) {
        if (bad_variable(S, "fmi3SetBoolean", valueReferences[i], VT_BOOLEAN, &var)
            || not_settable(S, "fmi3SetBoolean", var))
            return fmi3Error;
        if (model_set_integer(S->model, valueReferences[i], values[i] ? 1 : 0, &S->lg) != MODEL_OK)
            return model_result(S, MODEL_ERROR);
    }
    return fmi3OK;
}

fmi3Status fmi3SetString(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                         const fmi3String values[], size_t nValues) {
    size_t i;
    const ModelVariable *var;
    BEGIN("fmi3SetString", PH_SET);
    CHECK_ARRAYS("fmi3SetString");
    for (i = 0; i < nValueReferences; i++) {
        if (bad_variable(S, "fmi3SetString", valueReferences[i], VT_STRING, &var)
            || not_settable(S, "fmi3SetString", var))
            return fmi3Error;
        if (!values[i]) return fail(S, 0, "fmi3SetString: NULL value for %s", var->name);
        if (model_set_string(S->model, valueReferences[i], values[i], &S->lg) != MODEL_OK)
            return model_result(S, MODEL_ERROR);
    }
    return fmi3OK;
}

/* The types this FMU has no variable of: any value reference is an error naming its variable's real type. */
static fmi3Status no_variable_of_type(fmi3Instance instance, const char *function, const char *type,
                                      const fmi3ValueReference vr[], size_t nvr) {
    const ModelVariable *var;
    BEGIN(function, PH_ANY);
    if (nvr == 0) return fmi3OK;
    if (!vr) return fail(S, 0, "%s: NULL array with nValueReferences=%u", function, (unsigned)nvr);
    var = model_variable(vr[0]);
    if (!var) return fail(S, 0, "%s: unknown value reference %u", function, (unsigned)vr[0]);
    return fail(S, 0, "%s: variable %s (value reference %u) is a %s, not a %s", function, var->name,
                (unsigned)vr[0], TYPE_NAMES[var->type], type);
}

#define NO_TYPE(NAME, TYPE, CTYPE, CONST) \
    fmi3Status NAME(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, \
                    CONST CTYPE values[], size_t nValues) { \
        (void)values; (void)nValues; \
        return no_variable_of_type(instance, #NAME, TYPE, valueReferences, nValueReferences); \
    }

NO_TYPE(fmi3GetFloat32, "Float32", fmi3Float32, )
NO_TYPE(fmi3GetInt8, "Int8", fmi3Int8, )
NO_TYPE(fmi3GetUInt8, "UInt8", fmi3UInt8, )
NO_TYPE(fmi3GetInt16, "Int16", fmi3Int16, )
NO_TYPE(fmi3GetUInt16, "UInt16", fmi3UInt16, )
NO_TYPE(fmi3GetUInt32, "UInt32", fmi3UInt32, )
NO_TYPE(fmi3GetInt64, "Int64", fmi3Int64, )
NO_TYPE(fmi3GetUInt64, "UInt64", fmi3UInt64, )
NO_TYPE(fmi3SetFloat32, "Float32", fmi3Float32, const)
NO_TYPE(fmi3SetInt8, "Int8", fmi3Int8, const)
NO_TYPE(fmi3SetUInt8, "UInt8", fmi3UInt8, const)
NO_TYPE(fmi3SetInt16, "Int16", fmi3Int16, const)
NO_TYPE(fmi3SetUInt16, "UInt16", fmi3UInt16, const)
NO_TYPE(fmi3SetUInt32, "UInt32", fmi3UInt32, const)
NO_TYPE(fmi3SetInt64, "Int64", fmi3Int64, const)
NO_TYPE(fmi3SetUInt64, "UInt64", fmi3UInt64, const)

fmi3Status fmi3GetBinary(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                         size_t valueSizes[], fmi3Binary values[], size_t nValues) {
    (void)valueSizes; (void)values; (void)nValues;
    return no_variable_of_type(instance, "fmi3GetBinary", "Binary", valueReferences, nValueReferences);
}

fmi3Status fmi3SetBinary(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                         const size_t valueSizes[], const fmi3Binary values[], size_t nValues) {
    (void)valueSizes; (void)values; (void)nValues;
    return no_variable_of_type(instance, "fmi3SetBinary", "Binary", valueReferences, nValueReferences);
}

fmi3Status fmi3GetClock(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                        fmi3Clock values[]) {
    (void)values;
    return no_variable_of_type(instance, "fmi3GetClock", "Clock", valueReferences, nValueReferences);
}

fmi3Status fmi3SetClock(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                        const fmi3Clock values[]) {
    (void)values;
    return no_variable_of_type(instance, "fmi3SetClock", "Clock", valueReferences, nValueReferences);
}

/* ---- functions this FMU does not provide (its modelDescription says so) ------------------------------------ */

static fmi3Status not_provided(fmi3Instance instance, const char *function, const char *why) {
    BEGIN(function, PH_ANY);
    return fail(S, 0, "%s: not provided by %s (%s)", function, MODEL_IDENTIFIER, why);
}

fmi3Status fmi3GetNumberOfVariableDependencies(fmi3Instance instance, fmi3ValueReference valueReference,
                                               size_t *nDependencies) {
    (void)valueReference; (void)nDependencies;
    return not_provided(instance, "fmi3GetNumberOfVariableDependencies", "the ModelStructure lists them");
}

fmi3Status fmi3GetVariableDependencies(fmi3Instance instance, fmi3ValueReference dependent,
                                       size_t elementIndicesOfDependent[], fmi3ValueReference independents[],
                                       size_t elementIndicesOfIndependents[], fmi3DependencyKind dependencyKinds[],
                                       size_t nDependencies) {
    (void)dependent; (void)elementIndicesOfDependent; (void)independents; (void)elementIndicesOfIndependents;
    (void)dependencyKinds; (void)nDependencies;
    return not_provided(instance, "fmi3GetVariableDependencies", "the ModelStructure lists them");
}

fmi3Status fmi3GetDirectionalDerivative(fmi3Instance instance, const fmi3ValueReference unknowns[], size_t nUnknowns,
                                        const fmi3ValueReference knowns[], size_t nKnowns, const fmi3Float64 seed[],
                                        size_t nSeed, fmi3Float64 sensitivity[], size_t nSensitivity) {
    (void)unknowns; (void)nUnknowns; (void)knowns; (void)nKnowns; (void)seed; (void)nSeed; (void)sensitivity;
    (void)nSensitivity;
    return not_provided(instance, "fmi3GetDirectionalDerivative", "providesDirectionalDerivatives=false");
}

fmi3Status fmi3GetAdjointDerivative(fmi3Instance instance, const fmi3ValueReference unknowns[], size_t nUnknowns,
                                    const fmi3ValueReference knowns[], size_t nKnowns, const fmi3Float64 seed[],
                                    size_t nSeed, fmi3Float64 sensitivity[], size_t nSensitivity) {
    (void)unknowns; (void)nUnknowns; (void)knowns; (void)nKnowns; (void)seed; (void)nSeed; (void)sensitivity;
    (void)nSensitivity;
    return not_provided(instance, "fmi3GetAdjointDerivative", "providesAdjointDerivatives=false");
}

fmi3Status fmi3EnterConfigurationMode(fmi3Instance instance) {
    return not_provided(instance, "fmi3EnterConfigurationMode", "no structural parameters");
}

fmi3Status fmi3ExitConfigurationMode(fmi3Instance instance) {
    return not_provided(instance, "fmi3ExitConfigurationMode", "no structural parameters");
}

#define NO_CLOCKS "no clocks"

fmi3Status fmi3GetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                  size_t nValueReferences, fmi3Float64 intervals[],
                                  fmi3IntervalQualifier qualifiers[]) {
    (void)valueReferences; (void)nValueReferences; (void)intervals; (void)qualifiers;
    return not_provided(instance, "fmi3GetIntervalDecimal", NO_CLOCKS);
}

fmi3Status fmi3GetIntervalFraction(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                   size_t nValueReferences, fmi3UInt64 counters[], fmi3UInt64 resolutions[],
                                   fmi3IntervalQualifier qualifiers[]) {
    (void)valueReferences; (void)nValueReferences; (void)counters; (void)resolutions; (void)qualifiers;
    return not_provided(instance, "fmi3GetIntervalFraction", NO_CLOCKS);
}

fmi3Status fmi3GetShiftDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                               size_t nValueReferences, fmi3Float64 shifts[]) {
    (void)valueReferences; (void)nValueReferences; (void)shifts;
    return not_provided(instance, "fmi3GetShiftDecimal", NO_CLOCKS);
}

fmi3Status fmi3GetShiftFraction(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                size_t nValueReferences, fmi3UInt64 counters[], fmi3UInt64 resolutions[]) {
    (void)valueReferences; (void)nValueReferences; (void)counters; (void)resolutions;
    return not_provided(instance, "fmi3GetShiftFraction", NO_CLOCKS);
}

fmi3Status fmi3SetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                  size_t nValueReferences, const fmi3Float64 intervals[]) {
    (void)valueReferences; (void)nValueReferences; (void)intervals;
    return not_provided(instance, "fmi3SetIntervalDecimal", NO_CLOCKS);
}

fmi3Status fmi3SetIntervalFraction(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                   size_t nValueReferences, const fmi3UInt64 counters[],
                                   const fmi3UInt64 resolutions[]) {
    (void)valueReferences; (void)nValueReferences; (void)counters; (void)resolutions;
    return not_provided(instance, "fmi3SetIntervalFraction", NO_CLOCKS);
}

fmi3Status fmi3SetShiftDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                               size_t nValueReferences, const fmi3Float64 shifts[]) {
    (void)valueReferences; (void)nValueReferences; (void)shifts;
    return not_provided(instance, "fmi3SetShiftDecimal", NO_CLOCKS);
}

fmi3Status fmi3SetShiftFraction(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                size_t nValueReferences, const fmi3UInt64 counters[],
                                const fmi3UInt64 resolutions[]) {
    (void)valueReferences; (void)nValueReferences; (void)counters; (void)resolutions;
    return not_provided(instance, "fmi3SetShiftFraction", NO_CLOCKS);
}

fmi3Status fmi3EvaluateDiscreteStates(fmi3Instance instance) {
    return not_provided(instance, "fmi3EvaluateDiscreteStates", NO_CLOCKS);
}

fmi3Status fmi3ActivateModelPartition(fmi3Instance instance, fmi3ValueReference clockReference,
                                      fmi3Float64 activationTime) {
    (void)clockReference; (void)activationTime;
    return not_provided(instance, "fmi3ActivateModelPartition", "no Scheduled Execution");
}

fmi3Status fmi3EnterStepMode(fmi3Instance instance) {
    return not_provided(instance, "fmi3EnterStepMode", "hasEventMode=false: Co-Simulation is always in Step Mode");
}

fmi3Status fmi3GetOutputDerivatives(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                    size_t nValueReferences, const fmi3Int32 orders[], fmi3Float64 values[],
                                    size_t nValues) {
    (void)valueReferences; (void)nValueReferences; (void)orders; (void)values; (void)nValues;
    return not_provided(instance, "fmi3GetOutputDerivatives", "maxOutputDerivativeOrder=0");
}

/* ---- FMU state --------------------------------------------------------------------------------------------- */

static int valid_phase(int phase) {
    return phase == PH_INSTANTIATED || phase == PH_INIT || phase == PH_STEP || phase == PH_EVENT
        || phase == PH_CONT || phase == PH_TERMINATED || phase == PH_ERROR;
}

/* A phase a state of this instance may hold: a Co-Simulation instance is never in an ME mode, and a Model Exchange
 * one never in Step Mode. */
static int state_phase_ok(void *ctx, int phase) {
    const Instance *S = (const Instance *)ctx;
    return valid_phase(phase) && !(phase & (S->model_exchange ? PH_STEP : PH_EVENT | PH_CONT));
}

/* A state in a Co-Simulation-only phase handed to a Model Exchange instance, or the reverse: the state's interface
 * (and this instance's in *mine), else NULL. */
static const char *state_other_interface(void *ctx, int phase, const char **mine) {
    const Instance *S = (const Instance *)ctx;
    *mine = S->model_exchange ? "Model Exchange" : "Co-Simulation";
    if (!valid_phase(phase)) return NULL;
    if (S->model_exchange && (phase & (PH_STEP))) return "Co-Simulation";
    if (!S->model_exchange && (phase & (PH_EVENT | PH_CONT))) return "Model Exchange";
    return NULL;
}

static void *state_allocate(void *ctx, size_t n) { (void)ctx; return calloc(1, n); }
static void state_release(void *ctx, void *p) { (void)ctx; free(p); }

static StateOps state_ops(Instance *S) {
    StateOps ops;
    ops.lg = &S->lg;
    ops.allocate = state_allocate;
    ops.release = state_release;
    ops.ctx = S;
    ops.magic = STATE_MAGIC;
    ops.label = " (FMI 3.0)";
    ops.state_word = "FMUState";
    ops.phase_ok = state_phase_ok;
    ops.other_interface = state_other_interface;
    ops.started_phases = PH_STEP | PH_EVENT | PH_CONT;
    return ops;
}

fmi3Status fmi3GetFMUState(fmi3Instance instance, fmi3FMUState *FMUState) {
    StateOps ops;
    BEGIN("fmi3GetFMUState", PH_ANY);
    if (!FMUState) return fail(S, 0, "fmi3GetFMUState: FMUState is NULL");
    ops = state_ops(S);
    return state_get(&ops, "fmi3GetFMUState", FMUState, S->phase, S->time, S->model) ? fmi3Error : fmi3OK;
}

fmi3Status fmi3SetFMUState(fmi3Instance instance, fmi3FMUState FMUState) {
    StateOps ops;
    BEGIN("fmi3SetFMUState", PH_ANY);
    if (!FMUState) return fail(S, 0, "fmi3SetFMUState: FMUState is NULL");
    ops = state_ops(S);
    return state_set(&ops, "fmi3SetFMUState", FMUState, &S->phase, &S->time, S->model) ? fmi3Error : fmi3OK;
}

fmi3Status fmi3FreeFMUState(fmi3Instance instance, fmi3FMUState *FMUState) {
    BEGIN("fmi3FreeFMUState", PH_ANY);
    if (!FMUState) return fail(S, 0, "fmi3FreeFMUState: FMUState is NULL");
    free(*FMUState);
    *FMUState = NULL;
    return fmi3OK;
}

fmi3Status fmi3SerializedFMUStateSize(fmi3Instance instance, fmi3FMUState FMUState, size_t *size) {
    BEGIN("fmi3SerializedFMUStateSize", PH_ANY);
    if (!FMUState || !size) return fail(S, 0, "fmi3SerializedFMUStateSize: NULL argument");
    *size = state_size();
    return fmi3OK;
}

fmi3Status fmi3SerializeFMUState(fmi3Instance instance, fmi3FMUState FMUState, fmi3Byte serializedState[],
                                 size_t size) {
    StateOps ops;
    BEGIN("fmi3SerializeFMUState", PH_ANY);
    if (!FMUState || !serializedState) return fail(S, 0, "fmi3SerializeFMUState: NULL argument");
    ops = state_ops(S);
    return state_serialize(&ops, "fmi3SerializeFMUState", FMUState, (unsigned char *)serializedState, size)
        ? fmi3Error : fmi3OK;
}

fmi3Status fmi3DeserializeFMUState(fmi3Instance instance, const fmi3Byte serializedState[], size_t size,
                                   fmi3FMUState *FMUState) {
    StateOps ops;
    BEGIN("fmi3DeserializeFMUState", PH_ANY);
    if (!serializedState || !FMUState) return fail(S, 0, "fmi3DeserializeFMUState: NULL argument");
    ops = state_ops(S);
    return state_deserialize(&ops, "fmi3DeserializeFMUState", (const unsigned char *)serializedState, size,
                             FMUState) ? fmi3Error : fmi3OK;
}

/* ---- Co-Simulation ----------------------------------------------------------------------------------------- */

fmi3Status fmi3DoStep(fmi3Instance instance, fmi3Float64 currentCommunicationPoint,
                      fmi3Float64 communicationStepSize, fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                      fmi3Boolean *eventHandlingNeeded, fmi3Boolean *terminateSimulation, fmi3Boolean *earlyReturn,
                      fmi3Float64 *lastSuccessfulTime) {
    double t = currentCommunicationPoint, h = communicationStepSize, next;
    fmi3Status st;
    BEGIN_CS("fmi3DoStep", PH_STEP);
    (void)noSetFMUStatePriorToCurrentPoint;
    if (!eventHandlingNeeded || !terminateSimulation || !earlyReturn || !lastSuccessfulTime)
        return fail(S, 0, "fmi3DoStep: NULL output argument (eventHandlingNeeded, terminateSimulation, earlyReturn, "
                    "lastSuccessfulTime)");
    *eventHandlingNeeded = fmi3False; /* time events are handled inside the step: no event mode */
    *terminateSimulation = fmi3False;
    *earlyReturn = fmi3False;
    *lastSuccessfulTime = S->time;
    if (bad_step(&S->lg, "fmi3DoStep", t, h, S->time)) {
        S->phase = PH_ERROR;
        return fmi3Error;
    }
    st = model_result(S, model_step(S->model, t, h, &S->lg));
    if (st != fmi3Error) {
        S->time = t + h;
        model_event_update(S->model, S->time, &next); /* discrete values (read through der(...)) from t + h on */
        *lastSuccessfulTime = S->time;
    }
    return st;
}

/* ---- Model Exchange ---------------------------------------------------------------------------------------- */

fmi3Status fmi3EnterEventMode(fmi3Instance instance) {
    BEGIN_ME("fmi3EnterEventMode", PH_CONT);
    S->phase = PH_EVENT;
    return fmi3OK;
}

fmi3Status fmi3UpdateDiscreteStates(fmi3Instance instance, fmi3Boolean *discreteStatesNeedUpdate,
                                    fmi3Boolean *terminateSimulation, fmi3Boolean *nominalsOfContinuousStatesChanged,
                                    fmi3Boolean *valuesOfContinuousStatesChanged, fmi3Boolean *nextEventTimeDefined,
                                    fmi3Float64 *nextEventTime) {
    double next = 0.0;
    int defined;
    BEGIN_ME("fmi3UpdateDiscreteStates", PH_EVENT);
    if (!discreteStatesNeedUpdate || !terminateSimulation || !nominalsOfContinuousStatesChanged
        || !valuesOfContinuousStatesChanged || !nextEventTimeDefined || !nextEventTime)
        return fail(S, 0, "fmi3UpdateDiscreteStates: NULL output argument");
    defined = time_event(S->model, &S->lg, S->time, &next);
    *discreteStatesNeedUpdate = fmi3False;
    *terminateSimulation = fmi3False;
    *nominalsOfContinuousStatesChanged = fmi3False;
    *valuesOfContinuousStatesChanged = fmi3False;
    *nextEventTimeDefined = defined ? fmi3True : fmi3False;
    *nextEventTime = defined ? next : 0.0;
    return fmi3OK;
}

fmi3Status fmi3EnterContinuousTimeMode(fmi3Instance instance) {
    BEGIN_ME("fmi3EnterContinuousTimeMode", PH_EVENT);
    S->phase = PH_CONT;
    return fmi3OK;
}

fmi3Status fmi3CompletedIntegratorStep(fmi3Instance instance, fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi3Boolean *enterEventMode, fmi3Boolean *terminateSimulation) {
    BEGIN_ME("fmi3CompletedIntegratorStep", PH_CONT);
    (void)noSetFMUStatePriorToCurrentPoint;
    if (!enterEventMode || !terminateSimulation) return fail(S, 0, "fmi3CompletedIntegratorStep: NULL argument");
    *enterEventMode = fmi3False; /* no state events: every event is a time event */
    *terminateSimulation = fmi3False;
    return fmi3OK;
}

fmi3Status fmi3SetTime(fmi3Instance instance, fmi3Float64 time) {
    BEGIN_ME("fmi3SetTime", PH_EVENT | PH_CONT);
    if (!upfc_isfinite(time)) return fail(S, 0, "fmi3SetTime: time=%g s is not finite", time);
    S->time = time;
    model_set_time(S->model, time);
    return fmi3OK;
}

fmi3Status fmi3SetContinuousStates(fmi3Instance instance, const fmi3Float64 continuousStates[],
                                   size_t nContinuousStates) {
    BEGIN_ME("fmi3SetContinuousStates", PH_CONT);
    if (bad_state_count(&S->lg, "fmi3SetContinuousStates", continuousStates, nContinuousStates)) return fmi3Error;
    /* a non-finite state is refused and leaves the instance as it was: the integrator may retry a smaller step */
    if (model_set_states(S->model, continuousStates, &S->lg) != MODEL_OK) return fmi3Error;
    return fmi3OK;
}

fmi3Status fmi3GetContinuousStateDerivatives(fmi3Instance instance, fmi3Float64 derivatives[],
                                             size_t nContinuousStates) {
    BEGIN_ME("fmi3GetContinuousStateDerivatives", PH_ME_GET);
    if (bad_state_count(&S->lg, "fmi3GetContinuousStateDerivatives", derivatives, nContinuousStates)) return fmi3Error;
    if (ready_for_outputs(S) == fmi3Error) return fmi3Error;
    if (nContinuousStates == 0) return fmi3OK;
    return model_result(S, model_derivatives(S->model, derivatives, &S->lg));
}

fmi3Status fmi3GetEventIndicators(fmi3Instance instance, fmi3Float64 eventIndicators[], size_t nEventIndicators) {
    BEGIN_ME("fmi3GetEventIndicators", PH_ME_GET);
    (void)eventIndicators;
    if (nEventIndicators != 0)
        return fail(S, 0, "fmi3GetEventIndicators: nEventIndicators=%u, but %s has none (only time events)",
                    (unsigned)nEventIndicators, MODEL_IDENTIFIER);
    return fmi3OK;
}

fmi3Status fmi3GetContinuousStates(fmi3Instance instance, fmi3Float64 continuousStates[], size_t nContinuousStates) {
    BEGIN_ME("fmi3GetContinuousStates", PH_ME_GET);
    if (bad_state_count(&S->lg, "fmi3GetContinuousStates", continuousStates, nContinuousStates)) return fmi3Error;
    if (ready_for_outputs(S) == fmi3Error) return fmi3Error;
    if (nContinuousStates > 0) model_get_states(S->model, continuousStates);
    return fmi3OK;
}

fmi3Status fmi3GetNominalsOfContinuousStates(fmi3Instance instance, fmi3Float64 nominals[], size_t nContinuousStates) {
    size_t i;
    BEGIN_ME("fmi3GetNominalsOfContinuousStates", PH_ANY);
    if (bad_state_count(&S->lg, "fmi3GetNominalsOfContinuousStates", nominals, nContinuousStates)) return fmi3Error;
    for (i = 0; i < nContinuousStates; i++) nominals[i] = 1.0; /* pu and rad: order 1 */
    return fmi3OK;
}

fmi3Status fmi3GetNumberOfEventIndicators(fmi3Instance instance, size_t *nEventIndicators) {
    BEGIN_ME("fmi3GetNumberOfEventIndicators", PH_ANY);
    if (!nEventIndicators) return fail(S, 0, "fmi3GetNumberOfEventIndicators: NULL argument");
    *nEventIndicators = 0;
    return fmi3OK;
}

fmi3Status fmi3GetNumberOfContinuousStates(fmi3Instance instance, size_t *nContinuousStates) {
    BEGIN_ME("fmi3GetNumberOfContinuousStates", PH_ANY);
    if (!nContinuousStates) return fail(S, 0, "fmi3GetNumberOfContinuousStates: NULL argument");
    *nContinuousStates = model_n_states();
    return fmi3OK;
}
