/* Bouncing ball with state, time and input events, for the model-exchange tests. */
#include <math.h>

#include "cm_model.h"

cm_status cm_model_check(cm_instance *inst) {
    double e = inst->r[VR_e], g = inst->r[VR_g];
    if (!(e >= 0.0 && e <= 1.0) || !(g > 0.0)) {
        cm_log(inst, CM_ERROR, "logStatusError", "need 0 <= e <= 1 and g > 0, got e=%g, g=%g", e, g);
        return CM_ERROR;
    }
    return CM_OK;
}

void cm_model_start(cm_instance *inst) {
    inst->x[0] = inst->r[VR_h];
    inst->x[1] = inst->r[VR_v];
    inst->r[VR_bounces] = 0.0;
    inst->r[VR_resting] = 0.0;
    inst->next_event_time = inst->r[VR_push_time] >= 0.0 ? inst->r[VR_push_time] : NAN;
}

void cm_model_derivatives(cm_instance *inst, double t, const double *x, double *dx) {
    (void)t;
    if (inst->r[VR_resting] != 0.0) {
        dx[0] = dx[1] = 0.0;
        return;
    }
    dx[0] = x[1];
    dx[1] = inst->r[VR_lift] - inst->r[VR_g];
}

void cm_model_event_indicators(cm_instance *inst, double *z) {
    z[0] = inst->r[VR_resting] != 0.0 ? 1.0 : inst->x[0];  /* the floor: h crosses 0 */
}

cm_status cm_model_event_update(cm_instance *inst) {
    double *x = inst->x;
    if (isfinite(inst->next_event_time) && inst->time >= inst->next_event_time - 1e-12) {
        x[1] += inst->r[VR_push_dv];  /* the push */
        inst->r[VR_resting] = 0.0;
        inst->next_event_time = NAN;
    }
    if (inst->r[VR_resting] != 0.0 && inst->r[VR_lift] > inst->r[VR_g]) {
        inst->r[VR_resting] = 0.0;  /* lifted off the floor */
    }
    if (inst->r[VR_resting] == 0.0 && x[0] <= 0.0 && x[1] < 0.0) {
        x[0] = 0.0;
        x[1] = -inst->r[VR_e] * x[1];
        inst->r[VR_bounces] += 1.0;
        if (x[1] < inst->r[VR_v_min]) {
            x[1] = 0.0;
            inst->r[VR_resting] = 1.0;
        }
        if (inst->r[VR_max_bounces] > 0.0 && inst->r[VR_bounces] >= inst->r[VR_max_bounces]) {
            cm_request_termination(inst, "the ball ends the simulation after %g bounces at t=%g",
                                   inst->r[VR_bounces], inst->time);
        }
    }
    return CM_OK;
}

cm_status cm_model_outputs(cm_instance *inst) {
    (void)inst;  /* h and v are the states; bounces and resting change in the event update */
    return CM_OK;
}
