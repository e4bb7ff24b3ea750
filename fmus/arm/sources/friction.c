/* Joint friction: viscous plus direction-dependent Coulomb, smoothed by tanh
 * near zero velocity so the dynamics stay smooth for the integrator. */
#include <math.h>

#include "arm.h"

double friction_torque(double velocity, double viscous, double coulomb_positive,
                       double coulomb_negative, double smoothing_velocity) {
    double s = smoothing_velocity > 0.0 ? tanh(velocity / smoothing_velocity)
                                        : (velocity > 0.0) - (velocity < 0.0);
    double coulomb = s > 0.0 ? coulomb_positive * s : coulomb_negative * s;
    return viscous * velocity + coulomb;
}
