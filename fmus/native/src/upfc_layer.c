/* What the FMI 2.0 (fmi2.c) and FMI 3.0 (fmi3.c) layers of the upfc-cosim native FMUs share, free of FMI types:
 * the FMU state block and its functions, log categories, the step checks, Model Exchange's state counts and events.
 * Each reports a refusal through a ModelLogger; the layer turns it into its own status.
 *
 * The FMU state: one block, in memory and serialised alike: a header naming the FMU (FMI version in the magic,
 * model identifier, GUID / instantiation token, version), the instance's phase and time (s), then the model's
 * pointer-free data block (upfc_model.h); an FNV-1a checksum over the whole block. The layout is the binary's own:
 * a state moves between instances and processes of one build, not between platforms. Needs config.h
 * (MODEL_IDENTIFIER, MODEL_GUID, MODEL_VERSION) and the model API included before it.
 */
#include <stddef.h>
#include <float.h>
#include <math.h>
#include <stdio.h>
#include <string.h>

#define STATE_LAYOUT 2u

typedef struct {
    char magic[8];              /* "UPFCST2" (FMI 2.0) or "UPFCST3" (FMI 3.0) */
    uint64_t checksum;          /* FNV-1a (64 bit) of the whole block, these 8 bytes counted as zero */
    char identifier[64];        /* MODEL_IDENTIFIER */
    char guid[48];              /* MODEL_GUID */
    char version[32];           /* MODEL_VERSION */
    unsigned layout;            /* STATE_LAYOUT */
    unsigned model_size;        /* model_data_size() */
    int phase;                  /* the instance's phase (one bit of the layer's phases) */
    int reserved;               /* zero */
    double time;                /* the instance's time (s) */
    /* followed by model_size bytes of model data */
} FmuState;

static size_t state_size(void) { return sizeof(FmuState) + model_data_size(); }

static uint64_t state_checksum(const unsigned char *block, size_t size) {
    static const unsigned char zero[sizeof(uint64_t)] = {0};
    const size_t at = offsetof(FmuState, checksum), after = at + sizeof(uint64_t);
    uint64_t h = upfc_fnv1a(block, at, UPFC_FNV_BASIS);
    h = upfc_fnv1a(zero, sizeof zero, h);
    return upfc_fnv1a(block + after, size - after, h);
}

/* Fill st (state_size() bytes) with the instance's phase, time and model data, and its checksum. */
static void state_write(FmuState *st, const char *magic, int phase, double time, const ModelData *model) {
    memset(st, 0, sizeof *st);
    memcpy(st->magic, magic, strlen(magic) + 1);
    strncpy(st->identifier, MODEL_IDENTIFIER, sizeof st->identifier - 1);
    strncpy(st->guid, MODEL_GUID, sizeof st->guid - 1);
    strncpy(st->version, MODEL_VERSION, sizeof st->version - 1);
    st->layout = STATE_LAYOUT;
    st->model_size = (unsigned)model_data_size();
    st->phase = phase;
    st->time = time;
    memcpy(st + 1, model, model_data_size());
    st->checksum = state_checksum((const unsigned char *)st, state_size());
}

/* 0 when the size bytes at block (any alignment) are a state of this FMU and FMI version (magic) as far as its
 * header tells: identity, size and checksum; else 1, with the reason sent to lg. */
static int state_bad_header(const ModelLogger *lg, const char *magic, const unsigned char *block, size_t size) {
    static const char *const MAGICS[2] = {"UPFCST2", "UPFCST3"};
    static const char *const VERSIONS[2] = {"FMI 2.0", "FMI 3.0"};
    FmuState h;
    int k;
    if (size < sizeof h) {
        upfc_error(lg, "%u bytes are no upfc-cosim FMU state (expected %u)", (unsigned)size, (unsigned)state_size());
        return 1;
    }
    memcpy(&h, block, sizeof h);
    h.magic[sizeof h.magic - 1] = '\0';
    h.identifier[sizeof h.identifier - 1] = h.guid[sizeof h.guid - 1] = h.version[sizeof h.version - 1] = '\0';
    if (strcmp(h.magic, magic) != 0) {
        for (k = 0; k < 2; k++) {
            if (strcmp(h.magic, MAGICS[k]) == 0) {
                upfc_error(lg, "it is an %s state (of %s %s), not one of this %s FMU", VERSIONS[k], h.identifier,
                           h.version, VERSIONS[1 - k]);
                return 1;
            }
        }
        upfc_error(lg, "not an upfc-cosim FMU state (no header)");
        return 1;
    }
    if (strcmp(h.identifier, MODEL_IDENTIFIER) != 0) {
        upfc_error(lg, "it is a state of FMU %s %s, not of %s", h.identifier, h.version, MODEL_IDENTIFIER);
        return 1;
    }
    if (strcmp(h.guid, MODEL_GUID) != 0 || h.layout != STATE_LAYOUT || h.model_size != model_data_size()) {
        upfc_error(lg, "it is a state of another build of %s (GUID %s, version %s, layout %u, %u bytes of model "
                   "data; this one is %s, %s, layout %u, %u bytes)", MODEL_IDENTIFIER, h.guid, h.version, h.layout,
                   h.model_size, MODEL_GUID, MODEL_VERSION, STATE_LAYOUT, (unsigned)model_data_size());
        return 1;
    }
    if (size != state_size()) {
        upfc_error(lg, "%u bytes, expected %u (truncated or extended)", (unsigned)size, (unsigned)state_size());
        return 1;
    }
    if (state_checksum(block, size) != h.checksum) {
        upfc_error(lg, "corrupt: its checksum does not match its content");
        return 1;
    }
    return 0;
}

/* 0 when the content of a state whose header passed (aligned: one of ours) is one the instance could have been in:
 * phase_ok (the layer's phases), time finite, the model data accepted by model_check; else 1 (reason to lg). */
static int state_bad_content(const ModelLogger *lg, const FmuState *st, int phase_ok, int started) {
    if (!phase_ok || st->reserved != 0 || !upfc_isfinite(st->time)) {
        upfc_error(lg, "phase %d or time %g out of range", st->phase, st->time);
        return 1;
    }
    return model_check((const ModelData *)(const void *)(st + 1), started, lg) != MODEL_OK;
}

/* ---- the FMU-state functions of both layers, free of FMI types ---------------------------------------------- */

/* What a layer tells the state functions: its logger, its memory functions, its magic and label, and which phases
 * a state of this instance may hold and which of them are past initialisation. */
typedef struct {
    const ModelLogger *lg;
    void *(*allocate)(void *ctx, size_t n);     /* zeroed memory, or NULL */
    void (*release)(void *ctx, void *p);
    void *ctx;
    const char *magic;                          /* "UPFCST2" or "UPFCST3" */
    const char *label;                          /* appended to the FMU's name in a refusal: "" or " (FMI 3.0)" */
    const char *state_word;                     /* "FMUstate" (FMI 2.0) or "FMUState" (FMI 3.0) */
    int (*phase_ok)(void *ctx, int phase);
    /* The interface ("Co-Simulation" or "Model Exchange") of a state whose phase belongs only to the other
     * interface than this instance's, else NULL; *mine: this instance's. */
    const char *(*other_interface)(void *ctx, int phase, const char **mine);
    int started_phases;                         /* the phase bits past initialisation */
} StateOps;

typedef struct {
    const StateOps *ops;
    const char *function;
} StateCheck;

/* Messages of the checks: "<function>: state refused by <FMU><label>: <reason>". */
static void state_check_log(void *env, ModelStatus status, const char *category, const char *message) {
    const StateCheck *c = (const StateCheck *)env;
    char buf[1400];
    snprintf(buf, sizeof buf, "%s: state refused by %s%s: %s", c->function, MODEL_IDENTIFIER, c->ops->label, message);
    c->ops->lg->fn(c->ops->lg->env, status, category, buf);
}

static int state_refused_header(const StateOps *ops, const char *function, const void *block, size_t size) {
    StateCheck c;
    ModelLogger lg;
    c.ops = ops; c.function = function;
    lg.fn = state_check_log; lg.env = &c;
    return state_bad_header(&lg, ops->magic, (const unsigned char *)block, size);
}

static int state_refused_content(const StateOps *ops, const char *function, const FmuState *st) {
    StateCheck c;
    ModelLogger lg;
    c.ops = ops; c.function = function;
    lg.fn = state_check_log; lg.env = &c;
    if (st->reserved == 0) {
        const char *mine = "";
        const char *theirs = ops->other_interface(ops->ctx, st->phase, &mine);
        if (theirs) {
            upfc_error(&lg, "a %s state, but this instance was instantiated for %s", theirs, mine);
            return 1;
        }
    }
    return state_bad_content(&lg, st, ops->phase_ok(ops->ctx, st->phase), (st->phase & ops->started_phases) != 0);
}

/* Get the instance's state into *state (allocated when NULL, else checked as one of ours first); 1 on refusal. */
static int state_get(const StateOps *ops, const char *function, void **state, int phase, double time,
                     const ModelData *model) {
    char what[160];
    FmuState *st = (FmuState *)*state;
    if (!st) {
        st = (FmuState *)ops->allocate(ops->ctx, state_size());
        if (!st) { upfc_error(ops->lg, "%s: out of memory", function); return 1; }
    } else {
        snprintf(what, sizeof what, "%s (the *%s to overwrite)", function, ops->state_word);
        if (state_refused_header(ops, what, st, state_size())) return 1;
    }
    state_write(st, ops->magic, phase, time, model);
    *state = st;
    return 0;
}

/* Restore a state into (phase, time, model) once its header and content pass; 1 on refusal (nothing changed). */
static int state_set(const StateOps *ops, const char *function, const void *state, int *phase, double *time,
                     ModelData *model) {
    const FmuState *st = (const FmuState *)state;
    /* identity first: the block is read past its header (checksum) only when it names this FMU and its size */
    if (state_refused_header(ops, function, st, state_size()) || state_refused_content(ops, function, st)) return 1;
    *phase = st->phase;
    *time = st->time;
    memcpy(model, st + 1, model_data_size());
    return 0;
}

static int state_serialize(const StateOps *ops, const char *function, const void *state, unsigned char *buffer,
                           size_t size) {
    if (state_refused_header(ops, function, state, state_size())) return 1;
    if (size < state_size()) {
        upfc_error(ops->lg, "%s: buffer of %u bytes, expected %u", function, (unsigned)size, (unsigned)state_size());
        return 1;
    }
    memcpy(buffer, state, state_size());
    return 0;
}

/* A state from size bytes: into *state (reused only once the new one is known good) or newly allocated. */
static int state_deserialize(const StateOps *ops, const char *function, const unsigned char *bytes, size_t size,
                             void **state) {
    char what[160];
    FmuState *st;
    snprintf(what, sizeof what, "%s (the *%s to overwrite)", function, ops->state_word);
    if (*state && state_refused_header(ops, what, *state, state_size())) return 1;
    if (state_refused_header(ops, function, bytes, size)) return 1;
    st = (FmuState *)ops->allocate(ops->ctx, state_size()); /* aligned for the model's content check */
    if (!st) { upfc_error(ops->lg, "%s: out of memory", function); return 1; }
    memcpy(st, bytes, state_size());
    if (state_refused_content(ops, function, st)) {
        ops->release(ops->ctx, st);
        return 1;
    }
    if (*state) {
        memcpy(*state, st, state_size());
        ops->release(ops->ctx, st);
    } else {
        *state = st;
    }
    return 0;
}

/* ---- the rest both layers share: log categories, step checks, Model Exchange's counts and events ------------- */

enum { CAT_EVENTS = 1, CAT_WARNING = 2, CAT_ERROR = 4, CAT_ALL = 7 };

#define TIME_TOL_STEPS 1e-6 /* a communication point continues the last one within this fraction of h ... */
#define TIME_TOL_ULPS 4.0   /* ... plus this many DBL_EPSILON of |t| */

/* The category bit of a message's category ("logStatusError", "logStatusWarning", anything else: events). */
static unsigned category_bit(const char *category) {
    return strcmp(category, "logStatusError") == 0 ? CAT_ERROR
         : strcmp(category, "logStatusWarning") == 0 ? CAT_WARNING : CAT_EVENTS;
}

/* Switch the n named categories on or off in *bits (n = 0: all); 1, with the reason logged, for an unknown one. */
static int set_categories(const ModelLogger *lg, const char *function, int on, size_t n,
                          const char *const categories[], unsigned *bits) {
    static const char *const NAMES[] = {"logEvents", "logStatusWarning", "logStatusError", "logAll"};
    static const unsigned BITS[] = {CAT_EVENTS, CAT_WARNING, CAT_ERROR, CAT_ALL};
    size_t i, k;
    if (n == 0) { *bits = on ? CAT_ALL : 0u; return 0; }
    if (!categories) { upfc_error(lg, "%s: categories is NULL with nCategories=%u", function, (unsigned)n); return 1; }
    for (i = 0; i < n; i++) {
        unsigned bit = 0;
        for (k = 0; k < sizeof NAMES / sizeof NAMES[0]; k++)
            if (categories[i] && strcmp(categories[i], NAMES[k]) == 0) bit = BITS[k];
        if (!bit) {
            upfc_error(lg, "%s: unknown log category '%s': expected logEvents, logStatusWarning, logStatusError or "
                       "logAll", function, categories[i] ? categories[i] : "(null)");
            return 1;
        }
        if (on) *bits |= bit; else *bits &= ~bit;
    }
    return 0;
}

/* 1, with the reason logged, when a step of h from t may not follow the last communication point last (s): h not
 * finite and positive, or t not continuing last. The master's t may differ from this FMU's last t + h by its own
 * rounding: a few units in the last place of t, never a fraction of a step (a tolerance relative to t alone
 * accepted a 1 s jump at t = 1e9 s). */
static int bad_step(const ModelLogger *lg, const char *function, double t, double h, double last) {
    if (!(upfc_isfinite(h) && h > 0.0)) {
        upfc_error(lg, "%s at t=%.17g s: communication step h=%g s rejected, expected a finite positive number",
                   function, t, h);
        return 1;
    }
    if (!(upfc_isfinite(t) && fabs(t - last) <= TIME_TOL_STEPS * h + TIME_TOL_ULPS * DBL_EPSILON
                                                  * (fabs(t) > fabs(last) ? fabs(t) : fabs(last)))) {
        upfc_error(lg, "%s: currentCommunicationPoint=%.17g s does not continue the last communication point "
                   "%.17g s (tolerance %g h + %g ulp)", function, t, last, TIME_TOL_STEPS, TIME_TOL_ULPS);
        return 1;
    }
    return 0;
}

/* 1, with the reason logged, when an array of n continuous states is not one of this model's. */
static int bad_state_count(const ModelLogger *lg, const char *function, const void *array, size_t n) {
    if (n != model_n_states()) {
        upfc_error(lg, "%s: %u continuous states given, but %s has %u", function, (unsigned)n, MODEL_IDENTIFIER,
                   (unsigned)model_n_states());
        return 1;
    }
    if (n > 0 && !array) {
        upfc_error(lg, "%s: NULL array", function);
        return 1;
    }
    return 0;
}

/* Model Exchange's event at t (s): the discrete values switch, the next time event is logged; 1 and *next when
 * there is one. */
static int time_event(ModelData *m, const ModelLogger *lg, double t, double *next) {
    int defined;
    *next = 0.0;
    defined = model_event_update(m, t, next);
    upfc_log(lg, MODEL_OK, "logEvents", "event at t=%.17g s; next time event %s%.17g s", t,
             defined ? "at " : "none, ", defined ? *next : 0.0);
    return defined;
}
