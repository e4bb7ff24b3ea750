/* Stiff two-stage linear chain: x_fast' = -k_fast (x_fast - u), x_slow' = -k_slow (x_slow - x_fast). */
#include "cm_model.h"

cm_status cm_model_check(cm_instance *inst) {
    if (!(inst->r[VR_k_fast] > 0.0) || !(inst->r[VR_k_slow] > 0.0)) {
        cm_log(inst, CM_ERROR, "logStatusError", "k_fast and k_slow must be > 0");
        return CM_ERROR;
    }
    return CM_OK;
}

void cm_model_start(cm_instance *inst) {
    inst->x[0] = inst->r[VR_x_fast];
    inst->x[1] = inst->r[VR_x_slow];
}

void cm_model_derivatives(cm_instance *inst, double t, const double *x, double *dx) {
    (void)t;
    dx[0] = -inst->r[VR_k_fast] * (x[0] - inst->r[VR_u]);
    dx[1] = -inst->r[VR_k_slow] * (x[1] - x[0]);
}

cm_status cm_model_outputs(cm_instance *inst) {
    (void)inst;  /* the outputs are the states */
    return CM_OK;
}
