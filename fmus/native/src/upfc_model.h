/* The model API of the upfc-cosim native FMUs: free of FMI types, so the FMI 2.0 layer (fmi2.c) and the FMI 3.0
 * layer (fmi3.c) sit side by side over one model (plant_model.c or controller_model.c).
 *
 * Two ways to advance a model: model_step integrates over a communication step itself (Co-Simulation: the plant's
 * RK4 sub-steps, the controller's exact ZOH); under Model Exchange the importer integrates the continuous states
 * from model_derivatives, and the model's time events (the plant's Pm step and fault instants, the controller's
 * reference step) switch its discrete values in model_event_update.
 *
 * A model keeps every piece of its state in one ModelData block without pointers: the FMI layer copies that block
 * for get/set FMU state and serialises its bytes, so a restore is bit-identical, also in another instance.
 * Every function reports a failure as MODEL_ERROR with a one-line reason sent through the ModelLogger.
 */
#ifndef UPFC_MODEL_H
#define UPFC_MODEL_H

#include <stddef.h>

#ifndef UPFC_INTERNAL
#define UPFC_INTERNAL static
#endif

typedef enum { MODEL_OK = 0, MODEL_WARNING = 1, MODEL_ERROR = 3 } ModelStatus;
typedef enum { VT_REAL, VT_INTEGER, VT_BOOLEAN, VT_STRING } ModelVarType;
typedef enum { CA_PARAMETER, CA_INPUT, CA_OUTPUT, CA_LOCAL } ModelCausality; /* CA_LOCAL: Model Exchange's */

/* One variable of the model; its value reference is its index in the table (model_vars.h, generated). */
typedef struct {
    const char *name;
    ModelVarType type;
    ModelCausality causality;
} ModelVariable;

/* Where a model sends its messages: category is "logStatusError", "logStatusWarning" or "logEvents". */
typedef void (*ModelLogFn)(void *env, ModelStatus status, const char *category, const char *message);
typedef struct {
    ModelLogFn fn;
    void *env;
} ModelLogger;

typedef struct ModelData ModelData;

/* Size of the model's data block (allocated, zeroed, by the FMI layer). */
UPFC_INTERNAL size_t model_data_size(void);
/* The variable with value reference vr, or NULL. */
UPFC_INTERNAL const ModelVariable *model_variable(unsigned vr);
/* Defaults of every parameter and input, as right after instantiation. */
UPFC_INTERNAL void model_reset(ModelData *m);

/* Setters store a value (type and causality already checked by the caller); they refuse non-finite inputs. */
UPFC_INTERNAL ModelStatus model_set_real(ModelData *m, unsigned vr, double value, const ModelLogger *lg);
UPFC_INTERNAL ModelStatus model_set_integer(ModelData *m, unsigned vr, int value, const ModelLogger *lg);
UPFC_INTERNAL ModelStatus model_set_string(ModelData *m, unsigned vr, const char *value, const ModelLogger *lg);
/* Getters of parameters and outputs; outputs are computed from the current state and inputs (feed-through). */
UPFC_INTERNAL ModelStatus model_get_real(ModelData *m, unsigned vr, double *value, const ModelLogger *lg);
UPFC_INTERNAL ModelStatus model_get_integer(ModelData *m, unsigned vr, int *value, const ModelLogger *lg);
UPFC_INTERNAL ModelStatus model_get_string(ModelData *m, unsigned vr, const char **value, const ModelLogger *lg);

/* Build the model from the parameters (operating point, matrices) if they changed since the last build, with the
 * state at its initial value at t0 (s). Called for outputs read during initialisation and at its end. */
UPFC_INTERNAL ModelStatus model_configure(ModelData *m, double t0, const ModelLogger *lg);
/* End of initialisation: configure and put the state to its initial value at t0 (s). */
UPFC_INTERNAL ModelStatus model_start(ModelData *m, double t0, const ModelLogger *lg);
/* Advance from t to t + h (s) with the inputs held (zero-order hold); h > 0 checked by the caller. */
UPFC_INTERNAL ModelStatus model_step(ModelData *m, double t, double h, const ModelLogger *lg);
/* Check a data block that comes from outside (a restored FMU state) before it is used: every count, index, flag and
 * option in range, every number the model relies on finite; started: the instance is past initialisation (its model
 * must be built from valid parameters). Reads m only; MODEL_ERROR with the reason when the block is not one the
 * model could have produced. */
UPFC_INTERNAL ModelStatus model_check(const ModelData *m, int started, const ModelLogger *lg);

/* ---- Model Exchange ---------------------------------------------------------------------------------------- */
/* Number of continuous states (the plant: delta rad, dw pu, E'q pu, Efd pu, Vdc pu; a controller: its K's n). */
UPFC_INTERNAL size_t model_n_states(void);
/* The continuous states, in the order above. */
UPFC_INTERNAL void model_get_states(const ModelData *m, double *x);
/* Set the continuous states (refused when one is not finite). */
UPFC_INTERNAL ModelStatus model_set_states(ModelData *m, const double *x, const ModelLogger *lg);
/* Set the model's time (s); the discrete values keep what the last event set. */
UPFC_INTERNAL void model_set_time(ModelData *m, double t);
/* dx/dt (state units per s) at the current time, states and inputs, with the discrete values of the last event. */
UPFC_INTERNAL ModelStatus model_derivatives(ModelData *m, double *dx, const ModelLogger *lg);
/* An event at t (s), also at the end of initialisation: the discrete values (plant: Pm and the fault; controller:
 * the reference) take their values for times after t. Returns 1 and the next time event (s, > t) in *next when
 * there is one, else 0. */
UPFC_INTERNAL int model_event_update(ModelData *m, double t, double *next);

#endif
