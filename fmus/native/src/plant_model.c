/* The SMIB + UPFC plant of upfc-cosim in C: a port of plant/ (params, network, model, operating_point, linear,
 * stepper) and of the plant FMU's face (fmus/runtime/plant_slave.py), with the same variables, units and meaning.
 *
 * State x = [delta (rad), dw (pu), E'q (pu), Efd (pu), Vdc (pu)]; input u = [mE (pu), deltaE (rad), mB (pu),
 * deltaB (rad)] = operating point + the FMU's deviation inputs (mB = mB0 + dmB_kpe2 + dmB_damping).
 * Complex phasors (rotor frame, F = Fd + j Fq) are written as real and imaginary parts; the arithmetic follows the
 * Python code term by term (same operations, same order), so both kinds agree to rounding.
 * Each communication step [t, t+h] is cut exactly at the Pm step and at the fault instants; every piece gets
 * max(1, ceil(n (b - a)/h - 1e-9)) classical RK4 steps, n = max(substeps, ceil(h / max_internal_step - 1e-9)).
 * Bounds (so that no parameter makes a step run for hours): substeps <= MAX_SUBSTEPS and max_internal_step >=
 * MIN_INTERNAL_STEP, checked at initialisation; n < MAX_STEP_SUBSTEPS per communication step, checked per step.
 * Model Exchange: the importer integrates dx/dt (the same right-hand side as RK4's), the Pm step and the fault
 * instants are time events at which pm_event and faulted_event switch.
 */
#include <math.h>
#include <stdio.h>
#include <string.h>
#include "upfc_util.h"
#include "model_vars.h"

#define EVENT_TOLERANCE 1e-10
#define CUT_TOLERANCE 1e-12
#define RESIDUAL_TOL 1e-10
#define OPTION_LEN 64                /* a String parameter holds at most OPTION_LEN - 1 characters */
#define MAX_SUBSTEPS 100000          /* largest substeps parameter */
#define MIN_INTERNAL_STEP 1e-9       /* smallest max_internal_step (s) */
#define MAX_STEP_SUBSTEPS 1e7        /* RK4 sub-steps of one communication step: fewer than this */
#define EQUILIBRIUM_TOL 1e-3         /* largest |dx/dt| (per s) of the state at its operating point */

enum { Z_DELTA, Z_EQP, Z_VDC, Z_ME, Z_DELTAE, Z_MB, Z_DELTAB, NZ };
enum { V_DELTA, V_VB, V_ME, V_DELTAE, V_MB, V_DELTAB, NV }; /* operating-point variables */

typedef struct { double re, im; } Cx;

typedef struct {
    double X_Eeq, eE, eW, eb, X_sum, cE, cW, cb, kt, kE;
} NetCoef;

typedef struct {
    double Itd, Itq;
    Cx Vt, V_Et, i_E, i_B, Vb, V_E, V_B;
} NetSol;

typedef struct {
    double delta, Id, Iq, Vtd, Vtq, Eqp, Efd, Vb, mE, deltaE, mB, deltaB, Vdc, Pe2, Pm, Vref, residual;
} OpPoint;

typedef char netcoef_is_doubles_only[sizeof(NetCoef) == 10 * sizeof(double) ? 1 : -1];
typedef char oppoint_is_doubles_only[sizeof(OpPoint) == 17 * sizeof(double) ? 1 : -1];

/* The assumption options as the model uses them (derived from the String parameters by validate). */
typedef struct {
    int topo, from_bus, pe2_at_bus, fix_vb;
    double s;
} Options;

struct ModelData {
    /* parameters (plant_slave.py names) */
    int load, linear, substeps;
    double P, Q, Vt0, max_internal_step, pm_step_time, pm_step_size, fault_start, fault_duration;
    double M, Tdo, xd, xq, xdp, D, KA, TA, x_tE, x_E, x_B, x_tl, x_BV, Vdc0, Cdc, dc_scale, mE0, mB0, deltaB0_deg;
    double f0;
    char topology[OPTION_LEN], series[OPTION_LEN], angle_reference[OPTION_LEN], pe2_location[OPTION_LEN];
    char off_nominal[OPTION_LEN];
    /* inputs: deviations from the operating point's UPFC settings */
    double dmE, ddeltaE, dmB_kpe2, dmB_damping, ddeltaB;
    /* the model built from the parameters */
    int configured, dirty;
    int topo, from_bus, pe2_at_bus, fix_vb;
    double s, x_BB, omega0, inv_d, inv_q, y_E, y_BB, xd_xdp, dc_k;
    NetCoef c;
    OpPoint op;
    double events[3];
    int n_events;
    double A[5][5], B[5][4], Cout[4][5], Dout[4][4]; /* linear model; output rows Pe, Pe2, Vt, Eq */
    double y0_Pe, y0_Pe2, y0_Vt, y0_Qe, y0_Eq;
    /* state */
    double time, x[5];
    /* outputs of the current state and inputs */
    int cache_valid;
    double o_Pe, o_Pe2, o_Vt, o_Qe;
    /* Model Exchange: Pm (pu) and the fault (0/1) since the last event */
    double pm_event;
    int faulted_event, reserved_event;
};

static const char *const TOPOLOGIES[] = {"terminal", "bus-e", "single"};
static const char *const SERIES[] = {"rise", "drop"};
static const char *const ANGLE_REFS[] = {"infinite-bus", "rotor"};
static const char *const PE2_LOCATIONS[] = {"infinite-bus", "sending"};
static const char *const OFF_NOMINAL[] = {"fix-Vb", "fix-mE"};
static const double LOAD_P[3] = {0.80, 1.125, 1.15}, LOAD_Q[3] = {0.15, 0.285, 0.30}, LOAD_VT = 1.032;

UPFC_INTERNAL size_t model_data_size(void) { return sizeof(ModelData); }

UPFC_INTERNAL const ModelVariable *model_variable(unsigned vr) {
    return vr < MODEL_N_VARS ? &MODEL_VARS[vr] : NULL;
}

/* Copy src into a String parameter; 0 (nothing copied) when it is longer than OPTION_LEN - 1 characters. */
static int set_option(char *dst, const char *src) {
    size_t n = 0;
    while (n < OPTION_LEN && src[n]) n++; /* reads no further than the buffer it could fill */
    if (n >= OPTION_LEN) return 0;
    memcpy(dst, src, n);
    dst[n] = '\0';
    return 1;
}

UPFC_INTERNAL void model_reset(ModelData *m) {
    memset(m, 0, sizeof *m);
    m->load = 0; m->P = 0.8; m->Q = 0.15; m->Vt0 = 1.032; m->linear = 0; m->substeps = 1;
    m->max_internal_step = 1e-3; m->pm_step_time = 1.0; m->pm_step_size = 0.0; m->fault_start = 1.0;
    m->fault_duration = 0.0;
    m->M = 8.0; m->Tdo = 5.044; m->xd = 1.0; m->xq = 0.6; m->xdp = 0.3; m->D = 0.0; m->KA = 10.0; m->TA = 0.05;
    m->x_tE = 0.1; m->x_E = 0.1; m->x_B = 0.1; m->x_tl = 1.3; m->x_BV = 1.0; m->Vdc0 = 2.0; m->Cdc = 3.0;
    m->dc_scale = 1.5; m->mE0 = 1.0233; m->mB0 = 0.1047; m->deltaB0_deg = -55.87; m->f0 = 50.0;
    set_option(m->topology, "terminal");
    set_option(m->series, "rise");
    set_option(m->angle_reference, "infinite-bus");
    set_option(m->pe2_location, "infinite-bus");
    set_option(m->off_nominal, "fix-Vb");
    m->dirty = 1;
}

static double *real_parameter(ModelData *m, unsigned vr) {
    switch (vr) {
    case VR_P: return &m->P;
    case VR_Q: return &m->Q;
    case VR_Vt0: return &m->Vt0;
    case VR_max_internal_step: return &m->max_internal_step;
    case VR_pm_step_time: return &m->pm_step_time;
    case VR_pm_step_size: return &m->pm_step_size;
    case VR_fault_start: return &m->fault_start;
    case VR_fault_duration: return &m->fault_duration;
    case VR_M: return &m->M;
    case VR_Tdo: return &m->Tdo;
    case VR_xd: return &m->xd;
    case VR_xq: return &m->xq;
    case VR_xdp: return &m->xdp;
    case VR_D: return &m->D;
    case VR_KA: return &m->KA;
    case VR_TA: return &m->TA;
    case VR_x_tE: return &m->x_tE;
    case VR_x_E: return &m->x_E;
    case VR_x_B: return &m->x_B;
    case VR_x_tl: return &m->x_tl;
    case VR_x_BV: return &m->x_BV;
    case VR_Vdc0: return &m->Vdc0;
    case VR_Cdc: return &m->Cdc;
    case VR_dc_scale: return &m->dc_scale;
    case VR_mE0: return &m->mE0;
    case VR_mB0: return &m->mB0;
    case VR_deltaB0_deg: return &m->deltaB0_deg;
    case VR_f0: return &m->f0;
    default: return NULL;
    }
}

static double parameter_value(const ModelData *m, unsigned vr) {
    return *real_parameter((ModelData *)m, vr); /* read only */
}

static double *real_input(ModelData *m, unsigned vr) {
    switch (vr) {
    case VR_dmE: return &m->dmE;
    case VR_ddeltaE: return &m->ddeltaE;
    case VR_dmB_kpe2: return &m->dmB_kpe2;
    case VR_dmB_damping: return &m->dmB_damping;
    case VR_ddeltaB: return &m->ddeltaB;
    default: return NULL;
    }
}

static char *string_parameter(ModelData *m, unsigned vr) {
    switch (vr) {
    case VR_topology: return m->topology;
    case VR_series: return m->series;
    case VR_angle_reference: return m->angle_reference;
    case VR_pe2_location: return m->pe2_location;
    case VR_off_nominal: return m->off_nominal;
    default: return NULL;
    }
}

UPFC_INTERNAL ModelStatus model_set_real(ModelData *m, unsigned vr, double value, const ModelLogger *lg) {
    double *p = real_parameter(m, vr);
    if (p) { *p = value; m->dirty = 1; return MODEL_OK; }
    p = real_input(m, vr);
    if (p) {
        if (!upfc_isfinite(value))
            return upfc_error(lg, "input %s=%g is not finite: expected a finite deviation", MODEL_VARS[vr].name, value);
        *p = value;
        m->cache_valid = 0;
        return MODEL_OK;
    }
    return upfc_error(lg, "value reference %u is not a settable Real", vr);
}

UPFC_INTERNAL ModelStatus model_set_integer(ModelData *m, unsigned vr, int value, const ModelLogger *lg) {
    switch (vr) {
    case VR_load: m->load = value; break;
    case VR_linear: m->linear = value != 0; break;
    case VR_substeps: m->substeps = value; break;
    default: return upfc_error(lg, "value reference %u is not an Integer or Boolean parameter", vr);
    }
    m->dirty = 1;
    return MODEL_OK;
}

UPFC_INTERNAL ModelStatus model_set_string(ModelData *m, unsigned vr, const char *value, const ModelLogger *lg) {
    char *p = string_parameter(m, vr);
    if (!p) return upfc_error(lg, "value reference %u is not a String parameter", vr);
    if (!set_option(p, value))
        return upfc_error(lg, "rejected parameter: %s is longer than the limit of %d characters ('%.20s...')",
                          MODEL_VARS[vr].name, OPTION_LEN - 1, value);
    m->dirty = 1;
    return MODEL_OK;
}

UPFC_INTERNAL ModelStatus model_get_integer(ModelData *m, unsigned vr, int *value, const ModelLogger *lg) {
    switch (vr) {
    case VR_load: *value = m->load; return MODEL_OK;
    case VR_linear: *value = m->linear; return MODEL_OK;
    case VR_substeps: *value = m->substeps; return MODEL_OK;
    default: return upfc_error(lg, "value reference %u is not an Integer or Boolean variable", vr);
    }
}

UPFC_INTERNAL ModelStatus model_get_string(ModelData *m, unsigned vr, const char **value, const ModelLogger *lg) {
    char *p = string_parameter(m, vr);
    if (!p) return upfc_error(lg, "value reference %u is not a String variable", vr);
    *value = p;
    return MODEL_OK;
}

/* ---- network (plant/network.py) ---------------------------------------------------------------------------- */

static void network_coefficients(const ModelData *m, NetCoef *c) {
    double g_E = 1.0 / m->x_E + 1.0 / m->x_BB + (m->topo == 1 ? 1.0 / m->x_tl : 0.0);
    double x_path, g_t, through;
    c->X_Eeq = 1.0 / g_E;
    c->eE = c->X_Eeq / m->x_E;
    c->eW = c->X_Eeq / m->x_BB;
    c->eb = m->topo == 1 ? c->X_Eeq / m->x_tl : 0.0;
    x_path = m->x_tE + c->X_Eeq;
    g_t = 1.0 / x_path + (m->topo == 0 ? 1.0 / m->x_tl : 0.0);
    c->X_sum = 1.0 / g_t;
    through = c->X_sum / x_path;
    c->cE = through * c->eE;
    c->cW = through * c->eW;
    c->cb = through * c->eb + (m->topo == 0 ? c->X_sum / m->x_tl : 0.0);
    c->kt = c->X_Eeq / x_path;
    c->kE = m->x_tE / x_path;
}

static Cx cmul(Cx a, Cx b) {
    Cx r;
    r.re = a.re * b.re - a.im * b.im;
    r.im = a.re * b.im + a.im * b.re;
    return r;
}

/* Source phasors and the network solve at (Vb, delta, Vdc, E'q, u): model.source_phasors + network.solve_network. */
static void solve_network(const ModelData *m, double Vb, double delta, double Vdc, double Eqp, const double *u,
                          int faulted, NetSol *n) {
    const NetCoef *c = &m->c;
    Cx rot, W, V_th, inner, a;
    double half = 0.5 * Vdc, hE = half * u[0], hB = half * u[2];
    rot.re = sin(delta);
    rot.im = cos(delta);
    n->V_E.re = hE * cos(u[1]); n->V_E.im = hE * sin(u[1]);
    n->V_B.re = hB * cos(u[3]); n->V_B.im = hB * sin(u[3]);
    if (m->from_bus) { n->V_E = cmul(n->V_E, rot); n->V_B = cmul(n->V_B, rot); }
    n->Vb.re = Vb * rot.re; n->Vb.im = Vb * rot.im;
    W.re = n->Vb.re - m->s * n->V_B.re;
    W.im = n->Vb.im - m->s * n->V_B.im;
    if (faulted) {
        n->Itd = Eqp / m->xdp;
        n->Itq = 0.0;
        n->Vt.re = 0.0; n->Vt.im = 0.0;
    } else {
        V_th.re = c->cE * n->V_E.re + c->cW * W.re + c->cb * n->Vb.re;
        V_th.im = c->cE * n->V_E.im + c->cW * W.im + c->cb * n->Vb.im;
        n->Itd = (Eqp - V_th.im) / (m->xdp + c->X_sum);
        n->Itq = V_th.re / (m->xq + c->X_sum);
        n->Vt.re = m->xq * n->Itq;
        n->Vt.im = Eqp - m->xdp * n->Itd;
    }
    inner.re = c->eE * n->V_E.re + c->eW * W.re + c->eb * n->Vb.re;
    inner.im = c->eE * n->V_E.im + c->eW * W.im + c->eb * n->Vb.im;
    n->V_Et.re = c->kt * n->Vt.re + c->kE * inner.re;
    n->V_Et.im = c->kt * n->Vt.im + c->kE * inner.im;
    a.re = n->V_Et.re - n->V_E.re; a.im = n->V_Et.im - n->V_E.im; /* a / (j x) = (a.im / x, -a.re / x) */
    n->i_E.re = a.im / m->x_E; n->i_E.im = -a.re / m->x_E;
    a.re = n->V_Et.re - W.re; a.im = n->V_Et.im - W.im;
    n->i_B.re = a.im / m->x_BB; n->i_B.im = -a.re / m->x_BB;
}

/* P_E,in + P_B,in = Re(V_E i_E*) - s Re(V_B i_B*) (pu). */
static double converter_power(const ModelData *m, const NetSol *n) {
    return (n->V_E.re * n->i_E.re + n->V_E.im * n->i_E.im) - m->s * (n->V_B.re * n->i_B.re + n->V_B.im * n->i_B.im);
}

/* ---- nonlinear right-hand side (plant/model.py PlantModel.derivatives) -------------------------------------- */

typedef struct { double mE, mB, cE, sE, cB, sB, Pm; int faulted; } HeldInput;

static void derivatives(const ModelData *m, const double *x, const HeldInput *in, double *dx) {
    const NetCoef *c = &m->c;
    double delta = x[0], dw = x[1], Eqp = x[2], Efd = x[3], Vdc = x[4];
    double half = 0.5 * Vdc, Itd, Pe, Vt_abs, P_dc;
    Cx rot, V_E, V_B, Vb, W, Vt, V_Et, a, i_E, i_B, inner;
    rot.re = sin(delta);
    rot.im = cos(delta);
    V_E.re = half * in->mE * in->cE; V_E.im = half * in->mE * in->sE;
    V_B.re = half * in->mB * in->cB; V_B.im = half * in->mB * in->sB;
    if (m->from_bus) { V_E = cmul(V_E, rot); V_B = cmul(V_B, rot); }
    Vb.re = m->op.Vb * rot.re; Vb.im = m->op.Vb * rot.im;
    W.re = Vb.re - m->s * V_B.re;
    W.im = Vb.im - m->s * V_B.im;
    if (in->faulted) {
        Itd = Eqp / m->xdp;
        Vt.re = 0.0; Vt.im = 0.0;
        Pe = 0.0;
        Vt_abs = 0.0;
    } else {
        double Vth_re = c->cE * V_E.re + c->cW * W.re + c->cb * Vb.re;
        double Vth_im = c->cE * V_E.im + c->cW * W.im + c->cb * Vb.im;
        double Itq = Vth_re * m->inv_q;
        Itd = (Eqp - Vth_im) * m->inv_d;
        Vt.re = m->xq * Itq;
        Vt.im = Eqp - m->xdp * Itd;
        Pe = Vt.re * Itd + Vt.im * Itq;
        Vt_abs = sqrt(Vt.re * Vt.re + Vt.im * Vt.im);
    }
    inner.re = c->eE * V_E.re + c->eW * W.re + c->eb * Vb.re;
    inner.im = c->eE * V_E.im + c->eW * W.im + c->eb * Vb.im;
    V_Et.re = c->kt * Vt.re + c->kE * inner.re;
    V_Et.im = c->kt * Vt.im + c->kE * inner.im;
    /* i = a * y with y = 1/(j x) = -j/x: (a.re + j a.im)(0 + j y) = (-a.im y, a.re y) */
    a.re = V_Et.re - V_E.re; a.im = V_Et.im - V_E.im;
    i_E.re = -(a.im * m->y_E); i_E.im = a.re * m->y_E;
    a.re = V_Et.re - W.re; a.im = V_Et.im - W.im;
    i_B.re = -(a.im * m->y_BB); i_B.im = a.re * m->y_BB;
    P_dc = (V_E.re * i_E.re + V_E.im * i_E.im) - m->s * (V_B.re * i_B.re + V_B.im * i_B.im);
    dx[0] = m->omega0 * dw;
    dx[1] = (in->Pm - Pe - m->D * dw) / m->M;
    dx[2] = (Efd - Eqp - m->xd_xdp * Itd) / m->Tdo;
    dx[3] = (-Efd + m->KA * (m->op.Vref - Vt_abs)) / m->TA;
    dx[4] = m->dc_k * P_dc / Vdc;
}

/* ---- linearised model (plant/linear.py LinearPlantModel) --------------------------------------------------- */

static void linear_derivatives(const ModelData *m, const double *x, const double *u, double Pm, double *dx) {
    double dxv[5], du[4];
    int i, j;
    for (j = 0; j < 5; j++) dxv[j] = x[j] - (j == 0 ? m->op.delta : j == 1 ? 0.0 : j == 2 ? m->op.Eqp
                                                   : j == 3 ? m->op.Efd : m->op.Vdc);
    du[0] = u[0] - m->op.mE; du[1] = u[1] - m->op.deltaE; du[2] = u[2] - m->op.mB; du[3] = u[3] - m->op.deltaB;
    for (i = 0; i < 5; i++) {
        double sa = 0.0, sb = 0.0;
        for (j = 0; j < 5; j++) sa += m->A[i][j] * dxv[j];
        for (j = 0; j < 4; j++) sb += m->B[i][j] * du[j];
        dx[i] = sa + sb;
    }
    dx[1] += (Pm - m->op.Pm) / m->M;
}

static double linear_row(const ModelData *m, int row, double y0, const double *x, const double *u) {
    double x0[5], sa = 0.0, sb = 0.0;
    int j;
    x0[0] = m->op.delta; x0[1] = 0.0; x0[2] = m->op.Eqp; x0[3] = m->op.Efd; x0[4] = m->op.Vdc;
    for (j = 0; j < 5; j++) sa += m->Cout[row][j] * (x[j] - x0[j]);
    sb += m->Dout[row][0] * (u[0] - m->op.mE);
    sb += m->Dout[row][1] * (u[1] - m->op.deltaE);
    sb += m->Dout[row][2] * (u[2] - m->op.mB);
    sb += m->Dout[row][3] * (u[3] - m->op.deltaB);
    return y0 + sa + sb;
}

/* Analytic derivatives of Pe, Eq, |Vt|, Pe2, dVdc/dt over z = [delta, E'q, Vdc, mE, deltaE, mB, deltaB]
 * at the operating point (linear.gradients, forward mode with complex vectors). */
static void gradients(ModelData *m, double *gPe, double *gEq, double *gVt, double *gPe2, double *gdc) {
    const NetCoef *c = &m->c;
    const OpPoint *op = &m->op;
    double u[4], x2 = op->Eqp, Vdc = op->Vdc, dItd[NZ], dItq[NZ], Vt_abs, k, dc_power;
    double dVb_re[NZ], dVb_im[NZ], dVE_re[NZ], dVE_im[NZ], dVB_re[NZ], dVB_im[NZ], dW_re[NZ], dW_im[NZ];
    double dVth_re[NZ], dVth_im[NZ], dVt_re[NZ], dVt_im[NZ], dVEt_re[NZ], dVEt_im[NZ];
    double diE_re[NZ], diE_im[NZ], diB_re[NZ], diB_im[NZ];
    Cx phase_E, phase_B, at;
    NetSol n;
    int i;
    u[0] = op->mE; u[1] = op->deltaE; u[2] = op->mB; u[3] = op->deltaB;
    solve_network(m, op->Vb, op->delta, Vdc, x2, u, 0, &n);
    for (i = 0; i < NZ; i++) {
        dVb_re[i] = dVb_im[i] = dVE_re[i] = dVE_im[i] = dVB_re[i] = dVB_im[i] = 0.0;
    }
    if (u[0] != 0.0) { phase_E.re = n.V_E.re / u[0]; phase_E.im = n.V_E.im / u[0]; }
    else {
        Cx e; e.re = cos(u[1]); e.im = sin(u[1]);
        if (m->from_bus) { Cx rot; rot.re = sin(op->delta); rot.im = cos(op->delta); e = cmul(e, rot); }
        phase_E.re = 0.5 * Vdc * e.re; phase_E.im = 0.5 * Vdc * e.im;
    }
    if (u[2] != 0.0) { phase_B.re = n.V_B.re / u[2]; phase_B.im = n.V_B.im / u[2]; }
    else {
        Cx e; e.re = cos(u[3]); e.im = sin(u[3]);
        if (m->from_bus) { Cx rot; rot.re = sin(op->delta); rot.im = cos(op->delta); e = cmul(e, rot); }
        phase_B.re = 0.5 * Vdc * e.re; phase_B.im = 0.5 * Vdc * e.im;
    }
    /* dVb = -j Vb d(delta); dV_E = V_E/Vdc dVdc + phase_E dmE + j V_E ddeltaE (- j V_E ddelta from the bus) */
    dVb_re[Z_DELTA] = n.Vb.im; dVb_im[Z_DELTA] = -n.Vb.re;
    dVE_re[Z_VDC] = n.V_E.re / Vdc; dVE_im[Z_VDC] = n.V_E.im / Vdc;
    dVE_re[Z_ME] = phase_E.re; dVE_im[Z_ME] = phase_E.im;
    dVE_re[Z_DELTAE] = -n.V_E.im; dVE_im[Z_DELTAE] = n.V_E.re;
    dVB_re[Z_VDC] = n.V_B.re / Vdc; dVB_im[Z_VDC] = n.V_B.im / Vdc;
    dVB_re[Z_MB] = phase_B.re; dVB_im[Z_MB] = phase_B.im;
    dVB_re[Z_DELTAB] = -n.V_B.im; dVB_im[Z_DELTAB] = n.V_B.re;
    if (m->from_bus) {
        dVE_re[Z_DELTA] = n.V_E.im; dVE_im[Z_DELTA] = -n.V_E.re;
        dVB_re[Z_DELTA] = n.V_B.im; dVB_im[Z_DELTA] = -n.V_B.re;
    }
    for (i = 0; i < NZ; i++) {
        double dVEeq_re, dVEeq_im, a_re, a_im, dVtd, dVtq;
        dW_re[i] = dVb_re[i] - m->s * dVB_re[i];
        dW_im[i] = dVb_im[i] - m->s * dVB_im[i];
        dVth_re[i] = c->cE * dVE_re[i] + c->cW * dW_re[i] + c->cb * dVb_re[i];
        dVth_im[i] = c->cE * dVE_im[i] + c->cW * dW_im[i] + c->cb * dVb_im[i];
        dItd[i] = ((i == Z_EQP ? 1.0 : 0.0) - dVth_im[i]) / (m->xdp + c->X_sum);
        dItq[i] = dVth_re[i] / (m->xq + c->X_sum);
        dVt_re[i] = dVth_re[i] - c->X_sum * dItq[i];
        dVt_im[i] = dVth_im[i] + c->X_sum * dItd[i];
        dVtd = dVt_re[i];
        dVtq = dVt_im[i];
        gPe[i] = dVtd * n.Itd + n.Vt.re * dItd[i] + dVtq * n.Itq + n.Vt.im * dItq[i];
        gEq[i] = (i == Z_EQP ? 1.0 : 0.0) + (m->xd - m->xdp) * dItd[i];
        dVEeq_re = c->eE * dVE_re[i] + c->eW * dW_re[i] + c->eb * dVb_re[i];
        dVEeq_im = c->eE * dVE_im[i] + c->eW * dW_im[i] + c->eb * dVb_im[i];
        dVEt_re[i] = c->kt * dVt_re[i] + c->kE * dVEeq_re;
        dVEt_im[i] = c->kt * dVt_im[i] + c->kE * dVEeq_im;
        a_re = dVEt_re[i] - dVE_re[i]; a_im = dVEt_im[i] - dVE_im[i];
        diE_re[i] = a_im * (1.0 / m->x_E); diE_im[i] = -a_re * (1.0 / m->x_E);
        a_re = dVEt_re[i] - dW_re[i]; a_im = dVEt_im[i] - dW_im[i];
        diB_re[i] = a_im * (1.0 / m->x_BB); diB_im[i] = -a_re * (1.0 / m->x_BB);
    }
    Vt_abs = hypot(n.Vt.re, n.Vt.im);
    at = m->pe2_at_bus ? n.Vb : n.V_Et;
    dc_power = converter_power(m, &n);
    k = m->dc_scale / (m->Cdc * Vdc);
    for (i = 0; i < NZ; i++) {
        double dat_re = m->pe2_at_bus ? dVb_re[i] : dVEt_re[i], dat_im = m->pe2_at_bus ? dVb_im[i] : dVEt_im[i];
        double dPE, dPB;
        gVt[i] = (n.Vt.re * dVt_re[i] + n.Vt.im * dVt_im[i]) / Vt_abs;
        gPe2[i] = (dat_re * n.i_B.re + dat_im * n.i_B.im) + (at.re * diB_re[i] + at.im * diB_im[i]);
        dPE = (dVE_re[i] * n.i_E.re + dVE_im[i] * n.i_E.im) + (n.V_E.re * diE_re[i] + n.V_E.im * diE_im[i]);
        dPB = -m->s * ((dVB_re[i] * n.i_B.re + dVB_im[i] * n.i_B.im) + (n.V_B.re * diB_re[i] + n.V_B.im * diB_im[i]));
        gdc[i] = k * (dPE + dPB) - (i == Z_VDC ? k * dc_power / Vdc : 0.0);
    }
}

static void build_linear(ModelData *m) {
    double gPe[NZ], gEq[NZ], gVt[NZ], gPe2[NZ], gdc[NZ];
    const double *rows[4];
    static const int uidx[4] = {Z_ME, Z_DELTAE, Z_MB, Z_DELTAB};
    double M = m->M, T = m->Tdo, TA = m->TA, KA = m->KA;
    int r, j;
    gradients(m, gPe, gEq, gVt, gPe2, gdc);
    memset(m->A, 0, sizeof m->A);
    m->A[0][1] = m->omega0;
    m->A[1][0] = -gPe[Z_DELTA] / M; m->A[1][1] = -m->D / M; m->A[1][2] = -gPe[Z_EQP] / M;
    m->A[1][4] = -gPe[Z_VDC] / M;
    m->A[2][0] = -gEq[Z_DELTA] / T; m->A[2][2] = -gEq[Z_EQP] / T; m->A[2][3] = 1.0 / T; m->A[2][4] = -gEq[Z_VDC] / T;
    m->A[3][0] = -KA * gVt[Z_DELTA] / TA; m->A[3][2] = -KA * gVt[Z_EQP] / TA; m->A[3][3] = -1.0 / TA;
    m->A[3][4] = -KA * gVt[Z_VDC] / TA;
    m->A[4][0] = gdc[Z_DELTA]; m->A[4][2] = gdc[Z_EQP]; m->A[4][4] = -(-gdc[Z_VDC]);
    for (j = 0; j < 4; j++) {
        m->B[0][j] = 0.0;
        m->B[1][j] = -gPe[uidx[j]] / M;
        m->B[2][j] = -gEq[uidx[j]] / T;
        m->B[3][j] = -KA * gVt[uidx[j]] / TA;
        m->B[4][j] = gdc[uidx[j]];
    }
    rows[0] = gPe; rows[1] = gPe2; rows[2] = gVt; rows[3] = gEq;
    for (r = 0; r < 4; r++) {
        m->Cout[r][0] = rows[r][Z_DELTA]; m->Cout[r][1] = 0.0; m->Cout[r][2] = rows[r][Z_EQP]; m->Cout[r][3] = 0.0;
        m->Cout[r][4] = rows[r][Z_VDC];
        for (j = 0; j < 4; j++) m->Dout[r][j] = rows[r][uidx[j]];
    }
}

/* ---- operating point (plant/operating_point.py) ------------------------------------------------------------ */

typedef struct {
    double P, Q, Vt;
    double Id, Iq, Vtd, Vtq, Eqp, Efd, target_re, target_im;
    int unknowns[3];
    double v[NV];
} OpProblem;

static int stator_quantities(const ModelData *m, OpProblem *pb, const ModelLogger *lg) {
    double a = pb->P / pb->Vt, b = -pb->Q / pb->Vt; /* It = (P - jQ)/Vt in the terminal frame */
    double EQ_re = pb->Vt - m->xq * b, EQ_im = m->xq * a, th, co, si;
    if (hypot(EQ_re, EQ_im) < 1e-12) {
        upfc_error(lg, "rejected parameters: loading P=%.17g, Q=%.17g, Vt=%.17g: the q axis is undefined",
                   pb->P, pb->Q, pb->Vt);
        return 0;
    }
    th = UPFC_PI / 2 - atan2(EQ_im, EQ_re);
    co = cos(th);
    si = sin(th);
    pb->Vtd = pb->Vt * co;
    pb->Vtq = pb->Vt * si;
    pb->Id = a * co - b * si;
    pb->Iq = a * si + b * co;
    pb->Eqp = pb->Vtq + m->xdp * pb->Id;
    pb->Efd = pb->Eqp + (m->xd - m->xdp) * pb->Id;
    pb->target_re = pb->Vtd + m->c.X_sum * pb->Iq;
    pb->target_im = pb->Vtq - m->c.X_sum * pb->Id;
    return 1;
}

static void op_residual(const ModelData *m, const OpProblem *pb, const double *z, double *r) {
    double v[NV], u[4];
    NetSol n;
    Cx W;
    const NetCoef *c = &m->c;
    int i;
    memcpy(v, pb->v, sizeof v);
    for (i = 0; i < 3; i++) v[pb->unknowns[i]] = z[i];
    u[0] = v[V_ME]; u[1] = v[V_DELTAE]; u[2] = v[V_MB]; u[3] = v[V_DELTAB];
    solve_network(m, v[V_VB], v[V_DELTA], m->Vdc0, pb->Eqp, u, 0, &n);
    W.re = n.Vb.re - m->s * n.V_B.re;
    W.im = n.Vb.im - m->s * n.V_B.im;
    r[0] = (c->cE * n.V_E.re + c->cW * W.re + c->cb * n.Vb.re) - pb->target_re;
    r[1] = (c->cE * n.V_E.im + c->cW * W.im + c->cb * n.Vb.im) - pb->target_im;
    r[2] = converter_power(m, &n);
}

static double max_abs3(const double *r) {
    double a = fabs(r[0]), b = fabs(r[1]), c = fabs(r[2]);
    double mx = a > b ? a : b;
    if (!(upfc_isfinite(a) && upfc_isfinite(b) && upfc_isfinite(c))) return HUGE_VAL;
    return mx > c ? mx : c;
}

/* Damped Newton with a central-difference Jacobian; returns the final max |residual|. */
static double newton(const ModelData *m, const OpProblem *pb, double *z) {
    double r[3], rn[3], J[9], dz[3], zt[3], res;
    int it, i, j, k;
    op_residual(m, pb, z, r);
    res = max_abs3(r);
    for (it = 0; it < 60 && res > 0.0; it++) {
        double lam = 1.0, newres = HUGE_VAL;
        for (j = 0; j < 3; j++) {
            double hj = 1e-7 * (fabs(z[j]) > 1.0 ? fabs(z[j]) : 1.0), rp[3], rm[3];
            memcpy(zt, z, sizeof zt);
            zt[j] = z[j] + hj;
            op_residual(m, pb, zt, rp);
            zt[j] = z[j] - hj;
            op_residual(m, pb, zt, rm);
            for (i = 0; i < 3; i++) J[i * 3 + j] = (rp[i] - rm[i]) / (2.0 * hj);
        }
        for (i = 0; i < 3; i++) dz[i] = -r[i];
        if (!upfc_lu_solve(J, dz, 3, 1)) break;
        for (k = 0; k < 40; k++) {
            for (i = 0; i < 3; i++) zt[i] = z[i] + lam * dz[i];
            op_residual(m, pb, zt, rn);
            newres = max_abs3(rn);
            if (newres < res || (newres == res && k == 0)) break;
            lam *= 0.5;
        }
        if (!(newres < res)) {
            if (newres == res) memcpy(z, zt, sizeof zt);
            break;
        }
        memcpy(z, zt, sizeof zt);
        memcpy(r, rn, sizeof r);
        res = newres;
    }
    return res;
}

static ModelStatus op_solve(ModelData *m, double P, double Q, double Vt, const int *unknowns, const double *fixed,
                            const double *guess, OpPoint *out, int quiet, const ModelLogger *lg) {
    OpProblem pb;
    double z[3], res, x[5], u[4];
    NetSol n;
    int i;
    pb.P = P; pb.Q = Q; pb.Vt = Vt;
    memcpy(pb.v, fixed, sizeof pb.v);
    for (i = 0; i < 3; i++) { pb.unknowns[i] = unknowns[i]; z[i] = guess[i]; }
    if (!stator_quantities(m, &pb, lg)) return MODEL_ERROR;
    res = newton(m, &pb, z);
    for (i = 0; i < 3; i++) pb.v[unknowns[i]] = z[i];
    if (!(res < RESIDUAL_TOL)) {
        if (!quiet)
            upfc_error(lg, "rejected parameters: loading P=%.17g, Q=%.17g, Vt=%.17g: no steady state found (residual "
                       "%.1e); expected a loading the network can carry, e.g. inside 0.7<=P<=1.15, 0.1<=Q<=0.3",
                       P, Q, Vt, res);
        return MODEL_ERROR;
    }
    if (!(pb.v[V_VB] > 0 && pb.v[V_ME] > 0 && -UPFC_PI < pb.v[V_DELTA] && pb.v[V_DELTA] < UPFC_PI)) {
        if (!quiet)
            upfc_error(lg, "rejected parameters: loading P=%.17g, Q=%.17g, Vt=%.17g: the only steady state found is "
                       "unphysical (Vb=%.3g, mE=%.3g, delta=%.1f deg); expected a smaller loading", P, Q, Vt,
                       pb.v[V_VB], pb.v[V_ME], pb.v[V_DELTA] * (180.0 / UPFC_PI));
        return MODEL_ERROR;
    }
    out->delta = pb.v[V_DELTA];
    out->Id = pb.Id; out->Iq = pb.Iq; out->Vtd = pb.Vtd; out->Vtq = pb.Vtq; out->Eqp = pb.Eqp; out->Efd = pb.Efd;
    out->Vb = pb.v[V_VB]; out->mE = pb.v[V_ME];
    out->deltaE = remainder(pb.v[V_DELTAE], 2 * UPFC_PI);
    out->mB = pb.v[V_MB]; out->deltaB = pb.v[V_DELTAB]; out->Vdc = m->Vdc0;
    x[0] = out->delta; x[1] = 0.0; x[2] = pb.Eqp; x[3] = pb.Efd; x[4] = m->Vdc0;
    u[0] = out->mE; u[1] = out->deltaE; u[2] = out->mB; u[3] = out->deltaB;
    solve_network(m, out->Vb, x[0], x[4], x[2], u, 0, &n);
    out->Pe2 = m->pe2_at_bus ? n.Vb.re * n.i_B.re + n.Vb.im * n.i_B.im : n.V_Et.re * n.i_B.re + n.V_Et.im * n.i_B.im;
    out->Pm = P + 0.0;
    out->Vref = Vt + pb.Efd / m->KA;
    out->residual = res;
    return MODEL_OK;
}

static ModelStatus operating_point(ModelData *m, double P, double Q, double Vt, const ModelLogger *lg) {
    OpPoint nominal, op;
    double fixed[NV], guess[3];
    int unknowns[3], i;
    ModelStatus st;
    memset(fixed, 0, sizeof fixed);
    fixed[V_ME] = m->mE0; fixed[V_MB] = m->mB0; fixed[V_DELTAB] = m->deltaB0_deg * (UPFC_PI / 180.0);
    unknowns[0] = V_DELTA; unknowns[1] = V_VB; unknowns[2] = V_DELTAE;
    guess[0] = 50.0 * (UPFC_PI / 180.0); guess[1] = 1.0; guess[2] = 0.4;
    st = op_solve(m, LOAD_P[0], LOAD_Q[0], LOAD_VT, unknowns, fixed, guess, &nominal, 0, lg);
    if (st != MODEL_OK) return st;
    if (P == LOAD_P[0] && Q == LOAD_Q[0] && Vt == LOAD_VT) { m->op = nominal; return MODEL_OK; }
    memset(fixed, 0, sizeof fixed);
    fixed[V_MB] = nominal.mB; fixed[V_DELTAB] = nominal.deltaB;
    if (m->fix_vb) {
        fixed[V_VB] = nominal.Vb;
        unknowns[0] = V_DELTA; unknowns[1] = V_ME; unknowns[2] = V_DELTAE;
        guess[0] = nominal.delta; guess[1] = nominal.mE; guess[2] = nominal.deltaE;
    } else {
        fixed[V_ME] = nominal.mE;
        unknowns[0] = V_DELTA; unknowns[1] = V_VB; unknowns[2] = V_DELTAE;
        guess[0] = nominal.delta; guess[1] = nominal.Vb; guess[2] = nominal.deltaE;
    }
    if (op_solve(m, P, Q, Vt, unknowns, fixed, guess, &op, 1, lg) == MODEL_OK) { m->op = op; return MODEL_OK; }
    /* a far-away loading may need a continuation from the nominal point: walk there in ten steps */
    for (i = 0; i < 10; i++) {
        double frac = i == 9 ? 1.0 : i * ((1.0 - 0.1) / 9) + 0.1;
        double Pi = LOAD_P[0] + frac * (P - LOAD_P[0]), Qi = LOAD_Q[0] + frac * (Q - LOAD_Q[0]);
        double Vi = LOAD_VT + frac * (Vt - LOAD_VT);
        if (op_solve(m, Pi, Qi, Vi, unknowns, fixed, guess, &op, 1, lg) != MODEL_OK) {
            return upfc_error(lg, "rejected parameters: loading P=%.17g, Q=%.17g, Vt=%.17g: no steady state (the "
                              "solution branch from the nominal point ends near P=%.3g, Q=%.3g); expected a loading "
                              "the network can carry, e.g. inside 0.7<=P<=1.15, 0.1<=Q<=0.3", P, Q, Vt, Pi, Qi);
        }
        guess[0] = op.delta;
        guess[1] = m->fix_vb ? op.mE : op.Vb;
        guess[2] = op.deltaE;
    }
    m->op = op;
    return MODEL_OK;
}

/* ---- configuration (PlantParams validation, plant_slave.configure) ----------------------------------------- */

static int option_index(const char *value, const char *const *allowed, int n) {
    int i;
    for (i = 0; i < n; i++) if (strcmp(value, allowed[i]) == 0) return i;
    return -1;
}

static ModelStatus check_option(const char *name, const char *value, const char *const *allowed, int n, int *idx,
                                const ModelLogger *lg) {
    *idx = option_index(value, allowed, n);
    if (*idx < 0) {
        char list[128] = "";
        int i;
        for (i = 0; i < n; i++) {
            strcat(list, allowed[i]);
            if (i + 1 < n) strcat(list, ", ");
        }
        return upfc_error(lg, "rejected parameters: plant option %s='%s': expected one of %s", name, value, list);
    }
    return MODEL_OK;
}

/* The parameters' checks (PlantParams validation, plant_slave.configure); the options they select into o. */
static ModelStatus validate(const ModelData *m, Options *o, const ModelLogger *lg) {
    static const unsigned positive[] = {VR_M, VR_Tdo, VR_xd, VR_xq, VR_xdp, VR_TA, VR_x_tE, VR_x_E, VR_x_B, VR_x_tl,
                                        VR_x_BV, VR_Vdc0, VR_Cdc, VR_dc_scale, VR_f0};
    static const unsigned finite[] = {VR_D, VR_KA, VR_mE0, VR_mB0, VR_deltaB0_deg};
    int idx;
    size_t i;
    for (i = 0; i < sizeof positive / sizeof positive[0]; i++) {
        double v = parameter_value(m, positive[i]);
        if (!(upfc_isfinite(v) && v > 0))
            return upfc_error(lg, "rejected parameters: plant parameter %s=%.17g: expected a finite positive number",
                              MODEL_VARS[positive[i]].name, v);
    }
    for (i = 0; i < sizeof finite / sizeof finite[0]; i++) {
        double v = parameter_value(m, finite[i]);
        if (!upfc_isfinite(v))
            return upfc_error(lg, "rejected parameters: plant parameter %s=%g: expected a finite number",
                              MODEL_VARS[finite[i]].name, v);
    }
    if (m->D < 0 || m->KA < 0)
        return upfc_error(lg, "rejected parameters: plant parameters D=%.17g, KA=%.17g: expected non-negative values",
                          m->D, m->KA);
    if (m->KA == 0)
        return upfc_error(lg, "rejected parameters: plant parameter KA=0: the exciter reference Vref = Vt + Efd/KA "
                          "is undefined; expected KA > 0");
    if (check_option("topology", m->topology, TOPOLOGIES, 3, &o->topo, lg)) return MODEL_ERROR;
    if (check_option("series", m->series, SERIES, 2, &idx, lg)) return MODEL_ERROR;
    o->s = idx == 0 ? 1.0 : -1.0;
    if (check_option("angle_reference", m->angle_reference, ANGLE_REFS, 2, &idx, lg)) return MODEL_ERROR;
    o->from_bus = idx == 0;
    if (check_option("pe2_location", m->pe2_location, PE2_LOCATIONS, 2, &idx, lg)) return MODEL_ERROR;
    o->pe2_at_bus = idx == 0;
    if (check_option("off_nominal", m->off_nominal, OFF_NOMINAL, 2, &idx, lg)) return MODEL_ERROR;
    o->fix_vb = idx == 0;
    if (m->xdp > m->xd)
        return upfc_error(lg, "rejected parameters: plant parameters xdp=%.17g > xd=%.17g: expected x'd <= xd",
                          m->xdp, m->xd);
    if (m->load < 0 || m->load > 3)
        return upfc_error(lg, "rejected parameters: load=%d: expected 0 (nominal), 1 (heavy), 2 (very-heavy) or "
                          "3 (custom)", m->load);
    if (m->load == 3) {
        if (!upfc_isfinite(m->P)) return upfc_error(lg, "rejected parameters: loading P=%g: expected a finite number", m->P);
        if (!upfc_isfinite(m->Q)) return upfc_error(lg, "rejected parameters: loading Q=%g: expected a finite number", m->Q);
        if (!upfc_isfinite(m->Vt0))
            return upfc_error(lg, "rejected parameters: loading Vt=%g: expected a finite number", m->Vt0);
        if (m->Vt0 <= 0)
            return upfc_error(lg, "rejected parameters: loading Vt=%.17g: expected a positive terminal voltage (pu)",
                              m->Vt0);
    }
    {
        static const unsigned sc[] = {VR_pm_step_time, VR_pm_step_size, VR_fault_start, VR_fault_duration};
        for (i = 0; i < 4; i++) {
            double v = parameter_value(m, sc[i]);
            if (!upfc_isfinite(v))
                return upfc_error(lg, "rejected parameters: scenario parameter %s=%g: expected a finite number",
                                  MODEL_VARS[sc[i]].name, v);
        }
    }
    if (m->fault_duration < 0)
        return upfc_error(lg, "rejected parameters: scenario parameter fault_duration=%.17g: expected >= 0 s",
                          m->fault_duration);
    if (m->linear && m->fault_duration > 0.0)
        return upfc_error(lg, "rejected parameters: linear=true has no fault model: set fault_duration=0 or use the "
                          "nonlinear model");
    if (m->substeps < 1 || m->substeps > MAX_SUBSTEPS)
        return upfc_error(lg, "rejected parameters: substeps=%d: expected an integer from 1 to %d", m->substeps,
                          MAX_SUBSTEPS);
    if (!(upfc_isfinite(m->max_internal_step) && m->max_internal_step >= MIN_INTERNAL_STEP))
        return upfc_error(lg, "rejected parameters: max_internal_step=%g: expected a number of seconds >= %g (a "
                          "step of h needs h / max_internal_step sub-steps, fewer than %g)", m->max_internal_step,
                          MIN_INTERNAL_STEP, MAX_STEP_SUBSTEPS);
    return MODEL_OK;
}

/* The scenario's event instants, sorted (as Scenario.events()); returns their number. */
static int scenario_events(const ModelData *m, double *ev) {
    int n = 0, i, j;
    ev[0] = ev[1] = ev[2] = 0.0;
    if (m->pm_step_size != 0.0) ev[n++] = m->pm_step_time;
    if (m->fault_duration > 0.0) { ev[n++] = m->fault_start; ev[n++] = m->fault_start + m->fault_duration; }
    for (i = 1; i < n; i++)
        for (j = i; j > 0 && ev[j] < ev[j - 1]; j--) { double t = ev[j]; ev[j] = ev[j - 1]; ev[j - 1] = t; }
    return n;
}

static int all_finite(const double *v, size_t n) {
    size_t i;
    for (i = 0; i < n; i++) if (!upfc_isfinite(v[i])) return 0;
    return 1;
}

/* Cheap checks of the model built from the parameters: every coefficient finite, and the operating point a steady
 * state of the nonlinear model (|dx/dt| <= EQUILIBRIUM_TOL). Parameters that would only fail in the first step are
 * refused here: f0 = 1e308 (omega0 = inf), Cdc = 1e-300 (dVdc/dt of 1e288 at the operating point). */
static ModelStatus check_built(const ModelData *m, const ModelLogger *lg) {
    static const char *const STATES[5] = {"d(delta)/dt", "d(dw)/dt", "dE'q/dt", "dEfd/dt", "dVdc/dt"};
    static const char *const SCALES[5] = {"f0", "M, D", "Tdo, xd, xdp", "KA, TA", "Cdc, dc_scale, Vdc0"};
    const double scalars[] = {m->s, m->x_BB, m->omega0, m->inv_d, m->inv_q, m->y_E, m->y_BB, m->xd_xdp, m->dc_k,
                              m->y0_Pe, m->y0_Pe2, m->y0_Vt, m->y0_Qe, m->y0_Eq};
    double coef[sizeof(NetCoef) / sizeof(double)], op[sizeof(OpPoint) / sizeof(double)], x0[5], dx[5];
    HeldInput in;
    int i;
    memcpy(coef, &m->c, sizeof coef); /* structs of doubles only (checked where they are declared) */
    memcpy(op, &m->op, sizeof op);
    if (!(all_finite(scalars, sizeof scalars / sizeof scalars[0]) && all_finite(coef, sizeof coef / sizeof *coef)
          && all_finite(op, sizeof op / sizeof *op) && all_finite(&m->A[0][0], 25) && all_finite(&m->B[0][0], 20)
          && all_finite(&m->Cout[0][0], 20) && all_finite(&m->Dout[0][0], 16)))
        return upfc_error(lg, "rejected parameters: the model built from them has a non-finite coefficient (omega0 = "
                          "2 pi f0 = %g, dc_scale/Cdc = %g, operating point delta = %g): expected physical values",
                          m->omega0, m->dc_k, m->op.delta);
    x0[0] = m->op.delta; x0[1] = 0.0; x0[2] = m->op.Eqp; x0[3] = m->op.Efd; x0[4] = m->op.Vdc;
    in.mE = m->op.mE; in.mB = m->op.mB; in.Pm = m->op.Pm; in.faulted = 0;
    in.cE = cos(m->op.deltaE); in.sE = sin(m->op.deltaE); in.cB = cos(m->op.deltaB); in.sB = sin(m->op.deltaB);
    derivatives(m, x0, &in, dx);
    for (i = 0; i < 5; i++) {
        if (!(fabs(dx[i]) <= EQUILIBRIUM_TOL))
            return upfc_error(lg, "rejected parameters: the operating point is no steady state of the model built "
                              "from them (%s = %g at t0, expected about 0): %s out of any physical range?", STATES[i],
                              dx[i], SCALES[i]);
    }
    return MODEL_OK;
}

static void initial_state(ModelData *m, double t0) {
    m->time = t0;
    m->x[0] = m->op.delta; m->x[1] = 0.0; m->x[2] = m->op.Eqp; m->x[3] = m->op.Efd; m->x[4] = m->op.Vdc;
    m->cache_valid = 0;
}

UPFC_INTERNAL ModelStatus model_configure(ModelData *m, double t0, const ModelLogger *lg) {
    ModelStatus st;
    Options o;
    double P, Q, Vt;
    if (m->configured && !m->dirty) return MODEL_OK;
    m->configured = 0;
    if ((st = validate(m, &o, lg)) != MODEL_OK) return st;
    m->topo = o.topo; m->s = o.s; m->from_bus = o.from_bus; m->pe2_at_bus = o.pe2_at_bus; m->fix_vb = o.fix_vb;
    m->x_BB = m->x_B + m->x_BV;
    m->omega0 = 2.0 * UPFC_PI * m->f0;
    network_coefficients(m, &m->c);
    m->inv_d = 1.0 / (m->xdp + m->c.X_sum);
    m->inv_q = 1.0 / (m->xq + m->c.X_sum);
    m->y_E = -1.0 / m->x_E;
    m->y_BB = -1.0 / m->x_BB;
    m->xd_xdp = m->xd - m->xdp;
    m->dc_k = m->dc_scale / m->Cdc;
    if (m->load == 3) { P = m->P; Q = m->Q; Vt = m->Vt0; }
    else { P = LOAD_P[m->load]; Q = LOAD_Q[m->load]; Vt = LOAD_VT; }
    if ((st = operating_point(m, P, Q, Vt, lg)) != MODEL_OK) return st;
    {
        double x[5], u[4];
        NetSol nn;
        x[0] = m->op.delta; x[2] = m->op.Eqp; x[4] = m->op.Vdc;
        u[0] = m->op.mE; u[1] = m->op.deltaE; u[2] = m->op.mB; u[3] = m->op.deltaB;
        solve_network(m, m->op.Vb, x[0], x[4], x[2], u, 0, &nn);
        m->y0_Pe = nn.Vt.re * nn.Itd + nn.Vt.im * nn.Itq;
        m->y0_Pe2 = m->op.Pe2;
        m->y0_Vt = hypot(nn.Vt.re, nn.Vt.im);
        m->y0_Qe = nn.Vt.im * nn.Itd - nn.Vt.re * nn.Itq;
        m->y0_Eq = x[2] + (m->xd - m->xdp) * nn.Itd;
    }
    if (m->linear) build_linear(m);
    m->n_events = scenario_events(m, m->events);
    if ((st = check_built(m, lg)) != MODEL_OK) return st;
    upfc_log(lg, MODEL_OK, "logEvents", "operating point: delta=%.12g rad, Vb=%.12g, mE=%.12g, deltaE=%.12g rad, "
             "Pe2=%.12g pu (residual %.1e)", m->op.delta, m->op.Vb, m->op.mE, m->op.deltaE, m->op.Pe2,
             m->op.residual);
    m->configured = 1;
    m->dirty = 0;
    initial_state(m, t0);
    return MODEL_OK;
}

UPFC_INTERNAL ModelStatus model_start(ModelData *m, double t0, const ModelLogger *lg) {
    ModelStatus st = model_configure(m, t0, lg);
    if (st == MODEL_OK) initial_state(m, t0);
    return st;
}

/* ---- outputs ----------------------------------------------------------------------------------------------- */

static void held_input(const ModelData *m, double *u) {
    u[0] = m->op.mE + m->dmE;
    u[1] = m->op.deltaE + m->ddeltaE;
    u[2] = m->op.mB + m->dmB_kpe2 + m->dmB_damping;
    u[3] = m->op.deltaB + m->ddeltaB;
}

static int faulted_at(const ModelData *m, double t) {
    return m->fault_duration > 0.0 && m->fault_start <= t && t < m->fault_start + m->fault_duration;
}

static double pm_at(const ModelData *m, double t) {
    return m->op.Pm + (t >= m->pm_step_time ? m->pm_step_size : 0.0);
}

static void compute_outputs(ModelData *m) {
    double u[4];
    held_input(m, u);
    if (m->linear) {
        m->o_Pe = linear_row(m, 0, m->y0_Pe, m->x, u);
        m->o_Pe2 = linear_row(m, 1, m->y0_Pe2, m->x, u);
        m->o_Vt = linear_row(m, 2, m->y0_Vt, m->x, u);
        m->o_Qe = m->y0_Qe;
    } else {
        NetSol n;
        solve_network(m, m->op.Vb, m->x[0], m->x[4], m->x[2], u, faulted_at(m, m->time + EVENT_TOLERANCE), &n);
        m->o_Pe = n.Vt.re * n.Itd + n.Vt.im * n.Itq;
        m->o_Pe2 = m->pe2_at_bus ? n.Vb.re * n.i_B.re + n.Vb.im * n.i_B.im
                                 : n.V_Et.re * n.i_B.re + n.V_Et.im * n.i_B.im;
        m->o_Vt = hypot(n.Vt.re, n.Vt.im);
        m->o_Qe = n.Vt.im * n.Itd - n.Vt.re * n.Itq;
    }
    m->cache_valid = 1;
}

UPFC_INTERNAL ModelStatus model_get_real(ModelData *m, unsigned vr, double *value, const ModelLogger *lg) {
    double *p = real_parameter(m, vr);
    if (p) { *value = *p; return MODEL_OK; }
    p = real_input(m, vr);
    if (p) { *value = *p; return MODEL_OK; }
    if (!m->configured) return upfc_error(lg, "output %s read before the model was configured", MODEL_VARS[vr].name);
    switch (vr) {
    case VR_Vdc: *value = m->x[4]; return MODEL_OK;
    case VR_dw: *value = m->x[1]; return MODEL_OK;
    case VR_delta: *value = m->x[0]; return MODEL_OK;
    case VR_dVdc: *value = m->x[4] - m->op.Vdc; return MODEL_OK;
    case VR_Eqp: *value = m->x[2]; return MODEL_OK;
    case VR_Efd: *value = m->x[3]; return MODEL_OK;
    case VR_Pm: *value = pm_at(m, m->time + EVENT_TOLERANCE); return MODEL_OK;
    default: break;
    }
    if (!m->cache_valid) compute_outputs(m);
    switch (vr) {
    case VR_Pe2: *value = m->o_Pe2; return MODEL_OK;
    case VR_Vt: *value = m->o_Vt; return MODEL_OK;
    case VR_Pe: *value = m->o_Pe; return MODEL_OK;
    case VR_dPe2: *value = m->o_Pe2 - m->op.Pe2; return MODEL_OK;
    case VR_Qe: *value = m->o_Qe; return MODEL_OK;
    default: return upfc_error(lg, "value reference %u is not a Real variable", vr);
    }
}

/* ---- stepping (plant/stepper.py PlantStepper.advance) ------------------------------------------------------ */

static void rk4(const ModelData *m, double *x, const double *u, double a, double b, int n) {
    double dt = (b - a) / n, half = 0.5 * dt, sixth = dt / 6.0, mid = 0.5 * (a + b);
    double k1[5], k2[5], k3[5], k4[5], xs[5];
    HeldInput in;
    int s, i;
    in.mE = u[0]; in.mB = u[2];
    in.cE = cos(u[1]); in.sE = sin(u[1]); in.cB = cos(u[3]); in.sB = sin(u[3]);
    in.Pm = pm_at(m, mid); /* Pm and the fault are constant on (a, b): the events were cut out */
    in.faulted = faulted_at(m, mid);
    for (s = 0; s < n; s++) {
        if (m->linear) linear_derivatives(m, x, u, in.Pm, k1); else derivatives(m, x, &in, k1);
        for (i = 0; i < 5; i++) xs[i] = x[i] + half * k1[i];
        if (m->linear) linear_derivatives(m, xs, u, in.Pm, k2); else derivatives(m, xs, &in, k2);
        for (i = 0; i < 5; i++) xs[i] = x[i] + half * k2[i];
        if (m->linear) linear_derivatives(m, xs, u, in.Pm, k3); else derivatives(m, xs, &in, k3);
        for (i = 0; i < 5; i++) xs[i] = x[i] + dt * k3[i];
        if (m->linear) linear_derivatives(m, xs, u, in.Pm, k4); else derivatives(m, xs, &in, k4);
        for (i = 0; i < 5; i++) x[i] += sixth * (k1[i] + 2.0 * (k2[i] + k3[i]) + k4[i]);
    }
}

UPFC_INTERNAL ModelStatus model_step(ModelData *m, double t, double h, const ModelLogger *lg) {
    double u[4], x[5], t_end = t + h, a = t;
    double need = ceil(h / m->max_internal_step - 1e-9);
    int substeps, i, k;
    if (need < m->substeps) need = m->substeps;
    held_input(m, u);
    for (i = 0; i < 4; i++) {
        if (!upfc_isfinite(u[i]))
            return upfc_error(lg, "non-finite input (mE, deltaE, mB, deltaB) = (%g, %g, %g, %g)", u[0], u[1], u[2],
                              u[3]);
    }
    if (!(need < MAX_STEP_SUBSTEPS))
        return upfc_error(lg, "step h=%.17g s needs %g RK4 sub-steps (substeps=%d, max_internal_step=%g s): expected "
                          "fewer than %g per communication step", h, need, m->substeps, m->max_internal_step,
                          MAX_STEP_SUBSTEPS);
    substeps = (int)need;
    memcpy(x, m->x, sizeof x);
    for (k = 0; k <= m->n_events; k++) {
        double b;
        if (k < m->n_events) {
            double e = m->events[k];
            if (!(t + CUT_TOLERANCE < e && e < t_end - CUT_TOLERANCE)) continue;
            b = e;
        } else {
            b = t_end;
        }
        {
            double pieces = ceil(substeps * (b - a) / h - 1e-9);
            rk4(m, x, u, a, b, pieces > 1.0 ? (int)pieces : 1);
        }
        a = b;
    }
    for (i = 0; i < 5; i++) {
        if (!upfc_isfinite(x[i]))
            return upfc_error(lg, "the plant state became non-finite at t=%.17g s: (%g, %g, %g, %g, %g)", t_end, x[0],
                              x[1], x[2], x[3], x[4]);
    }
    memcpy(m->x, x, sizeof x);
    m->time = t_end;
    m->cache_valid = 0;
    return MODEL_OK;
}

/* ---- a restored state (FMU state) -------------------------------------------------------------------------- */

static int is_flag(int v) { return v == 0 || v == 1; }

UPFC_INTERNAL ModelStatus model_check(const ModelData *m, int started, const ModelLogger *lg) {
    static const char *const OPTION_NAMES[5] = {"topology", "series", "angle_reference", "pe2_location", "off_nominal"};
    const char *const options[5] = {m->topology, m->series, m->angle_reference, m->pe2_location, m->off_nominal};
    const double inputs[5] = {m->dmE, m->ddeltaE, m->dmB_kpe2, m->dmB_damping, m->ddeltaB};
    int i;
    for (i = 0; i < 5; i++) {
        if (!memchr(options[i], '\0', OPTION_LEN))
            return upfc_error(lg, "String parameter %s is not terminated within %d characters", OPTION_NAMES[i],
                              OPTION_LEN);
    }
    if (!(is_flag(m->linear) && is_flag(m->configured) && is_flag(m->dirty) && is_flag(m->cache_valid)
          && is_flag(m->from_bus) && is_flag(m->pe2_at_bus) && is_flag(m->fix_vb) && m->topo >= 0 && m->topo <= 2
          && (m->s == 0.0 || m->s == 1.0 || m->s == -1.0) && m->n_events >= 0 && m->n_events <= 3))
        return upfc_error(lg, "a flag, option index or event count is out of range (linear=%d, topology index %d, "
                          "%d events)", m->linear, m->topo, m->n_events);
    if (!(all_finite(inputs, 5) && all_finite(m->x, 5) && upfc_isfinite(m->time) && upfc_isfinite(m->pm_event)
          && is_flag(m->faulted_event) && m->reserved_event == 0))
        return upfc_error(lg, "non-finite input, time, plant state or Pm, or a fault flag out of range");
    if (started && !(m->configured && !m->dirty))
        return upfc_error(lg, "the instance is past initialisation but its model is not built");
    if (m->cache_valid && !m->configured) return upfc_error(lg, "outputs cached for a model that is not built");
    if (!m->configured) return MODEL_OK; /* parameters not yet checked: they are when the model is built */
    if (!m->dirty) { /* built from the parameters it holds: they must pass, and select what is stored */
        Options o;
        double ev[3];
        int n;
        if (validate(m, &o, lg) != MODEL_OK) return MODEL_ERROR;
        if (o.topo != m->topo || o.s != m->s || o.from_bus != m->from_bus || o.pe2_at_bus != m->pe2_at_bus
            || o.fix_vb != m->fix_vb)
            return upfc_error(lg, "the stored option indices do not match the String parameters");
        n = scenario_events(m, ev);
        if (n != m->n_events || memcmp(ev, m->events, sizeof(double) * (size_t)n) != 0)
            return upfc_error(lg, "the stored event instants do not match the scenario parameters");
    }
    return check_built(m, lg);
}

/* ---- Model Exchange ---------------------------------------------------------------------------------------- */

UPFC_INTERNAL size_t model_n_states(void) { return 5; }

UPFC_INTERNAL void model_get_states(const ModelData *m, double *x) { memcpy(x, m->x, sizeof m->x); }

UPFC_INTERNAL ModelStatus model_set_states(ModelData *m, const double *x, const ModelLogger *lg) {
    int i;
    for (i = 0; i < 5; i++)
        if (!upfc_isfinite(x[i]))
            return upfc_error(lg, "plant state %d = %g is not finite (delta, dw, Eqp, Efd, Vdc)", i + 1, x[i]);
    memcpy(m->x, x, sizeof m->x);
    m->cache_valid = 0;
    return MODEL_OK;
}

UPFC_INTERNAL void model_set_time(ModelData *m, double t) {
    m->time = t;
    m->cache_valid = 0;
}

UPFC_INTERNAL ModelStatus model_derivatives(ModelData *m, double *dx, const ModelLogger *lg) {
    double u[4];
    int i;
    if (!m->configured) return upfc_error(lg, "derivatives asked for before the model was configured");
    held_input(m, u);
    if (m->linear) {
        linear_derivatives(m, m->x, u, m->pm_event, dx);
    } else {
        HeldInput in;
        in.mE = u[0]; in.mB = u[2];
        in.cE = cos(u[1]); in.sE = sin(u[1]); in.cB = cos(u[3]); in.sB = sin(u[3]);
        in.Pm = m->pm_event;
        in.faulted = m->faulted_event;
        derivatives(m, m->x, &in, dx);
    }
    for (i = 0; i < 5; i++)
        if (!upfc_isfinite(dx[i]))
            return upfc_error(lg, "the plant's derivatives became non-finite at t=%.17g s: (%g, %g, %g, %g, %g)",
                              m->time, dx[0], dx[1], dx[2], dx[3], dx[4]);
    return MODEL_OK;
}

UPFC_INTERNAL int model_event_update(ModelData *m, double t, double *next) {
    int k;
    m->pm_event = pm_at(m, t + EVENT_TOLERANCE);
    m->faulted_event = faulted_at(m, t + EVENT_TOLERANCE);
    m->cache_valid = 0;
    for (k = 0; k < m->n_events; k++) {
        if (m->events[k] > t + EVENT_TOLERANCE) { *next = m->events[k]; return 1; }
    }
    return 0;
}
