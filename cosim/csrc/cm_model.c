/* Integration and bookkeeping shared by every plant: defaults, logging and
 * fixed-step Runge-Kutta sub-steps, RK4 or Dormand and Prince's fifth order
 * (the FMU's internal solver). */
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <string.h>

#include "cm_model.h"

static const double cm_start_values[CM_NUM_REALS] = CM_START_VALUES;
const unsigned char cm_vr_types[CM_NUM_REALS] = CM_VR_TYPES;
const unsigned short cm_vr_counts[CM_NUM_REALS] = CM_VR_COUNTS;
const short cm_vr_slots[CM_NUM_REALS] = CM_VR_SLOTS;
static const char *const cm_string_starts[CM_STRING_STORAGE] = CM_STRING_STARTS;

void cm_log(cm_instance *inst, cm_status status, const char *category,
            const char *format, ...) {
    char message[1024];
    va_list args;
    /* Errors are always reported; the rest only when the importer asked. */
    if (!inst->log || (!inst->logging_on && status < CM_WARNING)) {
        return;
    }
    va_start(args, format);
    vsnprintf(message, sizeof message, format, args);
    va_end(args);
    inst->log(inst, status, category, message);
}

void cm_set_defaults(cm_instance *inst) {
    int i;
    memcpy(inst->r, cm_start_values, sizeof cm_start_values);
    for (i = 0; i < CM_STRING_STORAGE; i++) {
        strncpy(inst->s[i], cm_string_starts[i], CM_STRING_LENGTH - 1);
        inst->s[i][CM_STRING_LENGTH - 1] = '\0';
    }
    memset(inst->x, 0, sizeof inst->x);
    inst->time = 0.0;
    inst->initialized = 0;
    inst->inputs_changed = 0;
    inst->terminate_requested = 0;
    inst->next_event_time = NAN;
}

void cm_request_termination(cm_instance *inst, const char *format, ...) {
    char message[1024];
    va_list args;
    inst->terminate_requested = 1;
    if (!inst->log) {
        return;
    }
    /* Logged whatever the importer asked: it is the only place the reason can go. */
    va_start(args, format);
    vsnprintf(message, sizeof message, format, args);
    va_end(args);
    inst->log(inst, CM_OK, "logEvents", message);
}

long cm_count_values(const unsigned int *vr, size_t nvr, cm_type type, size_t *bad) {
    size_t i;
    long total = 0;
    for (i = 0; i < nvr; i++) {
        if (vr[i] >= CM_NUM_REALS || cm_vr_types[vr[i]] != type || cm_vr_counts[vr[i]] == 0) {
            *bad = i;
            return -1;
        }
        total += cm_vr_counts[vr[i]];
    }
    return total;
}

static void rk4_substep(cm_instance *inst, double t, double dt) {
    double *k1 = inst->work[0], *k2 = inst->work[1], *k3 = inst->work[2];
    double *k4 = inst->work[3], *xs = inst->work[4];
    double *x = inst->x;
    int i;
    cm_model_derivatives(inst, t, x, k1);
    for (i = 0; i < CM_NUM_STATES; i++) xs[i] = x[i] + 0.5 * dt * k1[i];
    cm_model_derivatives(inst, t + 0.5 * dt, xs, k2);
    for (i = 0; i < CM_NUM_STATES; i++) xs[i] = x[i] + 0.5 * dt * k2[i];
    cm_model_derivatives(inst, t + 0.5 * dt, xs, k3);
    for (i = 0; i < CM_NUM_STATES; i++) xs[i] = x[i] + dt * k3[i];
    cm_model_derivatives(inst, t + dt, xs, k4);
    for (i = 0; i < CM_NUM_STATES; i++) {
        x[i] += dt / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
    }
}

/* Dormand and Prince's fifth-order solution (Hairer, Norsett and Wanner, Solving ODEs I,
 * table II.5.2): six stages. The pair's seventh stage, first-same-as-last, serves only its
 * error estimate, which a fixed step does not use. A sub-step costs six derivatives against
 * RK4's four, for one order more: where RK4 needs two sub-steps, one may do. */
static const double DP5_C[6] = {0.0, 1.0 / 5.0, 3.0 / 10.0, 4.0 / 5.0, 8.0 / 9.0, 1.0};
static const double DP5_A[6][5] = {
    {0.0},
    {1.0 / 5.0},
    {3.0 / 40.0, 9.0 / 40.0},
    {44.0 / 45.0, -56.0 / 15.0, 32.0 / 9.0},
    {19372.0 / 6561.0, -25360.0 / 2187.0, 64448.0 / 6561.0, -212.0 / 729.0},
    {9017.0 / 3168.0, -355.0 / 33.0, 46732.0 / 5247.0, 49.0 / 176.0, -5103.0 / 18656.0},
};
static const double DP5_B[6] = {35.0 / 384.0, 0.0, 500.0 / 1113.0, 125.0 / 192.0, -2187.0 / 6784.0, 11.0 / 84.0};

static void dp5_substep(cm_instance *inst, double t, double dt) {
    double *k1 = inst->work[0], *k2 = inst->work[1], *k3 = inst->work[2], *k4 = inst->work[3];
    double *k5 = inst->work[4], *k6 = inst->work[5], *xs = inst->work[6];
    double *x = inst->x;
    const double(*a)[5] = DP5_A;
    const double *b = DP5_B;
    int i;
    /* Each stage's sum written out (no loop over the stages before it): the compiler then
     * vectorises it over the states, and the combinations cost a tenth of a derivative. */
    cm_model_derivatives(inst, t, x, k1);
    for (i = 0; i < CM_NUM_STATES; i++) xs[i] = x[i] + dt * (a[1][0] * k1[i]);
    cm_model_derivatives(inst, t + DP5_C[1] * dt, xs, k2);
    for (i = 0; i < CM_NUM_STATES; i++) xs[i] = x[i] + dt * (a[2][0] * k1[i] + a[2][1] * k2[i]);
    cm_model_derivatives(inst, t + DP5_C[2] * dt, xs, k3);
    for (i = 0; i < CM_NUM_STATES; i++) xs[i] = x[i] + dt * (a[3][0] * k1[i] + a[3][1] * k2[i] + a[3][2] * k3[i]);
    cm_model_derivatives(inst, t + DP5_C[3] * dt, xs, k4);
    for (i = 0; i < CM_NUM_STATES; i++)
        xs[i] = x[i] + dt * (a[4][0] * k1[i] + a[4][1] * k2[i] + a[4][2] * k3[i] + a[4][3] * k4[i]);
    cm_model_derivatives(inst, t + DP5_C[4] * dt, xs, k5);
    for (i = 0; i < CM_NUM_STATES; i++)
        xs[i] = x[i] + dt * (a[5][0] * k1[i] + a[5][1] * k2[i] + a[5][2] * k3[i] + a[5][3] * k4[i] + a[5][4] * k5[i]);
    cm_model_derivatives(inst, t + DP5_C[5] * dt, xs, k6);
    for (i = 0; i < CM_NUM_STATES; i++)  /* b[1] is zero */
        x[i] += dt * (b[0] * k1[i] + b[2] * k3[i] + b[3] * k4[i] + b[4] * k5[i] + b[5] * k6[i]);
}

#if CM_NUM_STATE_VRS > 0
static const unsigned int cm_state_vrs[CM_NUM_STATE_VRS] = CM_STATE_VRS;
static const unsigned int cm_derivative_vrs[CM_NUM_STATE_VRS] = CM_DERIVATIVE_VRS;
#endif

/* The state variables (fmu.toml's `state = true`) show inst->x. */
static void mirror_states(cm_instance *inst) {
#if CM_NUM_STATE_VRS > 0
    int i;
    for (i = 0; i < CM_NUM_STATE_VRS; i++) inst->r[cm_state_vrs[i]] = inst->x[i];
#else
    (void)inst;
#endif
}

static cm_status compute_outputs(cm_instance *inst) {
    mirror_states(inst);
    inst->inputs_changed = 0;
    return cm_model_outputs(inst);
}

cm_status cm_set_text(cm_instance *inst, unsigned int vr, const char *text) {
    if (!text || strlen(text) >= CM_STRING_LENGTH) {
        cm_log(inst, CM_ERROR, "logStatusError", "String %u: %s", vr,
               text ? "longer than CM_STRING_LENGTH - 1 bytes" : "NULL is not a string");
        return CM_ERROR;
    }
    strcpy(inst->s[cm_vr_slots[vr]], text);
    inst->inputs_changed = 1;
    return CM_OK;
}

#ifdef CM_INTERNAL_ORDER_VR
/* The sub-steps' order (the plant's parameter internal_order): 4 or 5, else 0 and an error. */
static int internal_order(cm_instance *inst) {
    const double order = inst->r[CM_INTERNAL_ORDER_VR];
    if (order == 4.0 || order == 5.0) return (int)order;
    cm_log(inst, CM_ERROR, "logStatusError",
           "parameter internal_order must be 4 (RK4) or 5 (Dormand-Prince), got %g", order);
    return 0;
}
#else
static int internal_order(cm_instance *inst) {
    (void)inst;
    return 4;
}
#endif

cm_status cm_finish_initialization(cm_instance *inst) {
    cm_status status = cm_model_check(inst);
    if (status <= CM_WARNING && !internal_order(inst)) status = CM_ERROR;
    if (status > CM_WARNING) return status;
    cm_model_start(inst);
    inst->initialized = 1;
    return compute_outputs(inst);
}

cm_status cm_refresh_outputs(cm_instance *inst) {
    if (!inst->initialized || !inst->inputs_changed) {
        return CM_OK;
    }
    return compute_outputs(inst);
}

void cm_set_time(cm_instance *inst, double t) {
    inst->time = t;
    inst->r[VR_time] = t;
    inst->inputs_changed = 1;  /* the outputs depend on time: recomputed before the next get */
}

void cm_set_states(cm_instance *inst, const double *x) {
    memcpy(inst->x, x, sizeof(double) * (CM_NUM_STATES));
    inst->inputs_changed = 1;
}

void cm_get_derivatives(cm_instance *inst, double *dx) {
    cm_model_derivatives(inst, inst->time, inst->x, dx);
#if CM_NUM_STATE_VRS > 0
    {
        int i;
        for (i = 0; i < CM_NUM_STATE_VRS; i++) inst->r[cm_derivative_vrs[i]] = dx[i];
    }
#endif
}

void cm_get_event_indicators(cm_instance *inst, double *z) {
#if CM_HAS_EVENTS && CM_NUM_EVENT_INDICATORS > 0
    int i;
    cm_model_event_indicators(inst, z);
    for (i = 0; i < CM_NUM_EVENT_INDICATORS; i++) inst->r[VR_event_indicator + i] = z[i];
#else
    (void)inst;
    (void)z;
#endif
}

cm_status cm_event_update(cm_instance *inst, cm_event_info *info) {
    double before[CM_STATE_STORAGE];
    cm_status status = CM_OK;
    memcpy(before, inst->x, sizeof before);
#if CM_HAS_EVENTS
    status = cm_model_event_update(inst);
#endif
    info->values_changed = memcmp(before, inst->x, sizeof before) != 0;
    info->next_time_defined = isfinite(inst->next_event_time);
    info->next_time = info->next_time_defined ? inst->next_event_time : 0.0;
    if (status <= CM_WARNING) {
        cm_status outputs = compute_outputs(inst);  /* discrete outputs change at events only */
        if (outputs > status) status = outputs;
    }
    return status;
}

cm_status cm_step(cm_instance *inst, double t, double h) {
    long n, j;
    double dt;
    if (!(h > 0.0) || !isfinite(h)) {
        cm_log(inst, CM_ERROR, "logStatusError",
               "communication step size must be positive and finite, got %g", h);
        return CM_ERROR;
    }
    if (inst->terminate_requested) {
        cm_log(inst, CM_ERROR, "logStatusError", "doStep after the model ended the simulation at t=%g", inst->time);
        return CM_ERROR;
    }
    /* The importer's time is authoritative: no drift from summing steps. */
    if (fabs(t - inst->time) > 1e-9 * (1.0 + fabs(t))) {
        cm_log(inst, CM_ERROR, "logStatusError",
               "doStep at t=%.17g but the model is at t=%.17g", t, inst->time);
        return CM_ERROR;
    }
#ifdef CM_INTERNAL_STEP_VR
    double max_substep = inst->r[CM_INTERNAL_STEP_VR];  /* the plant's parameter internal_step */
    if (!(max_substep > 0.0) || !isfinite(max_substep)) {
        cm_log(inst, CM_ERROR, "logStatusError", "internal_step must be positive and finite, got %g", max_substep);
        return CM_ERROR;
    }
#else
    double max_substep = CM_MAX_SUBSTEP;  /* [model] max_substep */
#endif
    const int order = internal_order(inst);  /* checked again: a parameter can be set after initialization */
    if (!order) return CM_ERROR;
    n = (long)ceil(h / max_substep - 1e-9);
    if (n < 1) n = 1;
#if CM_HAS_SUBSTEPS
    n = cm_model_substeps(inst, n);
#endif
    dt = h / (double)n;
#if CM_HAS_STEP_END
    inst->step_t0 = t;
    memcpy(inst->step_x0, inst->x, sizeof(double) * (CM_NUM_STATES));
    inst->in_step = 1;
#endif
    for (j = 0; j < n; j++) {
        if (order == 5) dp5_substep(inst, t + j * dt, dt);
        else rk4_substep(inst, t + j * dt, dt);
    }
#if CM_HAS_STEP_END
    inst->in_step = 0;
    cm_model_step_end(inst, t + h);
#endif
    inst->time = t + h;
    inst->r[VR_time] = inst->time;
    return compute_outputs(inst);
}
