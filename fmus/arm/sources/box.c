/* box.c: a box on the floor pushed by the arm's links (whole-arm contact).
 *
 * The box slides and turns on a horizontal floor (planar: x, y, yaw), with
 * Coulomb friction mu m g against its velocity and a friction moment
 * mu m g r_f against its turning (both smoothed by tanh). Each link is a
 * capsule, sampled as balls along the segment between consecutive frame
 * origins (and on to the tool); a ball touching the box gets the same
 * penalty spring-damper and Coulomb friction as contact.c, applied with
 * opposite signs to the link (as a force at the ball's centre) and to the
 * box (its horizontal part, and its moment about the box's vertical axis;
 * the floor takes the vertical part). */
#include <math.h>
#include <string.h>

#include "arm.h"

/* The penalty contact of one ball (centre p, velocity v) with the box. */
static int ball_box(const box_params *bp, const double state[6], const double p[3], const double v[3],
                    double force[3], double *energy, double *dissipation) {
    double c = cos(state[2]), s = sin(state[2]), half[3], d[3], local[3], closest[3], n_local[3], n[3];
    double dist = 0.0, depth, rel[3], vn = 0.0, vt[3], vt_norm = 0.0, fn, ft, arm_x, arm_y;
    int k;
    half[0] = 0.5 * bp->size[0]; half[1] = 0.5 * bp->size[1]; half[2] = 0.5 * bp->size[2];
    d[0] = p[0] - state[0]; d[1] = p[1] - state[1]; d[2] = p[2] - (bp->floor + half[2]);
    local[0] = c * d[0] + s * d[1]; local[1] = -s * d[0] + c * d[1]; local[2] = d[2];
    for (k = 0; k < 3; k++) {
        closest[k] = local[k] < -half[k] ? -half[k] : (local[k] > half[k] ? half[k] : local[k]);
        n_local[k] = local[k] - closest[k];
        dist += n_local[k] * n_local[k];
    }
    dist = sqrt(dist);
    if (dist > 0.0) {
        for (k = 0; k < 3; k++) n_local[k] /= dist;
        depth = bp->radius - dist;
    } else {            /* the ball's centre is inside: out through the nearest face */
        int face = 0;
        double gap = half[0] - fabs(local[0]);
        for (k = 1; k < 3; k++) if (half[k] - fabs(local[k]) < gap) { gap = half[k] - fabs(local[k]); face = k; }
        memset(n_local, 0, sizeof n_local);
        n_local[face] = local[face] >= 0.0 ? 1.0 : -1.0;
        depth = bp->radius + gap;
    }
    if (depth <= 0.0) return 0;
    n[0] = c * n_local[0] - s * n_local[1]; n[1] = s * n_local[0] + c * n_local[1]; n[2] = n_local[2];
    arm_x = p[0] - state[0]; arm_y = p[1] - state[1];
    rel[0] = v[0] - (state[3] - state[5] * arm_y);      /* ball minus box point: v_b + w x r */
    rel[1] = v[1] - (state[4] + state[5] * arm_x);
    rel[2] = v[2];
    for (k = 0; k < 3; k++) vn += n[k] * rel[k];
    for (k = 0; k < 3; k++) { vt[k] = rel[k] - vn * n[k]; vt_norm += vt[k] * vt[k]; }
    vt_norm = sqrt(vt_norm);
    fn = bp->stiffness * depth - bp->damping * vn;
    if (fn < 0.0) fn = 0.0;
    ft = bp->friction * fn * (bp->friction_velocity > 0.0 ? tanh(vt_norm / bp->friction_velocity) : 1.0);
    for (k = 0; k < 3; k++) force[k] = fn * n[k] - (vt_norm > 0.0 ? ft * vt[k] / vt_norm : 0.0);
    *energy += 0.5 * bp->stiffness * depth * depth;
    *dissipation += (fn - bp->stiffness * depth) * (-vn) + ft * vt_norm;
    return 1;
}

void box_contact(const box_params *bp, const double state[6], const double *q, const double *qd,
                 double *tau_joint, box_result *out) {
    double W[NJ + 1][9], o[NJ + 1][3];
    int seg, j, k;
    memset(out, 0, sizeof *out);
    mb_world_frames(q, W, o);
    for (seg = 0; seg < NJ; seg++) {
        /* Segment o_seg -> o_(seg+1) (frame origins; the last ends at the
         * tool) is rigid in the frame at its end, which joints 0..seg+1 move
         * (0..NJ-1 for the tool's). */
        int m, last = seg + 1 < NJ ? seg + 1 : NJ - 1;
        for (m = 0; m < bp->points; m++) {
            double frac = (m + 0.5) / bp->points, p[3], v[3] = {0, 0, 0}, f[3] = {0, 0, 0}, J[3 * NJ];
            for (k = 0; k < 3; k++) p[k] = o[seg][k] + frac * (o[seg + 1][k] - o[seg][k]);
            for (j = 0; j <= last; j++) {           /* the point's Jacobian: z_(j-1) x (p - o_(j-1)), or z_(j-1) */
                double z[3] = {0, 0, 1}, origin[3] = {0, 0, 0}, r[3], col[3];
                if (j > 0) for (k = 0; k < 3; k++) { z[k] = W[j - 1][3 * k + 2]; origin[k] = o[j - 1][k]; }
                for (k = 0; k < 3; k++) r[k] = p[k] - origin[k];
                mb_axis_velocity(j, z, r, col);
                for (k = 0; k < 3; k++) { J[NJ * k + j] = col[k]; v[k] += col[k] * qd[j]; }
            }
            if (!ball_box(bp, state, p, v, f, &out->energy, &out->dissipation)) continue;
            out->touching += 1;
            if (seg == NJ - 1) out->touching_last += 1;
            for (j = 0; j <= last; j++)
                for (k = 0; k < 3; k++) {
                    tau_joint[j] += J[NJ * k + j] * f[k];
                    out->joint_torque[j] += J[NJ * k + j] * f[k];
                }
            out->force[0] -= f[0]; out->force[1] -= f[1];          /* on the box */
            out->moment -= (p[0] - state[0]) * f[1] - (p[1] - state[1]) * f[0];
            for (k = 0; k < 3; k++) out->arm_force[k] += f[k];
        }
    }
}

/* The box's accelerations and the floor's dissipation. */
void box_rates(const box_params *bp, const double state[6], const box_result *contact, double rates[3],
               double *floor_dissipation) {
    double g = 9.81, speed = sqrt(state[3] * state[3] + state[4] * state[4]);
    double friction = bp->floor_friction * bp->mass * g, scale, moment, inertia, reach;
    inertia = bp->mass * (bp->size[0] * bp->size[0] + bp->size[1] * bp->size[1]) / 12.0;
    reach = (bp->size[0] + bp->size[1]) / 6.0;      /* friction moment arm of a uniform footprint, roughly */
    scale = speed > 0.0 ? friction * tanh(speed / bp->floor_velocity) / speed : 0.0;
    moment = friction * reach * tanh(state[5] * reach / bp->floor_velocity);
    rates[0] = (contact->force[0] - scale * state[3]) / bp->mass;
    rates[1] = (contact->force[1] - scale * state[4]) / bp->mass;
    rates[2] = (contact->moment - moment) / inertia;
    *floor_dissipation = scale * speed * speed + moment * state[5];
}

double box_kinetic_energy(const box_params *bp, const double state[6]) {
    double inertia = bp->mass * (bp->size[0] * bp->size[0] + bp->size[1] * bp->size[1]) / 12.0;
    return 0.5 * bp->mass * (state[3] * state[3] + state[4] * state[4]) + 0.5 * inertia * state[5] * state[5];
}
