/* Integration and bookkeeping shared by every plant: defaults, logging and
 * fixed-step RK4 with sub-steps (the FMU's internal solver). */
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <string.h>

#include "cm_model.h"

static const double cm_start_values[CM_NUM_REALS] = CM_START_VALUES;
const unsigned char cm_vr_types[CM_NUM_REALS] = CM_VR_TYPES;
const unsigned short cm_vr_counts[CM_NUM_REALS] = CM_VR_COUNTS;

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
    memcpy(inst->r, cm_start_values, sizeof cm_start_values);
    memset(inst->x, 0, sizeof inst->x);
    inst->time = 0.0;
    inst->initialized = 0;
    inst->inputs_changed = 0;
    inst->terminate_requested = 0;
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

cm_status cm_refresh_outputs(cm_instance *inst) {
    if (!inst->initialized || !inst->inputs_changed) {
        return CM_OK;
    }
    inst->inputs_changed = 0;
    return cm_model_outputs(inst);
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
    n = (long)ceil(h / max_substep - 1e-9);
    if (n < 1) n = 1;
    dt = h / (double)n;
    for (j = 0; j < n; j++) {
        rk4_substep(inst, t + j * dt, dt);
    }
    inst->time = t + h;
    inst->r[VR_time] = inst->time;
    inst->inputs_changed = 0;
    return cm_model_outputs(inst);
}
