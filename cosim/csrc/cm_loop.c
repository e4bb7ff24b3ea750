/* The master's tick loop in C, for diagrams whose blocks are compiled (cosim/fused.py).

   It does what cosim/master.py's Python loop does, tick by tick and in the same
   order: the due blocks' outputs in evaluation order, the NaN/inf check, the
   recorder's sample, the due blocks' updates. A block is an op: a compiled
   kernel (a C function pointer, e.g. a numba cfunc), a plant FMU's own C calls
   (fmi3/fmi2 Set, DoStep, Get), or a Python block, for which the loop returns
   so that Python calls it and resumes the loop after it. The loop also returns
   whenever something needs Python: the recorder's chunk is full, a signal is
   not finite, an FMU's status is not OK, a kernel fails, the segment ends
   (progress, Ctrl-C). Its place (tick, stage, op) is kept in the struct, so a
   return loses nothing and the next call goes on from there. */

#include <math.h>
#include <stddef.h>
#include <stdint.h>

typedef int64_t (*cm_kernel)(double t, double *mem, double *f, int64_t *i);

typedef int (*fmi3_set_float64)(void *, const unsigned int *, size_t, const double *, size_t);
typedef int (*fmi3_get_float64)(void *, const unsigned int *, size_t, double *, size_t);
typedef int (*fmi3_do_step)(void *, double, double, int8_t, int8_t *, int8_t *, int8_t *, double *);
typedef int (*fmi2_set_real)(void *, const unsigned int *, size_t, const double *);
typedef int (*fmi2_get_real)(void *, const unsigned int *, size_t, double *);
typedef int (*fmi2_do_step)(void *, double, double, int);

enum { OP_KERNEL = 0, OP_PYTHON = 1, OP_FMU = 2 };
enum { STAGE_OUTPUTS = 0, STAGE_CHECK = 1, STAGE_UPDATES = 2 };
enum {
    RET_SEGMENT = 0, /* reached the segment's last tick (its updates done) */
    RET_PYTHON = 1,  /* op `op` is a Python block: call it, then resume */
    RET_NONFINITE = 2,
    RET_CHUNK = 3,   /* the recorder's chunk is full: flush, then resume */
    RET_FMU = 4,     /* an FMU call returned `status` (or the FMU ended the simulation) */
    RET_KERNEL = 5,  /* a kernel returned `status` != 0 */
    RET_LAST = 6,    /* the last tick's outputs computed and recorded: the run is done */
    RET_TICK = 7,    /* asked to stop after this tick's updates (an end_run request) */
};

typedef struct {
    int64_t version;        /* 2 or 3 */
    void *instance;
    void *set, *get, *step; /* the FMU's own functions */
    unsigned int *vr_in, *vr_out;
    int64_t n_in, n_out, values_in, values_out;
    double *in, *out;       /* the inputs' place in memory (in FMU order), the outputs' */
    double dt;
    int64_t feedthrough;    /* inputs set in output (else in update) */
    int8_t *flags;          /* fmi3: eventHandlingNeeded, terminateSimulation, earlyReturn */
    double *last_time;      /* fmi3: lastSuccessfulTime */
    int64_t warnings;       /* warning statuses met (FmuBlock.warnings) */
    int64_t what;           /* the call that returned to Python: 0 set, 1 get, 2 doStep */
} cm_fmu;

typedef struct {
    int64_t kind;
    cm_kernel fn;
    double *f;
    int64_t *i;
    cm_fmu *fmu;
} cm_op;

typedef struct {
    double t0, h;
    int64_t n;              /* the run's last tick */
    double *mem;
    int64_t n_mem;
    int64_t warmup, length; /* rows of the schedule: one per tick before warmup, then one per phase */
    int64_t *out_start, *out_ops; /* per row p: out_ops[out_start[p] .. out_start[p+1]) */
    int64_t *up_start, *up_ops;
    cm_op *ops;             /* op 2b is block b's output, 2b + 1 its update */
    /* recorder: every `decimation`-th tick, mem[index[j]] into values[row * width + j] */
    int64_t decimation, width, chunk_rows, row;
    int64_t *index;
    double *values, *times;
    int64_t *ticks;
    /* where the loop is, and why it returned */
    int64_t k, stage, pos;
    int64_t op, status;
    int64_t stop_after_tick;
} cm_loop;

/* An FMU call's status: a warning is counted and the tick goes on (FmuBlock._status), anything
   worse is Python's to report, with which call it was (0 set, 1 get, 2 doStep). */
static int fmu_checked(cm_fmu *m, int status, int64_t what) {
    if (status == 1) {
        m->warnings++;
        return 0;
    }
    if (status) m->what = what;
    return status;
}

static int fmu_set(cm_fmu *m) {
    if (m->n_in == 0) return 0;
    if (m->version == 3)
        return fmu_checked(
            m, ((fmi3_set_float64)m->set)(m->instance, m->vr_in, (size_t)m->n_in, m->in, (size_t)m->values_in), 0);
    return fmu_checked(m, ((fmi2_set_real)m->set)(m->instance, m->vr_in, (size_t)m->n_in, m->in), 0);
}

static int fmu_get(cm_fmu *m) {
    if (m->n_out == 0) return 0;
    if (m->version == 3)
        return fmu_checked(
            m, ((fmi3_get_float64)m->get)(m->instance, m->vr_out, (size_t)m->n_out, m->out, (size_t)m->values_out), 1);
    return fmu_checked(m, ((fmi2_get_real)m->get)(m->instance, m->vr_out, (size_t)m->n_out, m->out), 1);
}

/* The FMU's output op (FmuBlock.output): a feedthrough FMU is given its inputs first. */
static int fmu_output(cm_fmu *m) {
    int status = m->feedthrough ? fmu_set(m) : 0;
    return status ? status : fmu_get(m);
}

/* The FMU's update op (FmuBlock.update): inputs held over the step, then the step. Nonzero
   when Python must look: an error status, or (fmi3, status OK) the FMU ended the simulation. */
static int fmu_update(cm_fmu *m, double t) {
    int status = m->feedthrough ? 0 : fmu_set(m);
    if (status) return status;
    if (m->version == 3) {
        status = ((fmi3_do_step)m->step)(m->instance, t, m->dt, 1, &m->flags[0], &m->flags[1], &m->flags[2],
                                         m->last_time);
        if (status == 0 && m->flags[1]) {
            m->what = 2;
            return -1;
        }
    } else {
        status = ((fmi2_do_step)m->step)(m->instance, t, m->dt, 1);
    }
    return fmu_checked(m, status, 2);
}

/* 1 if every value of the memory is finite (x * 0 is NaN exactly for an inf or a NaN). Eight
   sums side by side: one running sum would wait on each addition (a few cycles each). */
static int all_finite(const double *mem, int64_t n) {
    double probe[8] = {0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0};
    int64_t j = 0;
    for (; j + 8 <= n; j += 8)
        for (int r = 0; r < 8; r++) probe[r] += mem[j + r] * 0.0;
    for (; j < n; j++) probe[0] += mem[j] * 0.0;
    double total = 0.0;
    for (int r = 0; r < 8; r++) total += probe[r];
    return total == 0.0;
}

/* Run op `o` of the current stage; returns a RET_* code, or -1 to go on. */
static int64_t run_op(cm_loop *L, int64_t o, double t, int64_t updating) {
    cm_op *op = &L->ops[o];
    int64_t status;
    switch (op->kind) {
    case OP_KERNEL:
        status = op->fn(t, L->mem, op->f, op->i);
        if (status) { L->op = o; L->status = status; return RET_KERNEL; }
        return -1;
    case OP_FMU:
        status = updating ? fmu_update(op->fmu, t) : fmu_output(op->fmu);
        if (status) { L->op = o; L->status = status; return RET_FMU; }
        return -1;
    default:
        L->op = o;
        return RET_PYTHON;
    }
}

/* Go on from where the loop is, up to tick `k_stop` (its updates included) or the run's end.
   Ops before `pos` in the current stage are done; a returned op (Python, FMU, kernel) counts
   as done: the caller has handled it when it calls again. */
int64_t cm_loop_run(cm_loop *L, int64_t k_stop) {
    for (; L->k <= L->n; L->k++, L->stage = STAGE_OUTPUTS, L->pos = 0) {
        int64_t k = L->k, p = k < L->warmup ? k : L->warmup + k % L->length;
        double t = L->t0 + (double)k * L->h;
        if (L->stage == STAGE_OUTPUTS) {
            for (int64_t a = L->out_start[p] + L->pos; a < L->out_start[p + 1]; a++) {
                int64_t code = run_op(L, L->out_ops[a], t, 0);
                L->pos = a - L->out_start[p] + 1;
                if (code >= 0) return code;
            }
            L->stage = STAGE_CHECK;
            L->pos = 0;
        }
        if (L->stage == STAGE_CHECK) {
            if (!all_finite(L->mem, L->n_mem)) return RET_NONFINITE;
            if (L->decimation && k % L->decimation == 0) {
                double *row = L->values + L->row * L->width;
                for (int64_t j = 0; j < L->width; j++) row[j] = L->mem[L->index[j]];
                L->ticks[L->row] = k;
                L->times[L->row] = t;
                L->row++;
            }
            L->stage = STAGE_UPDATES;
            if (k == L->n) return RET_LAST;
            if (L->decimation && L->row == L->chunk_rows) return RET_CHUNK;
        }
        for (int64_t a = L->up_start[p] + L->pos; a < L->up_start[p + 1]; a++) {
            int64_t code = run_op(L, L->up_ops[a], t, 1);
            L->pos = a - L->up_start[p] + 1;
            if (code >= 0) return code;
        }
        if (L->stop_after_tick) return RET_TICK;
        if (k >= k_stop) {
            L->k++, L->stage = STAGE_OUTPUTS, L->pos = 0;
            return RET_SEGMENT;
        }
    }
    return RET_LAST;
}
