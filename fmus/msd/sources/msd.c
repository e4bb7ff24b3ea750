/* Mass-spring-damper: m x'' + c x' + k x = F, with its energy balance. */
#include <math.h>

#include "cm_model.h"

enum { X, V, WORK, DISSIPATED };

cm_status cm_model_check(cm_instance *inst) {
    const double *r = inst->r;
    if (!(r[VR_m] > 0.0)) {
        cm_log(inst, CM_ERROR, "logStatusError", "parameter m must be > 0, got %g", r[VR_m]);
        return CM_ERROR;
    }
    if (r[VR_k] < 0.0 || r[VR_c] < 0.0) {
        cm_log(inst, CM_ERROR, "logStatusError",
               "parameters k and c must be >= 0, got k=%g c=%g", r[VR_k], r[VR_c]);
        return CM_ERROR;
    }
    return CM_OK;
}

void cm_model_start(cm_instance *inst) {
    inst->x[X] = inst->r[VR_x0];
    inst->x[V] = inst->r[VR_v0];
    inst->x[WORK] = 0.0;
    inst->x[DISSIPATED] = 0.0;
}

void cm_model_derivatives(cm_instance *inst, double t, const double *x, double *dx) {
    const double *r = inst->r;
    double force = r[VR_F];
    (void)t;
    dx[X] = x[V];
    dx[V] = (force - r[VR_c] * x[V] - r[VR_k] * x[X]) / r[VR_m];
    dx[WORK] = force * x[V];
    dx[DISSIPATED] = r[VR_c] * x[V] * x[V];
}

cm_status cm_model_outputs(cm_instance *inst) {
    double *r = inst->r;
    const double *x = inst->x;
    r[VR_x] = x[X];
    r[VR_v] = x[V];
    r[VR_E] = 0.5 * r[VR_m] * x[V] * x[V] + 0.5 * r[VR_k] * x[X] * x[X];
    r[VR_W] = x[WORK];
    r[VR_D] = x[DISSIPATED];
    if (!isfinite(x[X]) || !isfinite(x[V])) {
        cm_log(inst, CM_ERROR, "logStatusError", "state is not finite at t=%g", inst->time);
        return CM_ERROR;
    }
    return CM_OK;
}
