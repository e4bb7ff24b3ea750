/* The transmission matrix j2mp (with the 2-3 differential): motor angles
 * from joint angles, and by power balance joint torques from motor torques. */
#include <math.h>
#include <string.h>

#include "arm.h"

void diff_joint_to_motor(const double *joint, double *motor) {
    int i, j;
    for (i = 0; i < NJ; i++) {
        motor[i] = 0;
        for (j = 0; j < NJ; j++) motor[i] += TRANSMISSION_J2MP[NJ * i + j] * joint[j];
    }
}

void diff_motor_to_joint_torque(const double *motor, double *joint) {
    int i, j;
    for (j = 0; j < NJ; j++) {
        joint[j] = 0;
        for (i = 0; i < NJ; i++) joint[j] += TRANSMISSION_J2MP[NJ * i + j] * motor[i];
    }
}

/* Solves M x = b by Gaussian elimination with partial pivoting (M is j2mp or
 * its transpose); returns -1 if singular. */
static int solve(int transpose, const double *b, double *x) {
    double A[NJ][NJ + 1];
    int i, j, k;
    for (i = 0; i < NJ; i++) {
        for (j = 0; j < NJ; j++)
            A[i][j] = transpose ? TRANSMISSION_J2MP[NJ * j + i] : TRANSMISSION_J2MP[NJ * i + j];
        A[i][NJ] = b[i];
    }
    for (k = 0; k < NJ; k++) {
        int p = k;
        for (i = k + 1; i < NJ; i++) if (fabs(A[i][k]) > fabs(A[p][k])) p = i;
        if (A[p][k] == 0.0) return -1;
        if (p != k) {
            double row[NJ + 1];
            memcpy(row, A[k], sizeof row);
            memcpy(A[k], A[p], sizeof row);
            memcpy(A[p], row, sizeof row);
        }
        for (i = k + 1; i < NJ; i++) {
            double f = A[i][k] / A[k][k];
            for (j = k; j <= NJ; j++) A[i][j] -= f * A[k][j];
        }
    }
    for (i = NJ - 1; i >= 0; i--) {
        double s = A[i][NJ];
        for (j = i + 1; j < NJ; j++) s -= A[i][j] * x[j];
        x[i] = s / A[i][i];
    }
    return 0;
}

int diff_motor_to_joint(const double *motor, double *joint) { return solve(0, motor, joint); }

int diff_joint_to_motor_torque(const double *joint, double *motor) { return solve(1, joint, motor); }
