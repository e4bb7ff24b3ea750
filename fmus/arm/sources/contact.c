/* contact.c: penalty contact between the tool (a ball of radius r at the
 * toolplate origin) and a rigid curved surface, a sphere or an infinite
 * cylinder, whose pose and radius the controller does not know.
 *
 * Penetration depth d = (R + r) - distance >= 0 along the outward normal n;
 * normal force F_n = max(0, k d + c d'), d' = -n . v (a spring-damper that
 * can push, never pull); Coulomb friction mu F_n opposing the tangential
 * velocity, smoothed by tanh(|v_t| / v_s). With the spring's energy
 * E = 1/2 k d^2 counted as stored, the power the contact takes out of the
 * arm is dE/dt + (F_n - k d) d' + mu F_n |v_t| tanh(|v_t| / v_s), the last two
 * never negative: the contact dissipates. */
#include <math.h>
#include <string.h>

#include "arm.h"

void contact_surface(int shape, const double centre[3], const double axis[3], double radius,
                     double tool_radius, double stiffness, double damping, double friction,
                     double friction_velocity, const double tip[3], const double v[3],
                     contact_result *out) {
    double d[3], along = 0.0, dist = 0.0, depth, rate, vn = 0.0, vt[3], vt_norm = 0.0, fn, ft;
    int k;
    memset(out, 0, sizeof *out);
    if (shape == 0) return;
    for (k = 0; k < 3; k++) d[k] = tip[k] - centre[k];
    if (shape == 2) {               /* cylinder: distance from its axis */
        double norm = sqrt(axis[0] * axis[0] + axis[1] * axis[1] + axis[2] * axis[2]);
        for (k = 0; k < 3; k++) along += d[k] * axis[k] / norm;
        for (k = 0; k < 3; k++) d[k] -= along * axis[k] / norm;
    }
    for (k = 0; k < 3; k++) dist += d[k] * d[k];
    dist = sqrt(dist);
    if (dist <= 0.0) return;        /* at the centre: no defined normal (and deep inside) */
    for (k = 0; k < 3; k++) out->normal[k] = d[k] / dist;
    depth = radius + tool_radius - dist;
    if (depth <= 0.0) return;
    for (k = 0; k < 3; k++) vn += out->normal[k] * v[k];
    rate = -vn;
    for (k = 0; k < 3; k++) {
        vt[k] = v[k] - vn * out->normal[k];
        vt_norm += vt[k] * vt[k];
    }
    vt_norm = sqrt(vt_norm);
    fn = stiffness * depth + damping * rate;
    if (fn < 0.0) fn = 0.0;
    ft = friction * fn * (friction_velocity > 0.0 ? tanh(vt_norm / friction_velocity) : 1.0);
    for (k = 0; k < 3; k++)
        out->force[k] = fn * out->normal[k] - (vt_norm > 0.0 ? ft * vt[k] / vt_norm : 0.0);
    out->depth = depth;
    out->normal_force = fn;
    out->energy = 0.5 * stiffness * depth * depth;
    out->dissipation = (fn - stiffness * depth) * rate + ft * vt_norm;
    out->in_contact = 1;
}
