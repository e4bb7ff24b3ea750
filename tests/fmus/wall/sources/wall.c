/* A mass on a penalty wall (x > 0 inside): m v' = F - F_wall, with the wall's energy books. */
#include <math.h>

#include "cm_model.h"

enum { X, V, WORK, TAKEN };

cm_status cm_model_check(cm_instance *inst) {
    const double *r = inst->r;
    if (!(r[VR_m] > 0.0) || r[VR_k] < 0.0 || r[VR_c] < 0.0 || r[VR_defect] < 0.0) {
        cm_log(inst, CM_ERROR, "logStatusError", "need m > 0 and k, c, defect >= 0");
        return CM_ERROR;
    }
    return CM_OK;
}

void cm_model_start(cm_instance *inst) {
    inst->x[X] = inst->r[VR_x0];
    inst->x[V] = inst->r[VR_v0];
    inst->x[WORK] = 0.0;
    inst->x[TAKEN] = 0.0;
}

/* The wall's push on the mass at depth x and speed v (>= 0: a wall never pulls). */
static double wall_force(const double *r, double x, double v) {
    if (x <= 0.0) return 0.0;
    double stiffness = v < 0.0 ? r[VR_k] * (1.0 + r[VR_defect]) : r[VR_k];
    double push = stiffness * x + r[VR_c] * v;
    return push > 0.0 ? push : 0.0;
}

void cm_model_derivatives(cm_instance *inst, double t, const double *x, double *dx) {
    const double *r = inst->r;
    double f = wall_force(r, x[X], x[V]);
    double depth = x[X] > 0.0 ? x[X] : 0.0;
    (void)t;
    dx[X] = x[V];
    dx[V] = (r[VR_F] - f) / r[VR_m];
    dx[WORK] = r[VR_F] * x[V];
    if (r[VR_naive_books] != 0.0) /* what the damper alone would dissipate */
        dx[TAKEN] = f > 0.0 ? r[VR_c] * x[V] * x[V] : 0.0;
    else /* power into the wall less its spring's */
        dx[TAKEN] = f * x[V] - r[VR_k] * depth * x[V];
}

cm_status cm_model_outputs(cm_instance *inst) {
    double *r = inst->r;
    const double *x = inst->x;
    double depth = x[X] > 0.0 ? x[X] : 0.0;
    r[VR_x] = x[X];
    r[VR_v] = x[V];
    r[VR_F_wall] = wall_force(r, x[X], x[V]);
    r[VR_E_wall] = 0.5 * r[VR_k] * depth * depth;
    r[VR_E] = 0.5 * r[VR_m] * x[V] * x[V] + r[VR_E_wall];
    r[VR_W] = x[WORK];
    r[VR_D] = x[TAKEN];
    if (!isfinite(x[X]) || !isfinite(x[V])) {
        cm_log(inst, CM_ERROR, "logStatusError", "state is not finite at t=%g", inst->time);
        return CM_ERROR;
    }
    return CM_OK;
}
