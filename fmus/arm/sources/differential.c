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

/* j2mp is a compile-time constant, and so are its factors: P M = L U for M = j2mp and for its
 * transpose, by Gaussian elimination with partial pivoting, computed once (diff_factor, at an
 * instance's initialisation) instead of at every output. A solve then does, in the same order,
 * exactly the operations the elimination of [M | b] did on b: the same numbers to the last bit. */
typedef struct {
    double lu[NJ][NJ];  /* U on and above the diagonal, L's multipliers below */
    int pivot[NJ];      /* the row swapped into place k at step k */
    int singular;
} factors;

static factors plain, transposed;
static int factored = 0;

static void factor(int transpose, factors *f) {
    int i, j, k;
    for (i = 0; i < NJ; i++)
        for (j = 0; j < NJ; j++)
            f->lu[i][j] = transpose ? TRANSMISSION_J2MP[NJ * j + i] : TRANSMISSION_J2MP[NJ * i + j];
    f->singular = 0;
    for (k = 0; k < NJ; k++) {
        int p = k;
        for (i = k + 1; i < NJ; i++) if (fabs(f->lu[i][k]) > fabs(f->lu[p][k])) p = i;
        f->pivot[k] = p;
        if (f->lu[p][k] == 0.0) {
            f->singular = 1;
            return;
        }
        if (p != k) {
            double row[NJ];
            memcpy(row, f->lu[k], sizeof row);
            memcpy(f->lu[k], f->lu[p], sizeof row);
            memcpy(f->lu[p], row, sizeof row);
        }
        for (i = k + 1; i < NJ; i++) {
            double m = f->lu[i][k] / f->lu[k][k];
            for (j = k + 1; j < NJ; j++) f->lu[i][j] -= m * f->lu[k][j];
            f->lu[i][k] = m;
        }
    }
}

void diff_factor(void) {
    if (factored) return;
    factor(0, &plain);
    factor(1, &transposed);
    factored = 1;
}

/* x = M^-1 b with the factors (b permuted, then L and U substituted); returns -1 if M is singular. */
static int solve(const factors *f, const double *b, double *x) {
    double y[NJ];
    int i, j, k;
    if (f->singular) return -1;
    memcpy(y, b, sizeof y);
    for (k = 0; k < NJ; k++) {  /* the row swaps first: L's rows moved with them */
        int p = f->pivot[k];
        double swap = y[k];
        y[k] = y[p];
        y[p] = swap;
    }
    for (k = 0; k < NJ; k++)
        for (i = k + 1; i < NJ; i++) y[i] -= f->lu[i][k] * y[k];
    for (i = NJ - 1; i >= 0; i--) {
        double s = y[i];
        for (j = i + 1; j < NJ; j++) s -= f->lu[i][j] * x[j];
        x[i] = s / f->lu[i][i];
    }
    return 0;
}

int diff_motor_to_joint(const double *motor, double *joint) {
    diff_factor();
    return solve(&plain, motor, joint);
}

int diff_joint_to_motor_torque(const double *joint, double *motor) {
    diff_factor();
    return solve(&transposed, joint, motor);
}
