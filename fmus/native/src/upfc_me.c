/* Model Exchange's variables of the upfc-cosim native FMUs, shared by the FMI 2.0 and FMI 3.0 layers: the
 * derivatives der(<state>) (state units per s) and a controller's states x[i] are local variables
 * (model_vars.h: ME_STATE_VR, ME_DER_VR) that the layer reads here; every other variable is the model's own. */

/* The value of variable vr: a Model Exchange local from the states or derivatives, else model_get_real's. */
static ModelStatus upfc_get_real(ModelData *m, unsigned vr, double *value, const ModelLogger *lg) {
    double v[ME_NX];
    int k;
    if (MODEL_VARS[vr].causality != CA_LOCAL) return model_get_real(m, vr, value, lg);
    for (k = 0; k < ME_N_STATES; k++) {
        if (ME_STATE_VR[k] == vr) {
            model_get_states(m, v);
            *value = v[k];
            return MODEL_OK;
        }
        if (ME_DER_VR[k] == vr) {
            if (model_derivatives(m, v, lg) != MODEL_OK) return MODEL_ERROR;
            *value = v[k];
            return MODEL_OK;
        }
    }
    return upfc_error(lg, "value reference %u is not a Real variable", vr);
}
