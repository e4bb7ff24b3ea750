/* Motors: a saturated torque command through a first-order current-loop
 * lag, with torque ripple periodic in the motor angle. */
#include <math.h>

#include "arm.h"

double motor_saturate(double command, double limit) {
    return command > limit ? limit : (command < -limit ? -limit : command);
}

/* d(torque)/dt of the current loop; a zero bandwidth means an ideal loop. */
double motor_lag_rate(double bandwidth, double command, double torque) {
    return bandwidth * (command - torque);
}

double motor_ripple(double torque, double ripple, double periods, double motor_angle) {
    return torque * (1.0 + ripple * sin(periods * motor_angle));
}
