/* Each output is its input plus one (a Boolean negated): every FMI 3.0 type through one FMU. */
#include "cm_model.h"

cm_status cm_model_check(cm_instance *inst) {
    (void)inst;
    return CM_OK;
}

void cm_model_start(cm_instance *inst) { (void)inst; }

void cm_model_derivatives(cm_instance *inst, double t, const double *x, double *dx) {
    (void)inst;
    (void)t;
    (void)x;
    (void)dx;
}

cm_status cm_model_outputs(cm_instance *inst) {
    inst->r[VR_out_int8] = inst->r[VR_in_int8] + 1.0;
    inst->r[VR_out_uint8] = inst->r[VR_in_uint8] + 1.0;
    inst->r[VR_out_int16] = inst->r[VR_in_int16] + 1.0;
    inst->r[VR_out_uint16] = inst->r[VR_in_uint16] + 1.0;
    inst->r[VR_out_int32] = inst->r[VR_in_int32] + 1.0;
    inst->r[VR_out_uint32] = inst->r[VR_in_uint32] + 1.0;
    inst->r[VR_out_int64] = inst->r[VR_in_int64] + 1.0;
    inst->r[VR_out_uint64] = inst->r[VR_in_uint64] + 1.0;
    inst->r[VR_out_float32] = inst->r[VR_in_float32] + 1.0;
    inst->r[VR_out_boolean] = inst->r[VR_in_boolean] != 0.0 ? 0.0 : 1.0;
    return CM_OK;
}
