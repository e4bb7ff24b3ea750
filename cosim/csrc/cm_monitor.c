/* The audit monitors' tick in C (cosim/monitors.py): every monitor of a case updated in one call.

   Each monitor's row of `state` holds its figures from the last tick; output
   writes the new ones into `next` (committed by update) and its outputs
   straight into the signal memory. The layouts are cosim/monitors.py's:

     floats: [tick, signs(m), state(m w), next(m w)]
     ints:   [memory size, floats size, ints size, m, w, config(m 10), indices]

   with config rows (kind, size, held, recompute, from_work, stored, period,
   offset, first_input, first_output). Every expression keeps the order of
   operations of the numba kernel it replaced, so the figures are the same
   bit for bit (the file is compiled with -ffp-contract=off: no fused
   multiply-adds). The C needs no JIT: a run of the engine alone loads no
   numba. */

#include <math.h>
#include <stdint.h>
#include <string.h>

enum { BALANCE = 0, POWER = 1, HOLD = 2 };
enum { S = 12 }; /* scalar slots of a row; its vectors from here */

/* Python's max(a, b): the first of two equals, b only when greater. */
static double larger(double a, double b) { return b > a ? b : a; }

static double dot(const double *memory, const int64_t *indices, int64_t a, int64_t b, int64_t n) {
    double total = 0.0;
    for (int64_t i = 0; i < n; i++) total += memory[indices[a + i]] * memory[indices[b + i]];
    return total;
}

static void balance(double *memory, double t, const int64_t *row, const int64_t *indices, const double *old,
                    double *new) {
    int64_t n = row[1], recompute = row[3], first = row[8], out = row[9];
    double E = memory[indices[first]], W = memory[indices[first + 1]], D = memory[indices[first + 2]];
    int64_t e = first + 3, g = first + 3 + n;
    if (old[0] == 0.0) {
        new[1] = E, new[2] = W, new[3] = D;
        new[4] = new[5] = new[6] = new[8] = 0.0;
        new[7] = t;
    } else {
        memcpy(new, old, S * sizeof(double));
        if (recompute == 1) { /* trapezoidal in the power */
            new[4] = old[4] + 0.5 * (old[10] + dot(memory, indices, e, g, n)) * (t - old[9]);
        } else if (recompute == 2) { /* the held effort over the flow's integral */
            double work = 0.0;
            for (int64_t i = 0; i < n; i++) work += old[S + i] * (memory[indices[g + i]] - old[S + n + i]);
            new[4] = old[4] + work;
        }
    }
    new[0] = 1.0;
    double residual = (E - new[1]) - (W - new[2]) + (D - new[3]);
    if (fabs(residual) > new[6]) new[6] = fabs(residual), new[7] = t;
    new[8] = larger(larger(larger(new[8], fabs(E - new[1])), fabs(W - new[2])), fabs(D - new[3]));
    new[5] = larger(new[5], fabs(new[4] - (W - new[2])));
    new[9] = t;
    if (recompute == 1) {
        new[10] = dot(memory, indices, e, g, n);
    } else if (recompute == 2) {
        for (int64_t i = 0; i < n; i++) {
            new[S + i] = memory[indices[e + i]];
            new[S + n + i] = memory[indices[g + i]];
        }
    }
    memory[out] = residual, memory[out + 1] = new[6], memory[out + 2] = new[7], memory[out + 3] = new[8];
    if (recompute != 0) memory[out + 4] = new[4], memory[out + 5] = new[5];
}

static void power(double *memory, double t, const int64_t *row, double sign, const int64_t *indices,
                  const double *old, double *new) {
    int64_t n = row[1], held = row[2], stored = row[5], first = row[8], out = row[9];
    int64_t e = first, f = first + n;
    double power = sign * dot(memory, indices, e, f, n);
    double storage = 0.0;
    for (int64_t i = 0; i < stored; i++) storage += memory[indices[first + 2 * n + i]]; /* sums to the storage */
    if (old[0] == 0.0) {
        new[1] = t, new[2] = power, new[3] = 0.0, new[4] = storage;
        new[5] = new[7] = new[10] = 0.0;
        new[6] = new[8] = new[9] = t;
    } else {
        memcpy(new, old, S * sizeof(double));
        double end = power;
        if (held) { /* the effort of the last tick acted over the whole tick */
            end = 0.0;
            for (int64_t i = 0; i < n; i++) end += old[S + i] * memory[indices[f + i]];
            end *= sign;
        }
        new[3] = old[3] + 0.5 * (old[2] + end) * (t - old[1]);
        new[1] = t, new[2] = power;
        double dissipation = new[3] - (storage - new[4]);
        if (dissipation >= new[5]) { /* at its peak (the latest time there starts a fall's window) */
            new[5] = dissipation, new[6] = t;
        } else if (new[5] - dissipation > new[7]) {
            new[7] = new[5] - dissipation, new[8] = new[6], new[9] = t;
        }
        new[10] = larger(larger(new[10], fabs(new[3])), fabs(storage - new[4]));
    }
    new[0] = 1.0;
    for (int64_t i = 0; i < n; i++) new[S + i] = memory[indices[e + i]];
    memory[out] = new[3];
    memory[out + 1] = new[3] - (storage - new[4]);
    memory[out + 2] = new[7], memory[out + 3] = new[8], memory[out + 4] = new[9], memory[out + 5] = new[10];
}

static void hold(double *memory, double t, const int64_t *row, const int64_t *indices, const double *old,
                 double *new, int64_t width) {
    int64_t n = row[1], from_work = row[4], first = row[8], out = row[9];
    int64_t e = first, f = first + n, x = first + 2 * n;
    int64_t m = from_work ? 1 : n;
    memcpy(new, old, width * sizeof(double));
    if (old[0] != 0.0) {
        double h = t - old[1];
        double received = 0.0;
        for (int64_t i = 0; i < m; i++) {
            double step = memory[indices[x + i]] - old[S + 2 * n + i];
            received += from_work ? step : old[S + i] * step;
        }
        double booked = 0.0, first_order = 0.0;
        for (int64_t i = 0; i < n; i++) {
            booked += old[S + i] * old[S + n + i];
            first_order += old[S + i] * (memory[indices[f + i]] - old[S + n + i]);
        }
        first_order *= 0.5 * h;
        new[2] += received - h * booked;
        new[3] += received;
        new[4] += first_order;
        new[5] += fabs(first_order);
        if (fabs(new[2] - new[4]) > new[6]) { /* the largest departure from a correct hold, and when */
            new[6] = fabs(new[2] - new[4]), new[7] = t;
        }
    }
    new[0] = 1.0, new[1] = t;
    for (int64_t i = 0; i < n; i++) {
        new[S + i] = memory[indices[e + i]];
        new[S + n + i] = memory[indices[f + i]];
    }
    for (int64_t i = 0; i < m; i++) new[S + 2 * n + i] = memory[indices[x + i]];
    memory[out] = new[2], memory[out + 1] = new[3], memory[out + 2] = new[4], memory[out + 3] = new[5];
    memory[out + 4] = new[6], memory[out + 5] = new[7];
}

/* Every monitor's figures at time t, into `next` and the signal memory. */
int64_t cm_monitor_output(double t, double *memory, double *floats, int64_t *ints) {
    int64_t m = ints[3], width = ints[4];
    const int64_t *config = ints + 5, *indices = ints + 5 + 10 * m;
    const double *signs = floats + 1;
    double *state = floats + 1 + m, *next = floats + 1 + m + m * width;
    int64_t tick = (int64_t)floats[0];
    for (int64_t k = 0; k < m; k++) {
        const int64_t *row = config + 10 * k;
        int64_t kind = row[0], period = row[6], offset = row[7];
        double *old = state + k * width, *new = next + k * width;
        if (kind == BALANCE) {
            balance(memory, t, row, indices, old, new);
        } else if (kind == POWER) {
            power(memory, t, row, signs[k], indices, old, new);
        } else if (tick >= offset && (tick - offset) % period == 0) {
            hold(memory, t, row, indices, old, new, width);
        } else { /* between the hold's firings its figures stay */
            memcpy(new, old, width * sizeof(double));
        }
    }
    return 0;
}

/* Commit the figures, count the tick. */
int64_t cm_monitor_update(double t, double *memory, double *floats, int64_t *ints) {
    (void)t, (void)memory;
    int64_t m = ints[3], width = ints[4];
    memcpy(floats + 1 + m, floats + 1 + m + m * width, m * width * sizeof(double));
    floats[0] += 1.0;
    return 0;
}
