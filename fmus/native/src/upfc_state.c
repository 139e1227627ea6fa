/* The FMU state block of the upfc-cosim native FMUs, shared by the FMI 2.0 (fmi2.c) and FMI 3.0 (fmi3.c) layers.
 *
 * One block, in memory and serialised alike: a header naming the FMU (FMI version in the magic, model identifier,
 * GUID / instantiation token, version), the instance's phase and time (s), then the model's pointer-free data block
 * (upfc_model.h); an FNV-1a checksum over the whole block. The layout is the binary's own: a state moves between
 * instances and processes of one build, not between platforms. Needs config.h (MODEL_IDENTIFIER, MODEL_GUID,
 * MODEL_VERSION) and the model API included before it.
 */
#include <stddef.h>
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
