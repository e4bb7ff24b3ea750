/* The arm plant assembled from its components.
 *
 * State: q, qd (link side), theta_m, omega_m (motor side), tau (the current
 * loop's torque), and four energy accumulators (input work, and dissipation
 * in joint friction, cables and motors). With `rigid` set the motor side is
 * slaved to the links (theta_m = j2mp q) and the rotors' inertia is
 * reflected into the links; the motor states then integrate j2mp qd so that
 * every output keeps its meaning.
 *
 * Energy: E = 1/2 qd^T H qd + 1/2 omega_m^T Jm omega_m + V(q) + cable springs
 * + the contact spring; dE/dt = tau_applied . omega_m - (friction + cable
 * damping + motor viscous + contact) power, which the accumulators integrate
 * with the state. The contact force acts on the tool: tau += J^T F.
 */
#include <math.h>
#include <string.h>

#include "arm.h"

enum { Q = 0, QD = NJ, TH = 2 * NJ, OM = 3 * NJ, TAU = 4 * NJ, WORK = 5 * NJ,
       D_FRICTION, D_CABLE, D_MOTOR, D_CONTACT, BOX, D_BOX = BOX + 6 };

/* Everything a derivative evaluation produces that outputs also need. */
typedef struct {
    double qdd[NJ];
    double tau_applied[NJ];
    double power_in, p_friction, p_cable, p_motor;
    double tip[3], tip_velocity[3];
    contact_result contact;
    box_result box;
    double box_acc[3], p_floor;
    double H_links[NJ * NJ];    /* the links' mass matrix (outputs only: for the kinetic energy) */
    double potential;           /* outputs only: the gravitational potential energy */
} arm_rates;

static const double *P(const cm_instance *inst, int vr) { return &inst->r[vr]; }

static void arm_inertia_now(const cm_instance *inst, arm_inertia *in) {
    mb_inertia(P(inst, VR_payload_mass), P(inst, VR_payload_com), P(inst, VR_payload_inertia), in);
}

static int rigid(const cm_instance *inst) { return inst->r[VR_rigid] != 0.0; }

static int box_on(const cm_instance *inst) { return inst->r[VR_box] != 0.0; }

static void box_params_of(const cm_instance *inst, box_params *bp) {
    const double *r = inst->r;
    int k;
    for (k = 0; k < 3; k++) bp->size[k] = r[VR_box_size + k];
    bp->mass = r[VR_box_mass]; bp->floor = r[VR_floor_height];
    bp->floor_friction = r[VR_floor_friction]; bp->floor_velocity = r[VR_floor_friction_velocity];
    bp->radius = r[VR_link_radius]; bp->stiffness = r[VR_contact_stiffness]; bp->damping = r[VR_contact_damping];
    bp->friction = r[VR_contact_friction]; bp->friction_velocity = r[VR_contact_friction_velocity];
    bp->points = (int)r[VR_link_contact_points];
}

/* The tip and its velocity, the contact force on the tool and its joint torques J^T F (added to
 * tau_joint), from the world frames at q. */
static void contact_at(const cm_instance *inst, double W[NJ + 1][9], double o[NJ + 1][3], const double *qd,
                       double *tau_joint, arm_rates *out) {
    const double *r = inst->r;
    double J[3 * NJ];
    int i, k;
    mb_tip_jacobian(W, o, out->tip, J);
    for (k = 0; k < 3; k++) {
        out->tip_velocity[k] = 0.0;
        for (i = 0; i < NJ; i++) out->tip_velocity[k] += J[NJ * k + i] * qd[i];
    }
    contact_surface((int)r[VR_surface], P(inst, VR_surface_centre), P(inst, VR_surface_axis), r[VR_surface_radius],
                    r[VR_tool_radius], r[VR_contact_stiffness], r[VR_contact_damping], r[VR_contact_friction],
                    r[VR_contact_friction_velocity], out->tip, out->tip_velocity, &out->contact);
    if (!out->contact.in_contact) return;
    for (i = 0; i < NJ; i++)
        for (k = 0; k < 3; k++) tau_joint[i] += J[NJ * k + i] * out->contact.force[k];
}

/* Whether the current loop's lag is solved in closed form over each co-simulation step (its
 * command is held there); and whether this evaluation is inside such a step (the outputs, and
 * model exchange, read the loop's state). */
static int lag_solved_per_step(const cm_instance *inst) {
    return inst->r[VR_current_loop_exact] != 0.0 && inst->r[VR_current_loop_bandwidth] > 0.0;
}
static int lag_in_closed_form(const cm_instance *inst) { return inst->in_step && lag_solved_per_step(inst); }

/* The lag's decay exp(-bandwidth (t - t0)) since the step's start (its closed form, used at
 * every Runge-Kutta stage: the stiff 1 kHz loop then costs the sub-steps no accuracy). */
static double lag_decay(const cm_instance *inst, double t) {
    return exp(-inst->r[VR_current_loop_bandwidth] * (t - inst->step_t0));
}

/* The torque each motor applies: saturated command, current loop, ripple. With `decay`
 * (>= 0, the closed form's factor) the loop's torque is command + (torque0 - command) decay. */
static double applied_torque(const cm_instance *inst, int i, const double *x, double decay, double *lag_rate) {
    const double *r = inst->r;
    double command = motor_saturate(r[VR_tau_cmd + i], r[VR_torque_limit + i]);
    double bandwidth = r[VR_current_loop_bandwidth];
    double torque = bandwidth > 0.0 ? x[TAU + i] : command;
    if (decay >= 0.0) torque = command + (inst->step_x0[TAU + i] - command) * decay;
    if (lag_rate) *lag_rate = bandwidth > 0.0 ? motor_lag_rate(bandwidth, command, torque) : 0.0;
    return motor_ripple(torque, r[VR_ripple], r[VR_ripple_periods], x[TH + i]);
}

void cm_model_step_end(cm_instance *inst, double t_end) {
    int i;
    if (!lag_solved_per_step(inst)) return;
    {
        double decay = lag_decay(inst, t_end);
        for (i = 0; i < NJ; i++) {
            double command = motor_saturate(inst->r[VR_tau_cmd + i], inst->r[VR_torque_limit + i]);
            inst->x[TAU + i] = command + (inst->step_x0[TAU + i] - command) * decay;
        }
    }
}

/* Within a few v of zero velocity the smoothed Coulomb friction tanh(qd / v) is a stiff damper
 * (its slope Fc / v is 25-140 N.m.s/rad on the WAM's joints) that turns over steeply; beyond, it is
 * flat (at 5 v, 1 - tanh(5) = 9e-5). One sub-step resolves neither a joint resting or creeping in
 * it nor one crossing it fast, so a step that starts with a joint's |qd| under
 * friction_substep_band times v takes twice the sub-steps (the robot file's [simulation]
 * friction_substep_band; 0: never, the default). */
long cm_model_substeps(cm_instance *inst, long n) {
    const double *r = inst->r, band = r[VR_friction_substep_band] * r[VR_friction_velocity];
    int i;
    for (i = 0; i < NJ; i++) {
        const int coulomb = r[VR_coulomb_positive + i] != 0.0 || r[VR_coulomb_negative + i] != 0.0;
        if (coulomb && fabs(inst->x[QD + i]) < band) return 2 * n;
    }
    return n;
}

/* What a pass through the arm is for: the integrator's state derivatives (into dx), or the
 * outputs (no dx; the pass also leaves the link inertia H, the tip and the potential energy for them). */
typedef enum { ARM_DERIVATIVES, ARM_OUTPUTS } arm_pass;

static void arm_rates_at(cm_instance *inst, double t, const double *x, arm_pass pass, double *dx, arm_rates *out) {
    const double *r = inst->r;
    const int for_outputs = pass == ARM_OUTPUTS;
    const double *q = &x[Q], *qd = &x[QD], *om = &x[OM];
    arm_inertia in;
    double H[NJ * NJ], tau_joint[NJ], motor_side[NJ], bias[NJ], lag[NJ];
    double motor_velocity[NJ];
    int i, j;
    memset(out, 0, sizeof *out);
    arm_inertia_now(inst, &in);
    mb_mass_matrix_and_bias(&in, q, qd, H, bias);
    if (for_outputs) memcpy(out->H_links, H, sizeof H);
    const double decay = lag_in_closed_form(inst) ? lag_decay(inst, t) : -1.0;
    for (i = 0; i < NJ; i++) out->tau_applied[i] = applied_torque(inst, i, x, decay, &lag[i]);
    if (rigid(inst)) {
        diff_joint_to_motor(qd, motor_velocity);
        for (i = 0; i < NJ; i++)
            motor_side[i] = out->tau_applied[i] - r[VR_motor_viscous + i] * motor_velocity[i];
        diff_motor_to_joint_torque(motor_side, tau_joint);
        for (i = 0; i < NJ; i++)        /* rotors reflected: H += j2mp^T Jm j2mp */
            for (j = 0; j < NJ; j++) {
                int k;
                for (k = 0; k < NJ; k++)
                    H[NJ * i + j] += TRANSMISSION_J2MP[NJ * k + i] * MOTOR_ROTOR_INERTIA[k]
                                   * TRANSMISSION_J2MP[NJ * k + j];
            }
    } else {
        double stretch[NJ], stretch_rate[NJ], link_motor[NJ], link_motor_rate[NJ], cable[NJ];
        diff_joint_to_motor(q, link_motor);
        diff_joint_to_motor(qd, link_motor_rate);
        for (i = 0; i < NJ; i++) {
            stretch[i] = x[TH + i] - link_motor[i];
            stretch_rate[i] = om[i] - link_motor_rate[i];
            cable[i] = cable_torque(r[VR_cable_stiffness + i], r[VR_cable_damping + i], stretch[i],
                                    stretch_rate[i]);
            motor_velocity[i] = om[i];
            out->p_cable += r[VR_cable_damping + i] * stretch_rate[i] * stretch_rate[i];
            if (!for_outputs) {
                dx[OM + i] = rotor_acceleration(MOTOR_ROTOR_INERTIA[i], out->tau_applied[i],
                                                r[VR_motor_viscous + i], om[i], cable[i]);
            }
        }
        diff_motor_to_joint_torque(cable, tau_joint);
    }
    if (inst->r[VR_surface] != 0.0 || for_outputs) {  /* the world frames only when contact or outputs need them */
        double W[NJ + 1][9], o[NJ + 1][3];
        mb_world_frames(q, W, o);
        contact_at(inst, W, o, qd, tau_joint, out);
        if (for_outputs) out->potential = mb_potential_energy(&in, W, o);
    }
    if (box_on(inst)) {
        box_params bp;
        box_params_of(inst, &bp);
        box_contact(&bp, &x[BOX], q, qd, tau_joint, &out->box);
        box_rates(&bp, &x[BOX], &out->box, out->box_acc, &out->p_floor);
    }
    for (i = 0; i < NJ; i++) {
        double f = friction_torque(qd[i], r[VR_joint_viscous + i], r[VR_coulomb_positive + i],
                                   r[VR_coulomb_negative + i], r[VR_friction_velocity]);
        tau_joint[i] -= f;
        out->p_friction += f * qd[i];
        out->p_motor += r[VR_motor_viscous + i] * motor_velocity[i] * motor_velocity[i];
        out->power_in += out->tau_applied[i] * motor_velocity[i];
        out->qdd[i] = tau_joint[i] - bias[i];
    }
    if (mb_cholesky_solve(H, out->qdd, NJ) != 0) {
        for (i = 0; i < NJ; i++) out->qdd[i] = NAN;  /* caught as a non-finite state */
    }
    if (for_outputs) return;
    for (i = 0; i < NJ; i++) {
        dx[Q + i] = qd[i];
        dx[QD + i] = out->qdd[i];
        dx[TAU + i] = lag[i];
    }
    diff_joint_to_motor(qd, &dx[TH]);   /* rigid: slaved; flexible: overwritten below */
    if (rigid(inst)) {
        diff_joint_to_motor(out->qdd, &dx[OM]);
    } else {
        for (i = 0; i < NJ; i++) dx[TH + i] = om[i];
    }
    dx[WORK] = out->power_in;
    dx[D_FRICTION] = out->p_friction;
    dx[D_CABLE] = out->p_cable;
    dx[D_MOTOR] = out->p_motor;
    dx[D_CONTACT] = out->contact.dissipation;
    for (i = 0; i < 3; i++) {
        dx[BOX + i] = x[BOX + 3 + i];
        dx[BOX + 3 + i] = out->box_acc[i];
    }
    dx[D_BOX] = out->box.dissipation + out->p_floor;
}

void cm_model_derivatives(cm_instance *inst, double t, const double *x, double *dx) {
    arm_rates rates;
    arm_rates_at(inst, t, x, ARM_DERIVATIVES, dx, &rates);
}

static cm_status check_all(cm_instance *inst, int vr, int n, double low, int strict, const char *what) {
    int i;
    for (i = 0; i < n; i++) {
        double v = inst->r[vr + i];
        if (!isfinite(v) || (strict ? !(v > low) : v < low)) {
            cm_log(inst, CM_ERROR, "logStatusError", "parameter %s must be %s %g, got %g",
                   what, strict ? ">" : ">=", low, v);
            return CM_ERROR;
        }
    }
    return CM_OK;
}

cm_status cm_model_check(cm_instance *inst) {
    diff_factor();  /* the differential's constant factors, once */
    struct { int vr, n; double low; int strict; const char *name; } rules[] = {
        {VR_payload_mass, 1, 0.0, 0, "payload_mass"},
        {VR_payload_inertia, 3, 0.0, 0, "payload_inertia (diagonal)"},
        {VR_cable_damping, NJ, 0.0, 0, "cable_damping"},
        {VR_joint_viscous, NJ, 0.0, 0, "joint_viscous"},
        {VR_coulomb_positive, NJ, 0.0, 0, "coulomb_positive"},
        {VR_coulomb_negative, NJ, 0.0, 0, "coulomb_negative"},
        {VR_friction_velocity, 1, 0.0, 0, "friction_velocity"},
        {VR_motor_viscous, NJ, 0.0, 0, "motor_viscous"},
        {VR_torque_limit, NJ, 0.0, 1, "torque_limit"},
        {VR_current_loop_bandwidth, 1, 0.0, 0, "current_loop_bandwidth"},
        {VR_ripple, 1, 0.0, 0, "ripple"},
        {VR_resolver_counts, 1, 1.0, 0, "resolver_counts"},
        {VR_internal_step, 1, 0.0, 1, "internal_step"},
        {VR_friction_substep_band, 1, 0.0, 0, "friction_substep_band"},
    };
    size_t k;
    for (k = 0; k < sizeof rules / sizeof rules[0]; k++) {
        if (check_all(inst, rules[k].vr, rules[k].n, rules[k].low, rules[k].strict, rules[k].name))
            return CM_ERROR;
    }
    if (!rigid(inst) && check_all(inst, VR_cable_stiffness, NJ, 0.0, 1, "cable_stiffness (or set rigid = 1)"))
        return CM_ERROR;
    {
        double shape = inst->r[VR_surface];
        const double *a = &inst->r[VR_surface_axis];
        if (shape != 0.0 && shape != 1.0 && shape != 2.0) {
            cm_log(inst, CM_ERROR, "logStatusError", "parameter surface must be 0 (none), 1 (sphere) or 2 "
                   "(cylinder), got %g", shape);
            return CM_ERROR;
        }
        if (shape != 0.0) {
            struct { int vr; double low; int strict; const char *name; } contact[] = {
                {VR_surface_radius, 0.0, 1, "surface_radius"}, {VR_tool_radius, 0.0, 0, "tool_radius"},
                {VR_contact_stiffness, 0.0, 1, "contact_stiffness"}, {VR_contact_damping, 0.0, 0, "contact_damping"},
                {VR_contact_friction, 0.0, 0, "contact_friction"},
                {VR_contact_friction_velocity, 0.0, 0, "contact_friction_velocity"},
            };
            for (k = 0; k < sizeof contact / sizeof contact[0]; k++)
                if (check_all(inst, contact[k].vr, 1, contact[k].low, contact[k].strict, contact[k].name))
                    return CM_ERROR;
            if (shape == 2.0 && a[0] * a[0] + a[1] * a[1] + a[2] * a[2] == 0.0) {
                cm_log(inst, CM_ERROR, "logStatusError", "parameter surface_axis must not be zero for a cylinder");
                return CM_ERROR;
            }
        }
    }
    if (inst->r[VR_box] != 0.0) {
        struct { int vr, n; double low; int strict; const char *name; } box[] = {
            {VR_box_size, 3, 0.0, 1, "box_size"}, {VR_box_mass, 1, 0.0, 1, "box_mass"},
            {VR_floor_friction, 1, 0.0, 0, "floor_friction"},
            {VR_floor_friction_velocity, 1, 0.0, 1, "floor_friction_velocity"},
            {VR_link_radius, 1, 0.0, 1, "link_radius"}, {VR_link_contact_points, 1, 1.0, 0, "link_contact_points"},
            {VR_contact_stiffness, 1, 0.0, 1, "contact_stiffness"}, {VR_contact_damping, 1, 0.0, 0, "contact_damping"},
            {VR_contact_friction, 1, 0.0, 0, "contact_friction"},
        };
        for (k = 0; k < sizeof box / sizeof box[0]; k++)
            if (check_all(inst, box[k].vr, box[k].n, box[k].low, box[k].strict, box[k].name)) return CM_ERROR;
    }
    return CM_OK;
}

/* The static equilibrium under gravity with the motors at j2mp q0, so the
 * resolvers read q0: the links sag until the cables hold them,
 * j2mp^T K (j2mp q0 - j2mp q) = G(q), solved by fixed-point iteration on q
 * (the sag is small against the lever arms: it contracts fast), and the
 * current loop's torque is the cables' (divided by the ripple factor at
 * that motor angle, so the applied torque is exactly the cables'). A rigid
 * plant keeps q = q0 and holds G(q0). Left in `q`, `theta` and `torque`. */
static void static_equilibrium(cm_instance *inst, double *q, double *theta, double *torque) {
    const double *r = inst->r;
    double zero[NJ], gravity[NJ], stretch[NJ], sag[NJ];
    arm_inertia in;
    int i, k;
    memset(zero, 0, sizeof zero);
    arm_inertia_now(inst, &in);
    for (i = 0; i < NJ; i++) q[i] = r[VR_q0 + i];
    diff_joint_to_motor(q, theta);
    for (k = 0; k < 100; k++) {
        double change = 0.0;
        mb_rnea(&in, q, zero, zero, 1, gravity);
        if (diff_joint_to_motor_torque(gravity, torque) != 0) return;   /* torque: the cables' (motor side) */
        if (rigid(inst)) break;
        for (i = 0; i < NJ; i++) stretch[i] = torque[i] / r[VR_cable_stiffness + i];
        if (diff_motor_to_joint(stretch, sag) != 0) return;
        for (i = 0; i < NJ; i++) {
            double next = r[VR_q0 + i] - sag[i];
            change = fmax(change, fabs(next - q[i]));
            q[i] = next;
        }
        if (change < 1e-15) break;
    }
    for (i = 0; i < NJ; i++) torque[i] /= 1.0 + r[VR_ripple] * sin(r[VR_ripple_periods] * theta[i]);
}

void cm_model_start(cm_instance *inst) {
    const double *r = inst->r;
    double *x = inst->x, gravity[NJ], zero[NJ], cable[NJ];
    arm_inertia in;
    int i;
    memset(x, 0, CM_NUM_STATES * sizeof(double));
    memset(zero, 0, sizeof zero);
    for (i = 0; i < NJ; i++) {
        x[Q + i] = r[VR_q0 + i];
        x[QD + i] = r[VR_qd0 + i];
        x[TAU + i] = motor_saturate(r[VR_tau_cmd + i], r[VR_torque_limit + i]);
    }
    diff_joint_to_motor(&x[Q], &x[TH]);
    diff_joint_to_motor(&x[QD], &x[OM]);
    for (i = 0; i < 3; i++) {
        x[BOX + i] = r[VR_box_pose0 + i];
        x[BOX + 3 + i] = r[VR_box_velocity0 + i];
    }
    if (r[VR_start_in_equilibrium] != 0.0) {
        static_equilibrium(inst, &x[Q], &x[TH], &x[TAU]);
    } else if (!rigid(inst)) {
        /* Start the cables stretched to hold the links against gravity, so a
         * run does not begin with a jolt: j2mp^T K stretch = G(q0). */
        arm_inertia_now(inst, &in);
        mb_rnea(&in, &x[Q], zero, zero, 1, gravity);
        if (diff_joint_to_motor_torque(gravity, cable) == 0) {
            for (i = 0; i < NJ; i++) x[TH + i] += cable[i] / r[VR_cable_stiffness + i];
        }
    }
}

cm_status cm_model_outputs(cm_instance *inst) {
    double *r = inst->r;
    const double *x = inst->x;
    arm_rates rates;
    double H[NJ * NJ], measured[NJ], kinetic = 0, cable = 0;
    int i, j;
    for (i = 0; i < CM_NUM_STATES; i++) {
        if (!isfinite(x[i])) {
            cm_log(inst, CM_ERROR, "logStatusError",
                   "the state is not finite at t=%g (state %d); the arm has become unstable", inst->time, i);
            return CM_ERROR;
        }
    }
    arm_rates_at(inst, inst->time, x, ARM_OUTPUTS, NULL, &rates);
    memcpy(H, rates.H_links, sizeof H);
    for (i = 0; i < NJ; i++) {
        r[VR_q + i] = x[Q + i];
        r[VR_qd + i] = x[QD + i];
        r[VR_qdd + i] = rates.qdd[i];
        r[VR_theta_m + i] = x[TH + i];
        r[VR_omega_m + i] = x[OM + i];
        r[VR_tau_m + i] = rates.tau_applied[i];
        r[VR_theta_m_meas + i] = r[VR_quantize] != 0.0
            ? resolver_quantize(x[TH + i], r[VR_resolver_counts]) : x[TH + i];
        for (j = 0; j < NJ; j++) kinetic += 0.5 * x[QD + i] * H[NJ * i + j] * x[QD + j];
        kinetic += 0.5 * MOTOR_ROTOR_INERTIA[i] * x[OM + i] * x[OM + i];
    }
    if (!rigid(inst)) {
        double link_motor[NJ];
        diff_joint_to_motor(&x[Q], link_motor);
        for (i = 0; i < NJ; i++) cable += cable_energy(r[VR_cable_stiffness + i], x[TH + i] - link_motor[i]);
    }
    diff_motor_to_joint(&r[VR_theta_m_meas], measured);
    memcpy(&r[VR_q_meas], measured, sizeof measured);
    memcpy(&r[VR_tip], rates.tip, sizeof rates.tip);
    r[VR_E_kinetic] = kinetic;
    r[VR_E_potential] = rates.potential;
    r[VR_E_cable] = cable;
    r[VR_E_contact] = rates.contact.energy + rates.box.energy;
    {
        box_params bp;
        box_params_of(inst, &bp);
        r[VR_E_box] = box_on(inst) ? box_kinetic_energy(&bp, &x[BOX]) : 0.0;
    }
    r[VR_E_stored] = kinetic + r[VR_E_potential] + cable + r[VR_E_contact] + r[VR_E_box];
    r[VR_W_in] = x[WORK];
    r[VR_D_friction] = x[D_FRICTION];
    r[VR_D_cable] = x[D_CABLE];
    r[VR_D_motor] = x[D_MOTOR];
    r[VR_D_contact] = x[D_CONTACT];
    r[VR_D_box] = x[D_BOX];
    r[VR_D_total] = x[D_FRICTION] + x[D_CABLE] + x[D_MOTOR] + x[D_CONTACT] + x[D_BOX];
    for (i = 0; i < 3; i++) {
        r[VR_box_pose + i] = x[BOX + i];
        r[VR_box_velocity + i] = x[BOX + 3 + i];
        r[VR_box_contact_force + i] = rates.box.arm_force[i];
    }
    for (i = 0; i < NJ; i++) r[VR_box_contact_torque + i] = -rates.box.joint_torque[i];
    r[VR_box_contact_points] = rates.box.touching;
    r[VR_box_contact_points_last] = rates.box.touching_last;
    for (i = 0; i < 3; i++) {
        r[VR_contact_force + i] = rates.contact.force[i];
        r[VR_contact_force_env + i] = -rates.contact.force[i];
        r[VR_tip_velocity + i] = rates.tip_velocity[i];
    }
    r[VR_contact_depth] = rates.contact.depth;
    r[VR_contact_normal_force] = rates.contact.normal_force;
    return CM_OK;
}
