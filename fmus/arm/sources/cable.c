/* Cable: a spring-damper between the motor side and the link side, in motor
 * coordinates (stretch = theta_m - j2mp q). */
#include "arm.h"

double cable_torque(double stiffness, double damping, double stretch, double stretch_rate) {
    return stiffness * stretch + damping * stretch_rate;
}

double cable_energy(double stiffness, double stretch) {
    return 0.5 * stiffness * stretch * stretch;
}
