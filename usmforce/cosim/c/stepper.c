/* The compiled stepping loop of usmforce.cosim.native_loop (issue 15, item 4).
 *
 * Runs communication steps k0 .. k1-1 of a schedule decided in Python (usmforce.cosim.schedule):
 * per step the `before` operations with (t_k, t_k), the record of row k, the `after` operations
 * with (t_k, t_k+1); `usl_point` runs the last point t_N (`before` and the record only). It does
 * exactly what the Python loop (usmforce.cosim.stepping) does with the same FMU instances, in the
 * same order, on the same doubles:
 *
 * - time from the integer counter: t_k = start + (double)k * step (compile with
 *   -ffp-contract=off: no fused multiply-add, the product is rounded as in Python);
 * - SET (one unit): copy the wired outputs into its input array, zero the inputs of the step's
 *   zero list, pass the delayed inputs through their FIFOs (ring buffers of d values: the oldest
 *   is read, the new one takes its place), then fmi2SetReal;
 * - ADVANCE (one unit): fmi2DoStep from t, fmi2GetReal of its outputs (which belong to t_out),
 *   then the finiteness check of every output;
 * - RECORD: row k of the recorder's array is t_k, then the recorded outputs.
 *
 * Every fmi2Status is checked (> fmi2Warning is a failure): the loop stops and leaves in the
 * usl_Loop the step, the unit, the call, the status and the time the failed call belongs to; the
 * Python side raises the error text of the Python loop from them. No allocation, no global state:
 * everything lives in memory the Python side owns.
 */
#include <math.h>
#include <stddef.h>
#include <stdint.h>

typedef int (*usl_SetReal)(void *, const unsigned int *, size_t, const double *);
typedef int (*usl_DoStep)(void *, double, double, int);
typedef int (*usl_GetReal)(void *, const unsigned int *, size_t, double *);

enum { USL_SET = 0, USL_ADVANCE = 1 };
enum { USL_CALL_SET = 1, USL_CALL_DOSTEP = 2, USL_CALL_GET = 3, USL_NONFINITE = 4 };

typedef struct {
    void *component;
    usl_SetReal set_real;            /* NULL: no inputs */
    usl_DoStep do_step;
    usl_GetReal get_real;            /* NULL: no outputs */
    const unsigned int *in_vr;
    size_t n_in;
    double *inp;                     /* the StepCalls input array */
    const unsigned int *out_vr;
    size_t n_out;
    double *out;                     /* the StepCalls output array */
    double h;                        /* the step size fmi2DoStep is given */
    int no_prior;                    /* noSetFMUStatePriorToCurrentPoint */
    int n_copies;                    /* input copy_dst[i] reads *copy_src[i] */
    const int *copy_dst;
    double *const *copy_src;
    int n_fifos;                     /* input fifo_input[f] passes through ring fifo_buf[f] of fifo_len[f] */
    const int *fifo_input;
    const int *fifo_len;
    double *const *fifo_buf;
    int *fifo_head;                  /* index of the oldest value */
} usl_Unit;

typedef struct {
    int kind;                        /* USL_SET or USL_ADVANCE */
    int unit;
    int n_zeros;                     /* SET: inputs read as 0 */
    const int *zeros;
} usl_Op;

typedef struct {
    int n_units;
    usl_Unit *units;
    double start, step;
    double *data;                    /* the recorder's rows, C order, `width` doubles each */
    int64_t width;
    double *const *col_src;          /* columns 1 .. width-1 */
    /* the failure, when a call returns 1 */
    int64_t fail_step;
    int fail_unit, fail_call, fail_status;
    double fail_t;
} usl_Loop;

static int fail(usl_Loop *L, int64_t k, int unit, int call, int status, double t)
{
    L->fail_step = k;
    L->fail_unit = unit;
    L->fail_call = call;
    L->fail_status = status;
    L->fail_t = t;
    return 1;
}

static int run_ops(usl_Loop *L, const usl_Op *ops, int n, double t, double t_out, int64_t k)
{
    for (int o = 0; o < n; o++) {
        const usl_Op *op = &ops[o];
        usl_Unit *u = &L->units[op->unit];
        int status;
        if (op->kind == USL_SET) {
            double *inp = u->inp;
            for (int i = 0; i < u->n_copies; i++)
                inp[u->copy_dst[i]] = *u->copy_src[i];
            for (int i = 0; i < op->n_zeros; i++)
                inp[op->zeros[i]] = 0.0;
            for (int f = 0; f < u->n_fifos; f++) {
                double *q = u->fifo_buf[f];
                int head = u->fifo_head[f], j = u->fifo_input[f];
                double oldest = q[head];
                q[head] = inp[j];
                inp[j] = oldest;
                u->fifo_head[f] = head + 1 == u->fifo_len[f] ? 0 : head + 1;
            }
            status = u->set_real(u->component, u->in_vr, u->n_in, inp);
            if (status > 1)
                return fail(L, k, op->unit, USL_CALL_SET, status, t);
        } else {
            status = u->do_step(u->component, t, u->h, u->no_prior);
            if (status > 1)
                return fail(L, k, op->unit, USL_CALL_DOSTEP, status, t);
            if (u->get_real != NULL) {
                status = u->get_real(u->component, u->out_vr, u->n_out, u->out);
                if (status > 1)
                    return fail(L, k, op->unit, USL_CALL_GET, status, t_out);
                for (size_t j = 0; j < u->n_out; j++)
                    if (!isfinite(u->out[j]))
                        return fail(L, k, op->unit, USL_NONFINITE, 0, t_out);
            }
        }
    }
    return 0;
}

static void record(const usl_Loop *L, int64_t k, double t)
{
    double *row = L->data + k * L->width;
    row[0] = t;
    for (int64_t c = 1; c < L->width; c++)
        row[c] = *L->col_src[c - 1];
}

/* Steps k0 .. k1-1; 0, or 1 and the failure in L. */
int usl_steps(usl_Loop *L, const usl_Op *before, int n_before, const usl_Op *after, int n_after,
              int64_t k0, int64_t k1)
{
    for (int64_t k = k0; k < k1; k++) {
        double t = L->start + (double)k * L->step;
        if (run_ops(L, before, n_before, t, t, k))
            return 1;
        record(L, k, t);
        double t_next = L->start + (double)(k + 1) * L->step;
        if (run_ops(L, after, n_after, t, t_next, k))
            return 1;
    }
    return 0;
}

/* The last point t_k: `before`, then row k. */
int usl_point(usl_Loop *L, const usl_Op *before, int n_before, int64_t k)
{
    double t = L->start + (double)k * L->step;
    if (run_ops(L, before, n_before, t, t, k))
        return 1;
    record(L, k, t);
    return 0;
}

/* The layout the Python side was written for (its ctypes structures are checked against it). */
int usl_layout(int64_t *sizes)
{
    sizes[0] = (int64_t)sizeof(usl_Unit);
    sizes[1] = (int64_t)sizeof(usl_Op);
    sizes[2] = (int64_t)sizeof(usl_Loop);
    return 3;
}
