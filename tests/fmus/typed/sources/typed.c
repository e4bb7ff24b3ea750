/* Integer and Boolean ports beside Float64 ones (the tests of typed ports). */
#include <math.h>

#include "cm_model.h"

cm_status cm_model_check(cm_instance *inst) {
    (void)inst;
    return CM_OK;
}

void cm_model_start(cm_instance *inst) { inst->x[0] = 0.0; }

void cm_model_derivatives(cm_instance *inst, double t, const double *x, double *dx) {
    (void)t;
    (void)x;
    dx[0] = inst->r[VR_gain] * inst->r[VR_u];
}

cm_status cm_model_outputs(cm_instance *inst) {
    inst->r[VR_x] = inst->x[0];
    inst->r[VR_level] = floor(inst->x[0]) + (inst->r[VR_enable] != 0.0 ? inst->r[VR_increment] : 0.0);
    inst->r[VR_above] = inst->x[0] > inst->r[VR_limit] ? 1.0 : 0.0;
    return CM_OK;
}
