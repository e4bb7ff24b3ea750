/* String variables: mode = prefix + command, and its length. */
#include <stdio.h>
#include <string.h>

#include "cm_model.h"

cm_status cm_model_check(cm_instance *inst) {
    if (strlen(inst->s[SLOT_prefix]) > 64) {
        cm_log(inst, CM_ERROR, "logStatusError", "prefix is longer than 64 bytes");
        return CM_ERROR;
    }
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
    snprintf(inst->s[SLOT_mode], CM_STRING_LENGTH, "%s%s", inst->s[SLOT_prefix], inst->s[SLOT_command]);
    inst->r[VR_length] = (double)strlen(inst->s[SLOT_mode]);
    return CM_OK;
}
