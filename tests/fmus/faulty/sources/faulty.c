/* Integrator with fault injection, for the engine's fault-handling tests. */
#include <math.h>

#include "cm_model.h"

static int reached(const cm_instance *inst, double when) {
    return when >= 0.0 && inst->time >= when - 1e-12;
}

cm_status cm_model_check(cm_instance *inst) {
    if (inst->r[VR_gain] < 0.0) {
        cm_log(inst, CM_ERROR, "logStatusError", "gain must be >= 0, got %g", inst->r[VR_gain]);
        return CM_ERROR;
    }
    return CM_OK;
}

void cm_model_start(cm_instance *inst) { inst->x[0] = 0.0; }

void cm_model_derivatives(cm_instance *inst, double t, const double *x, double *dx) {
    (void)t;
    (void)x;
    dx[0] = inst->r[VR_gain] * inst->r[VR_u];
}

cm_status cm_model_outputs(cm_instance *inst) {
    inst->r[VR_direct] = inst->r[VR_gain] * inst->r[VR_u];
    inst->r[VR_y] = reached(inst, inst->r[VR_nan_time]) ? NAN : inst->x[0];
    if (reached(inst, inst->r[VR_error_time])) {
        cm_log(inst, CM_ERROR, "logStatusError", "injected fault at t=%g", inst->time);
        return CM_ERROR;
    }
    if (inst->initialized && !inst->terminate_requested && reached(inst, inst->r[VR_terminate_time])) {
        cm_request_termination(inst, "the model ends the simulation at t=%g (terminate_time)", inst->time);
    }
    if (reached(inst, inst->r[VR_warning_time])) {
        cm_log(inst, CM_WARNING, "logStatusWarning", "injected warning at t=%g", inst->time);
        return CM_WARNING;
    }
    return CM_OK;
}
