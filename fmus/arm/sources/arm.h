/* A serial arm plant, generic in its robot file: the joint count, DH
 * kinematics, link inertias, transmission matrix and motor data all come
 * from cm_data.h, which the build generates from the robot file. One file
 * per physical component; plant.c assembles them into the cm_model
 * interface.
 */
#ifndef ARM_H
#define ARM_H

#include "cm_model.h"

#define NJ ROBOT_DOF

/* Inertial data of every link, the payload folded into the last one. */
typedef struct {
    double m[NJ];
    double c[NJ][3];   /* COM in frame i (m) */
    double I[NJ][9];   /* tensor about the COM in frame i, row-major */
} arm_inertia;

/* multibody.c: rigid-body chain ------------------------------------------ */
void mb_inertia(const double *payload_mass, const double *payload_com,
                const double *payload_inertia, arm_inertia *out);
void mb_rnea(const arm_inertia *in, const double *q, const double *qd, const double *qdd,
             int with_gravity, double *tau);
void mb_mass_matrix(const arm_inertia *in, const double *q, double *H);
/* Both at once, the link transforms computed once: H(q) and the bias C(q, qd) qd + G(q). */
void mb_mass_matrix_and_bias(const arm_inertia *in, const double *q, const double *qd, double *H, double *bias);
int mb_cholesky_solve(double *A, double *b, int n);
/* World frames (rotation and origin of frame i in the base frame; [NJ]: the tool), once per
 * configuration: the potential energy, the tip and its Jacobian read them. */
void mb_world_frames(const double *q, double W[NJ + 1][9], double o[NJ + 1][3]);
double mb_potential_energy(const arm_inertia *in, double W[NJ + 1][9], double o[NJ + 1][3]);
void mb_tip_jacobian(double W[NJ + 1][9], double o[NJ + 1][3], double tip[3], double J[3 * NJ]);  /* row-major */
/* A point's velocity for a unit rate of joint j (axis z, arm from the axis's origin to the point). */
void mb_axis_velocity(int j, const double z[3], const double arm[3], double col[3]);

/* contact.c: tool against a rigid curved surface --------------------------- */
typedef struct {
    double force[3];        /* on the tool, base frame (N) */
    double normal[3];       /* outward surface normal at the tool */
    double depth, normal_force, energy, dissipation;   /* m, N, J, W */
    int in_contact;
} contact_result;
void contact_surface(int shape, const double centre[3], const double axis[3], double radius,
                     double tool_radius, double stiffness, double damping, double friction,
                     double friction_velocity, const double tip[3], const double v[3],
                     contact_result *out);

/* motor.c: current loop, saturation, ripple ------------------------------- */
double motor_saturate(double command, double limit);
double motor_lag_rate(double bandwidth, double command, double torque);
double motor_ripple(double torque, double ripple, double periods, double motor_angle);

/* rotor.c: rotor inertia with viscous friction ---------------------------- */
double rotor_acceleration(double inertia, double torque, double viscous, double velocity,
                          double cable_torque);

/* cable.c: cable spring-damper between motor and link side ---------------- */
double cable_torque(double stiffness, double damping, double stretch, double stretch_rate);
double cable_energy(double stiffness, double stretch);

/* differential.c: joint <-> motor maps through j2mp ----------------------- */
void diff_joint_to_motor(const double *joint, double *motor);     /* motor = j2mp joint */
void diff_motor_to_joint_torque(const double *motor, double *joint); /* joint = j2mp^T motor */
void diff_factor(void);                                           /* factors j2mp once (at initialisation) */
int diff_motor_to_joint(const double *motor, double *joint);      /* joint = inv(j2mp) motor */
int diff_joint_to_motor_torque(const double *joint, double *motor); /* motor = inv(j2mp)^T joint */

/* friction.c: joint friction ---------------------------------------------- */
double friction_torque(double velocity, double viscous, double coulomb_positive,
                       double coulomb_negative, double smoothing_velocity);

/* sensor.c: resolvers ------------------------------------------------------ */
double resolver_quantize(double angle, double counts);

/* box.c: a box on the floor pushed by the links ------------------------------ */
typedef struct {
    double size[3], mass, floor, floor_friction, floor_velocity;     /* m, kg, m (floor z), -, m/s */
    double radius, stiffness, damping, friction, friction_velocity;  /* link capsules and contact */
    int points;                                                      /* balls per link segment */
} box_params;
typedef struct {
    double force[2], moment;    /* on the box, horizontal (N, N.m) */
    double arm_force[3];        /* total on the arm (N) */
    double joint_torque[NJ];    /* their joint torques on the arm, sum of J_i^T f_i (N.m) */
    double energy, dissipation; /* contact springs (J), contact losses (W) */
    int touching, touching_last; /* balls in contact, of them on the last segment */
} box_result;
void box_contact(const box_params *bp, const double state[6], const double *q, const double *qd,
                 double *tau_joint, box_result *out);
void box_rates(const box_params *bp, const double state[6], const box_result *contact, double rates[3],
               double *floor_dissipation);
double box_kinetic_energy(const box_params *bp, const double state[6]);

#endif
