/* Rotor: the motor's inertia driven by its torque, braked by its viscous
 * friction and by the cable it winds. */
#include "arm.h"

double rotor_acceleration(double inertia, double torque, double viscous, double velocity,
                          double cable_torque_on_rotor) {
    return (torque - viscous * velocity - cable_torque_on_rotor) / inertia;
}
