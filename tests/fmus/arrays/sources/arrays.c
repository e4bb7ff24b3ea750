/* FMI 3.0 arrays: y' = gains * u, elementwise over three elements. */
#include <math.h>

#include "cm_model.h"

cm_status cm_model_check(cm_instance *inst) {
    (void)inst;
    return CM_OK;
}

void cm_model_start(cm_instance *inst) {
    int i;
    for (i = 0; i < SIZE_y; i++) inst->x[i] = 0.0;
}

void cm_model_derivatives(cm_instance *inst, double t, const double *x, double *dx) {
    int i;
    (void)t;
    (void)x;
    for (i = 0; i < SIZE_y; i++) dx[i] = inst->r[VR_gains + i] * inst->r[VR_u + i];
}

cm_status cm_model_outputs(cm_instance *inst) {
    int i;
    double total = 0.0;
    for (i = 0; i < SIZE_y; i++) {
        inst->r[VR_y + i] = inst->x[i];
        total += inst->x[i];
    }
    inst->r[VR_count] = floor(inst->x[0]);
    inst->r[VR_count + 1] = floor(inst->x[2]);
    inst->r[VR_total] = total;
    return CM_OK;
}
