/* The rigid-body chain: standard DH kinematics, recursive Newton-Euler for
 * the bias torques, the composite-rigid-body algorithm (spatial notation,
 * motion vectors [w; v]) for the mass matrix, Cholesky for the accelerations.
 * Per-link quantities live in their own DH frame; joint i turns about z of
 * frame i-1, or slides along it (JOINT_PRISMATIC, q added to d); gravity
 * enters as an upward base acceleration. */
#include <math.h>
#include <string.h>

#include "arm.h"

static void cross(const double a[3], const double b[3], double out[3]) {
    double x = a[1] * b[2] - a[2] * b[1], y = a[2] * b[0] - a[0] * b[2], z = a[0] * b[1] - a[1] * b[0];
    out[0] = x; out[1] = y; out[2] = z;
}
static void mat_vec(const double M[9], const double v[3], double out[3]) {
    double x = M[0] * v[0] + M[1] * v[1] + M[2] * v[2];
    double y = M[3] * v[0] + M[4] * v[1] + M[5] * v[2];
    double z = M[6] * v[0] + M[7] * v[1] + M[8] * v[2];
    out[0] = x; out[1] = y; out[2] = z;
}
static void mat_t_vec(const double M[9], const double v[3], double out[3]) {
    double x = M[0] * v[0] + M[3] * v[1] + M[6] * v[2];
    double y = M[1] * v[0] + M[4] * v[1] + M[7] * v[2];
    double z = M[2] * v[0] + M[5] * v[1] + M[8] * v[2];
    out[0] = x; out[1] = y; out[2] = z;
}

static void dh(double alpha, double a, double d, double theta, double R[9], double p[3]) {
    double ct = cos(theta), st = sin(theta), ca = cos(alpha), sa = sin(alpha);
    R[0] = ct; R[1] = -st * ca; R[2] = st * sa;
    R[3] = st; R[4] = ct * ca;  R[5] = -ct * sa;
    R[6] = 0;  R[7] = sa;       R[8] = ca;
    p[0] = a * ct; p[1] = a * st; p[2] = d;
}

/* R := R Ry(beta), Hayati's rotation for nearly parallel axes (beta is zero otherwise). */
static void turn_about_y(double beta, double R[9]) {
    double cb = cos(beta), sb = sin(beta);
    int r;
    for (r = 0; r < 3; r++) {
        double x = R[3 * r], z = R[3 * r + 2];
        R[3 * r] = cb * x - sb * z;
        R[3 * r + 2] = sb * x + cb * z;
    }
}

/* The tool frame in frame n: the DH part, then TOOL_ROTATION and TOOL_ORIGIN in the frame it reaches. */
static void tool_transform(double R[9], double p[3]) {
    double Rd[9], pd[3], po[3];
    int r, s;
    dh(TOOL_ALPHA, TOOL_A, TOOL_D, TOOL_THETA_OFFSET, Rd, pd);
    for (r = 0; r < 3; r++)
        for (s = 0; s < 3; s++)
            R[3 * r + s] = Rd[3 * r] * TOOL_ROTATION[s] + Rd[3 * r + 1] * TOOL_ROTATION[3 + s]
                         + Rd[3 * r + 2] * TOOL_ROTATION[6 + s];
    mat_vec(Rd, TOOL_ORIGIN, po);
    for (r = 0; r < 3; r++) p[r] = pd[r] + po[r];
}

void mb_axis_velocity(int j, const double z[3], const double arm[3], double col[3]) {
    if (JOINT_PRISMATIC[j] != 0.0) { col[0] = z[0]; col[1] = z[1]; col[2] = z[2]; }
    else cross(z, arm, col);
}

static void tensor_from_six(const double *six, double I[9]) {
    I[0] = six[0]; I[4] = six[1]; I[8] = six[2];
    I[1] = I[3] = six[3]; I[2] = I[6] = six[4]; I[5] = I[7] = six[5];
}

void mb_inertia(const double *payload_mass, const double *payload_com,
                const double *payload_inertia, arm_inertia *out) {
    int i, r, s;
    for (i = 0; i < NJ; i++) {
        out->m[i] = JOINT_MASS[i];
        for (r = 0; r < 3; r++) out->c[i][r] = JOINT_COM[3 * i + r];
        tensor_from_six(&JOINT_INERTIA[6 * i], out->I[i]);
    }
    if (*payload_mass > 0.0) {
        /* Fold the payload (given in the tool frame) into the last link. */
        double Rt[9], pt[3], cp[3], Ip_tool[9], Ip[9], tmp[9], c[3], m0, mp, m;
        double *I = out->I[NJ - 1], *c0 = out->c[NJ - 1];
        tool_transform(Rt, pt);
        mat_vec(Rt, payload_com, cp);
        for (r = 0; r < 3; r++) cp[r] += pt[r];
        tensor_from_six(payload_inertia, Ip_tool);
        for (r = 0; r < 3; r++)          /* Ip = Rt Ip_tool Rt^T */
            for (s = 0; s < 3; s++)
                tmp[3 * r + s] = Rt[3 * r] * Ip_tool[s] + Rt[3 * r + 1] * Ip_tool[3 + s]
                               + Rt[3 * r + 2] * Ip_tool[6 + s];
        for (r = 0; r < 3; r++)
            for (s = 0; s < 3; s++)
                Ip[3 * r + s] = tmp[3 * r] * Rt[3 * s] + tmp[3 * r + 1] * Rt[3 * s + 1]
                              + tmp[3 * r + 2] * Rt[3 * s + 2];
        m0 = out->m[NJ - 1]; mp = *payload_mass; m = m0 + mp;
        for (r = 0; r < 3; r++) c[r] = (m0 * c0[r] + mp * cp[r]) / m;
        {   /* parallel-axis theorem: both tensors about the combined COM */
            double d0[3], dp[3], n0, np_;
            for (r = 0; r < 3; r++) { d0[r] = c0[r] - c[r]; dp[r] = cp[r] - c[r]; }
            n0 = d0[0] * d0[0] + d0[1] * d0[1] + d0[2] * d0[2];
            np_ = dp[0] * dp[0] + dp[1] * dp[1] + dp[2] * dp[2];
            for (r = 0; r < 3; r++)
                for (s = 0; s < 3; s++)
                    I[3 * r + s] += Ip[3 * r + s]
                        + m0 * ((r == s) * n0 - d0[r] * d0[s]) + mp * ((r == s) * np_ - dp[r] * dp[s]);
        }
        out->m[NJ - 1] = m;
        for (r = 0; r < 3; r++) c0[r] = c[r];
    }
}

/* Every link's DH transform at q: R, p of frame i in frame i-1. */
static void link_transforms(const double *q, double R[NJ][9], double p[NJ][3]) {
    int i;
    /* The twists are compile-time constants: with the loop unrolled the
     * compiler folds their cosines and sines, leaving one sincos per joint. */
#pragma GCC unroll 16
    for (i = 0; i < NJ; i++) {
        const int slides = JOINT_PRISMATIC[i] != 0.0;
        double theta = slides ? JOINT_THETA_OFFSET[i] : q[i] + JOINT_THETA_OFFSET[i];
        double ct = cos(theta), st = sin(theta);
        double ca = cos(JOINT_ALPHA[i]), sa = sin(JOINT_ALPHA[i]), a = JOINT_A[i];
        double *Ri = R[i];
        Ri[0] = ct; Ri[1] = -st * ca; Ri[2] = st * sa;
        Ri[3] = st; Ri[4] = ct * ca;  Ri[5] = -ct * sa;
        Ri[6] = 0;  Ri[7] = sa;       Ri[8] = ca;
        p[i][0] = a * ct; p[i][1] = a * st; p[i][2] = slides ? JOINT_D[i] + q[i] : JOINT_D[i];
        if (JOINT_BETA[i] != 0.0) turn_about_y(JOINT_BETA[i], Ri);
    }
}

static void rnea_at(const arm_inertia *in, double R[NJ][9], double P[NJ][3], const double *qd,
                    const double *qdd, int with_gravity, double *tau) {
    double r_off[NJ][3], F[NJ][3], N[NJ][3];
    double w[3] = {0, 0, 0}, wd[3] = {0, 0, 0}, a[3] = {0, 0, 0};
    double f[3] = {0, 0, 0}, n[3] = {0, 0, 0};
    int i, k;
    if (with_gravity) {
        for (k = 0; k < 3; k++) a[k] = -ROBOT_GRAVITY[k];
    }
    for (i = 0; i < NJ; i++) {          /* upward: velocities and accelerations */
        double *p = P[i], z[3], w_prev[3], tmp[3], tmp2[3], ac[3], Iw[3], Iwd[3];
        const int slides = JOINT_PRISMATIC[i] != 0.0;
        z[0] = R[i][6]; z[1] = R[i][7]; z[2] = R[i][8];   /* R^T e_z */
        mat_t_vec(R[i], p, r_off[i]);
        mat_t_vec(R[i], w, w_prev);
        mat_t_vec(R[i], wd, tmp);
        if (slides) {                   /* the frame turns with its parent */
            for (k = 0; k < 3; k++) { w[k] = w_prev[k]; wd[k] = tmp[k]; }
        } else {
            cross(w_prev, z, tmp2);
            for (k = 0; k < 3; k++) {
                w[k] = w_prev[k] + z[k] * qd[i];
                wd[k] = tmp[k] + z[k] * qdd[i] + tmp2[k] * qd[i];
            }
        }
        mat_t_vec(R[i], a, tmp);
        cross(wd, r_off[i], tmp2);
        for (k = 0; k < 3; k++) a[k] = tmp[k] + tmp2[k];
        cross(w, r_off[i], tmp);
        cross(w, tmp, tmp2);
        for (k = 0; k < 3; k++) a[k] += tmp2[k];
        if (slides) {                   /* 2 w x z qd + z qdd: Coriolis and the slide's own acceleration */
            cross(w, z, tmp);
            for (k = 0; k < 3; k++) a[k] += 2.0 * tmp[k] * qd[i] + z[k] * qdd[i];
        }
        cross(wd, in->c[i], tmp);
        cross(w, in->c[i], tmp2);
        cross(w, tmp2, ac);
        for (k = 0; k < 3; k++) F[i][k] = in->m[i] * (a[k] + tmp[k] + ac[k]);
        mat_vec(in->I[i], wd, Iwd);
        mat_vec(in->I[i], w, Iw);
        cross(w, Iw, tmp);
        for (k = 0; k < 3; k++) N[i][k] = Iwd[k] + tmp[k];
    }
    for (i = NJ - 1; i >= 0; i--) {     /* downward: forces and moments */
        double f_next[3] = {0, 0, 0}, n_next[3] = {0, 0, 0}, r_next[3] = {0, 0, 0};
        double tmp[3], z[3];
        if (i + 1 < NJ) {
            mat_vec(R[i + 1], f, f_next);
            mat_vec(R[i + 1], n, n_next);
            mat_vec(R[i + 1], r_off[i + 1], r_next);
        }
        for (k = 0; k < 3; k++) f[k] = F[i][k] + f_next[k];
        cross(in->c[i], F[i], tmp);
        for (k = 0; k < 3; k++) n[k] = N[i][k] + tmp[k] + n_next[k];
        cross(r_next, f_next, tmp);
        for (k = 0; k < 3; k++) n[k] += tmp[k];
        z[0] = R[i][6]; z[1] = R[i][7]; z[2] = R[i][8];
        if (JOINT_PRISMATIC[i] != 0.0) {    /* force along the slide */
            tau[i] = z[0] * f[0] + z[1] * f[1] + z[2] * f[2];
            continue;
        }
        cross(r_off[i], f, tmp);        /* moment about o_{i-1}, on the joint axis */
        tau[i] = z[0] * (n[0] + tmp[0]) + z[1] * (n[1] + tmp[1]) + z[2] * (n[2] + tmp[2]);
    }
}

void mb_rnea(const arm_inertia *in, const double *q, const double *qd, const double *qdd,
             int with_gravity, double *tau) {
    double R[NJ][9], p[NJ][3];
    link_transforms(q, R, p);
    rnea_at(in, R, p, qd, qdd, with_gravity, tau);
}

/* The composite-rigid-body algorithm in 3x3 form. A (composite) body is its
 * mass m, first moment h = m c and rotational inertia J about its frame's
 * origin, which is the spatial inertia [[J, [h]x], [[h]x^T, m]]. Moved into
 * the parent's frame (point r of frame i at R r + p in frame i-1), with
 * g = R h:  h' = g + m p,  J' = R J R^T + 2 (g.p) 1 - p g^T - g p^T
 * + m (|p|^2 1 - p p^T)  (the spatial X^T I X without 6x6 products). A
 * child's force [n; f] in the parent's frame is [R n + p x R f; R f]. */
static void mass_matrix_at(const arm_inertia *in, double R[NJ][9], double P[NJ][3], double *H) {
    double m[NJ], h[NJ][3], J[NJ][9], S[NJ][6];
    int i, j, r, s, k;
    for (i = 0; i < NJ; i++) {
        const double *c = in->c[i];
        double z[3], rr[3], zr[3], cc = c[0] * c[0] + c[1] * c[1] + c[2] * c[2];
        m[i] = in->m[i];
        for (r = 0; r < 3; r++) {
            h[i][r] = m[i] * c[r];
            for (s = 0; s < 3; s++)
                J[i][3 * r + s] = in->I[i][3 * r + s] + m[i] * ((r == s) * cc - c[r] * c[s]);
        }
        z[0] = R[i][6]; z[1] = R[i][7]; z[2] = R[i][8];   /* joint axis z_(i-1) in frame i */
        mat_t_vec(R[i], P[i], rr);
        cross(z, rr, zr);               /* velocity of o_i for a unit joint rate */
        if (JOINT_PRISMATIC[i] != 0.0)  /* a slide: no turning, o_i moves along z */
            for (k = 0; k < 3; k++) { S[i][k] = 0.0; S[i][3 + k] = z[k]; }
        else
            for (k = 0; k < 3; k++) { S[i][k] = z[k]; S[i][3 + k] = zr[k]; }
    }
    for (i = NJ - 1; i > 0; i--) {      /* composite inertias: body i into body i-1 */
        const double *Ri = R[i], *p = P[i];
        double g[3], RJ[9], gp, pp;
        mat_vec(Ri, h[i], g);
        gp = g[0] * p[0] + g[1] * p[1] + g[2] * p[2];
        pp = p[0] * p[0] + p[1] * p[1] + p[2] * p[2];
        for (r = 0; r < 3; r++)
            for (s = 0; s < 3; s++)
                RJ[3 * r + s] = Ri[3 * r] * J[i][s] + Ri[3 * r + 1] * J[i][3 + s] + Ri[3 * r + 2] * J[i][6 + s];
        for (r = 0; r < 3; r++)
            for (s = 0; s < 3; s++)
                J[i - 1][3 * r + s] += RJ[3 * r] * Ri[3 * s] + RJ[3 * r + 1] * Ri[3 * s + 1]
                                     + RJ[3 * r + 2] * Ri[3 * s + 2]
                                     + (r == s) * (2.0 * gp + m[i] * pp) - p[r] * g[s] - g[r] * p[s]
                                     - m[i] * p[r] * p[s];
        for (r = 0; r < 3; r++) h[i - 1][r] += g[r] + m[i] * p[r];
        m[i - 1] += m[i];
    }
    for (i = 0; i < NJ; i++) {
        double n[3], f[3], hl[3], hz[3], Jz[3];
        const double *z = S[i], *l = &S[i][3];
        mat_vec(J[i], z, Jz);           /* F = I_i S_i = [J z + h x l; m l - h x z] */
        cross(h[i], l, hl);
        cross(h[i], z, hz);
        for (k = 0; k < 3; k++) { n[k] = Jz[k] + hl[k]; f[k] = m[i] * l[k] - hz[k]; }
        H[NJ * i + i] = z[0] * n[0] + z[1] * n[1] + z[2] * n[2] + l[0] * f[0] + l[1] * f[1] + l[2] * f[2];
        for (j = i; j > 0; j--) {       /* carry the force to the parent */
            double Rn[3], Rf[3], pf[3];
            mat_vec(R[j], n, Rn);
            mat_vec(R[j], f, Rf);
            cross(P[j], Rf, pf);
            for (k = 0; k < 3; k++) { n[k] = Rn[k] + pf[k]; f[k] = Rf[k]; }
            H[NJ * i + (j - 1)] = S[j - 1][0] * n[0] + S[j - 1][1] * n[1] + S[j - 1][2] * n[2]
                                + S[j - 1][3] * f[0] + S[j - 1][4] * f[1] + S[j - 1][5] * f[2];
            H[NJ * (j - 1) + i] = H[NJ * i + (j - 1)];
        }
    }
}

void mb_mass_matrix(const arm_inertia *in, const double *q, double *H) {
    double R[NJ][9], p[NJ][3];
    link_transforms(q, R, p);
    mass_matrix_at(in, R, p, H);
}

void mb_mass_matrix_and_bias(const arm_inertia *in, const double *q, const double *qd, double *H, double *bias) {
    double R[NJ][9], p[NJ][3], zero[NJ];
    memset(zero, 0, sizeof zero);
    link_transforms(q, R, p);
    mass_matrix_at(in, R, p, H);
    rnea_at(in, R, p, qd, zero, 1, bias);
}

int mb_cholesky_solve(double *A, double *b, int n) {
    int i, j, k;
    for (j = 0; j < n; j++) {
        double d = A[n * j + j];
        for (k = 0; k < j; k++) d -= A[n * j + k] * A[n * j + k];
        if (!(d > 0.0)) return -1;
        A[n * j + j] = sqrt(d);
        for (i = j + 1; i < n; i++) {
            double s = A[n * i + j];
            for (k = 0; k < j; k++) s -= A[n * i + k] * A[n * j + k];
            A[n * i + j] = s / A[n * j + j];
        }
    }
    for (i = 0; i < n; i++) {           /* L y = b */
        for (k = 0; k < i; k++) b[i] -= A[n * i + k] * b[k];
        b[i] /= A[n * i + i];
    }
    for (i = n - 1; i >= 0; i--) {      /* L^T x = y */
        for (k = i + 1; k < n; k++) b[i] -= A[n * k + i] * b[k];
        b[i] /= A[n * i + i];
    }
    return 0;
}

/* World frames: rotation W and origin o of frame i (W[NJ], o[NJ]: the tool's), accumulated up
 * the chain from the link transforms. */
void mb_world_frames(const double *q, double W[NJ + 1][9], double o[NJ + 1][3]) {
    double R[NJ + 1][9], p[NJ + 1][3], Rw[9] = {1, 0, 0, 0, 1, 0, 0, 0, 1}, pw[3] = {0, 0, 0};
    int i, r, s;
    link_transforms(q, R, p);
    tool_transform(R[NJ], p[NJ]);
    for (i = 0; i <= NJ; i++) {
        double Rn[9], dp[3];
        mat_vec(Rw, p[i], dp);
        for (r = 0; r < 3; r++)
            for (s = 0; s < 3; s++)
                Rn[3 * r + s] = Rw[3 * r] * R[i][s] + Rw[3 * r + 1] * R[i][3 + s] + Rw[3 * r + 2] * R[i][6 + s];
        memcpy(Rw, Rn, sizeof Rw);
        for (r = 0; r < 3; r++) pw[r] += dp[r];
        memcpy(W[i], Rw, sizeof Rw);
        memcpy(o[i], pw, sizeof pw);
    }
}

double mb_potential_energy(const arm_inertia *in, double W[NJ + 1][9], double o[NJ + 1][3]) {
    double V = 0;
    int i, k;
    for (i = 0; i < NJ; i++) {
        double c[3];
        mat_vec(W[i], in->c[i], c);
        for (k = 0; k < 3; k++) V -= in->m[i] * ROBOT_GRAVITY[k] * (o[i][k] + c[k]);
    }
    return V;
}

/* Tool-point Jacobian: column i is z_(i-1) x (tip - o_(i-1)), joint i turning about z of frame i-1,
 * or z_(i-1) for a slide. */
void mb_tip_jacobian(double W[NJ + 1][9], double o[NJ + 1][3], double tip[3], double J[3 * NJ]) {
    int i, k;
    memcpy(tip, o[NJ], 3 * sizeof(double));
    for (i = 0; i < NJ; i++) {
        double z[3] = {0, 0, 1}, origin[3] = {0, 0, 0}, arm[3], col[3];
        if (i > 0) {
            for (k = 0; k < 3; k++) { z[k] = W[i - 1][3 * k + 2]; origin[k] = o[i - 1][k]; }
        }
        for (k = 0; k < 3; k++) arm[k] = tip[k] - origin[k];
        mb_axis_velocity(i, z, arm, col);
        for (k = 0; k < 3; k++) J[NJ * k + i] = col[k];
    }
}
