/* usmf_core.c: the part of the native FMI layers that does not depend on the FMI version
 * (usmf_core.h): the instance block, Var.check, the value setters, the preview of outputs in
 * Initialization Mode, the checked publish and step, the FMU state and its serialisation.
 *
 * Behaviour taken from the pythonfmu runtime (usmforce.runtime.slave.TableSlave), so that every
 * flavour logs the same messages, "<instance>: <text>", category logStatusError:
 * - a parameter value is checked as it is set (Var.check); an invalid one is not stored and the
 *   call fails ("invalid parameter: ..."); a non-finite input is refused likewise;
 * - outputs read in Initialization Mode are those the FMU will have at the start time: they
 *   come from a throwaway core built from the current parameters (a "preview"), dropped again;
 * - the exit from Initialization Mode builds the core (table checks, model checks: "invalid
 *   parameters: ...") and publishes its outputs;
 * - a step refuses a step size that is not > 0, and reports a failing core step
 *   ("step at t = ...: <Type>: ...").
 * Every failure is an error status, never fatal: the instance stays usable for a state restore,
 * a reset, terminate and free (a step is refused until a state is restored or the instance is reset).
 *
 * C99, libm only.
 */
#include <math.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "usmf_core.h"
#include "usmf_pyfmt.h"

#define ALIGN16(n) (((n) + 15u) & ~(size_t)15u)

usmf_Head *usmf_head(const usmf_Instance *c) { return (usmf_Head *)c->block; }
static double *values_of(const usmf_Instance *c) { return (double *)(c->block + c->values_offset); }
static void *core(const usmf_Instance *c) { return c->block + c->core_offset; }

int usmf_fail(usmf_Instance *c, const char *fmt, ...) {
    char text[USMF_MSG_LEN], full[USMF_MSG_LEN + 256];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(text, sizeof text, fmt, ap);
    va_end(ap);
    snprintf(full, sizeof full, "%s: %s", c->name, text);
    if (c->log_error) c->log_error(c, full);
    return 1;
}

/* ---- Var.check ------------------------------------------------------------------------------- */
int usmf_check_var(const usmf_Var *var, double v, char *msg, size_t n) {
    char b[USMF_NUM_LEN];
    if (!isfinite(v)) {
        snprintf(msg, n, "%s = %s is not finite", var->name, usmf_repr(v, b, sizeof b));
        return 1;
    }
    if (var->type == USMF_INTEGER && v != trunc(v)) {
        snprintf(msg, n, "%s = %s must be an integer", var->name, usmf_repr(v, b, sizeof b));
        return 1;
    }
    int bad_lo = var->has_lo && (v < var->lo || (var->lo_open && v == var->lo));
    int bad_hi = var->has_hi && (v > var->hi || (var->hi_open && v == var->hi));
    if (bad_lo || bad_hi) {
        snprintf(msg, n, "%s = %s%s is outside its admissible range %s", var->name,
                 usmf_repr(v, b, sizeof b), var->unit_suffix, var->admissible);
        return 1;
    }
    return 0;
}

/* ---- the instance ------------------------------------------------------------------------------ */
static const char *MODE_NAME[] = {"Instantiated", "Initialization Mode", "Step Mode", "Terminated"};

static void start_values(usmf_Instance *c) {
    double *v = values_of(c);
    for (size_t i = 0; i < usmf_model.n_vars; i++) v[i] = usmf_model.vars[i].start;
}

static void start_outputs(usmf_Instance *c) {
    double *v = values_of(c);
    for (size_t i = 0; i < usmf_model.n_vars; i++)
        if (usmf_model.vars[i].causality == USMF_OUTPUT) v[i] = usmf_model.vars[i].start;
}

int usmf_new_block(usmf_Instance *c, const char *name) {
    c->name = malloc(strlen(name) + 1);
    c->values_offset = ALIGN16(sizeof(usmf_Head));
    c->core_offset = ALIGN16(c->values_offset + usmf_model.n_vars * sizeof(double));
    c->block_size = ALIGN16(c->core_offset + usmf_model.core_size);
    c->block = calloc(1, c->block_size);
    if (!c->name || !c->block) {
        usmf_free_block(c);
        return 1;
    }
    strcpy(c->name, name);
    usmf_head(c)->mode = USMF_INSTANTIATED;
    start_values(c);
    return 0;
}

void usmf_free_block(usmf_Instance *c) {
    free(c->block);
    free(c->name);
    c->block = NULL;
    c->name = NULL;
}

int usmf_allowed(usmf_Instance *c, int mask, const char *fn) {
    if (mask & (1 << usmf_head(c)->mode)) return 1;
    usmf_fail(c, "%s is not allowed in state %s", fn, MODE_NAME[usmf_head(c)->mode]);
    return 0;
}

/* the outputs of `v` finite (no NaN is ever given with an OK status); else the message, with `when` */
static int outputs_finite(const double *v, const char *when, char *msg, size_t n) {
    char b[USMF_NUM_LEN];
    for (size_t i = 0; i < usmf_model.n_vars; i++)
        if (usmf_model.vars[i].causality == USMF_OUTPUT && !isfinite(v[i])) {
            snprintf(msg, n, "%s: output %s = %s is not finite", when, usmf_model.vars[i].name,
                     usmf_repr(v[i], b, sizeof b));
            return 0;
        }
    return 1;
}

/* publish into a copy of the values; they are kept only if every output is finite (initialisation and the
   preview: once per run; a step checks the outputs it writes itself, usmf_put_outputs) */
static int publish_checked(usmf_Instance *c, void *core_, char *msg, size_t n) {
    size_t bytes = usmf_model.n_vars * sizeof(double);
    double *scratch = malloc(bytes ? bytes : 1);
    if (!scratch) { snprintf(msg, n, "out of memory"); return 1; }
    memcpy(scratch, values_of(c), bytes);
    int rc = usmf_model.publish(core_, scratch, msg, n);
    if (!rc && !outputs_finite(scratch, "initialisation", msg, n)) rc = 1;
    if (!rc) memcpy(values_of(c), scratch, bytes);
    free(scratch);
    return rc;
}

/* the outputs a step produced, written only if every one is finite: where they are produced, not a scan of the
   table after each step. The message names the first non-finite one in value-reference order, as
   TableSlave._publish_checked does. */
int usmf_put_outputs(double *v, const unsigned int vr[], const double out[], size_t k, double t, char *msg,
                     size_t n) {
    size_t bad = k;
    for (size_t i = 0; i < k; i++)
        if (!isfinite(out[i]) && (bad == k || vr[i] < vr[bad])) bad = i;
    if (bad < k) {
        char b[USMF_NUM_LEN], g[USMF_NUM_LEN];
        snprintf(msg, n, "step at t = %s s: output %s = %s is not finite", usmf_fmt_g(t, 6, g, sizeof g),
                 usmf_model.vars[vr[bad]].name, usmf_repr(out[bad], b, sizeof b));
        return 1;
    }
    for (size_t i = 0; i < k; i++) v[vr[i]] = out[i];
    return 0;
}

static int preview(usmf_Instance *c) {
    char msg[USMF_MSG_LEN];
    void *tmp = calloc(1, usmf_model.core_size ? usmf_model.core_size : 1);
    if (!tmp) return usmf_fail(c, "out of memory");
    int rc = usmf_model.init(tmp, values_of(c), usmf_head(c)->start_time, msg, sizeof msg);
    if (!rc) rc = publish_checked(c, tmp, msg, sizeof msg);
    free(tmp);
    if (rc) return usmf_fail(c, "%s", msg);
    usmf_head(c)->previewed = 1;
    return 0;
}

static int is_time(const usmf_Instance *c, unsigned int vr) {
    return c->api->time_vr && vr == usmf_model.n_vars;
}

/* the message of a value reference check_vrs refuses */
static int bad_vr(usmf_Instance *c, unsigned int vr, int type, const char *fn) {
    if (!is_time(c, vr)) {
        usmf_fail(c, "%s: no variable has value reference %u", fn, vr);
        return 0;
    }
    usmf_fail(c, "%s: variable time (value reference %u) is not %s", fn, vr, c->api->type_name[type]);
    return 0;
}

/* every vr names a variable of `type` (or the time, a Real, if the api has it) */
static int check_vrs(usmf_Instance *c, const unsigned int vr[], size_t nvr, int type, const char *fn) {
    for (size_t i = 0; i < nvr; i++) {
        if (vr[i] < usmf_model.n_vars) {
            if (usmf_model.vars[vr[i]].type == type) continue;
            usmf_fail(c, "%s: variable %s (value reference %u) is not %s", fn, usmf_model.vars[vr[i]].name, vr[i],
                      c->api->type_name[type]);
            return 0;
        }
        if (!(is_time(c, vr[i]) && type == USMF_REAL)) return bad_vr(c, vr[i], type, fn);
    }
    return 1;
}

/* check one value as the pythonfmu setters check it (nothing is stored) */
static int check_value(usmf_Instance *c, unsigned int vr, double value, const char *fn) {
    char msg[USMF_MSG_LEN], b[USMF_NUM_LEN];
    if (is_time(c, vr)) return usmf_fail(c, "%s: time is the independent variable: it cannot be set", fn);
    const usmf_Var *var = &usmf_model.vars[vr];
    usmf_Head *h = usmf_head(c);
    if (var->causality == USMF_PARAMETER) {
        if (h->mode != USMF_INSTANTIATED && h->mode != USMF_INIT)
            return usmf_fail(c, "%s: parameter %s is fixed: it can only be set before the end of initialisation",
                             fn, var->name);
        if (usmf_check_var(var, value, msg, sizeof msg)) return usmf_fail(c, "invalid parameter: %s", msg);
        return 0;
    }
    if (var->causality == USMF_INPUT) {
        if (!isfinite(value))
            return usmf_fail(c, "input %s = %s is not finite; refused (last finite value kept)", var->name,
                             usmf_repr(value, b, sizeof b));
        return 0;
    }
    return usmf_fail(c, "%s: %s is an output: it cannot be set", fn, var->name);
}

const double *usmf_read(usmf_Instance *c, const char *fn, const unsigned int vr[], size_t nvr, int type) {
    if (!check_vrs(c, vr, nvr, type, fn)) return NULL;
    if (usmf_head(c)->mode == USMF_INIT && !usmf_head(c)->previewed && preview(c)) return NULL;
    return values_of(c);
}

double usmf_value_of(const usmf_Instance *c, const double *v, unsigned int vr) {
    return is_time(c, vr) ? usmf_head(c)->time : v[vr];
}

/* every vr an input of `type` and every value finite: what check_vrs and check_value accept of a set of inputs,
   tested in one pass (anything else goes through them, for their messages) */
static int plain_inputs(const unsigned int vr[], size_t nvr, int type, const double *value) {
    for (size_t i = 0; i < nvr; i++) {
        if (vr[i] >= usmf_model.n_vars) return 0;
        const usmf_Var *var = &usmf_model.vars[vr[i]];
        if (var->type != type || var->causality != USMF_INPUT || (value && !isfinite(value[i]))) return 0;
    }
    return 1;
}

int usmf_set(usmf_Instance *c, const char *fn, const unsigned int vr[], size_t nvr, int type, const double *value,
             const int *ivalue) {
    if (plain_inputs(vr, nvr, type, value)) {   /* what a step sets: one pass, nothing else to decide */
        double *v = values_of(c);
        for (size_t i = 0; i < nvr; i++) v[vr[i]] = value ? value[i] : (double)ivalue[i];
        return 0;
    }
    if (!check_vrs(c, vr, nvr, type, fn)) return 1;
    for (size_t i = 0; i < nvr; i++)
        if (check_value(c, vr[i], value ? value[i] : (double)ivalue[i], fn)) return 1;
    int parameter = 0;
    for (size_t i = 0; i < nvr; i++) {
        values_of(c)[vr[i]] = value ? value[i] : (double)ivalue[i];
        parameter |= usmf_model.vars[vr[i]].causality == USMF_PARAMETER;
    }
    if (parameter) {   /* outputs read in Initialization Mode are computed again; until then they hold their
                          start values (what check_block expects of a state that is not previewed) */
        usmf_head(c)->previewed = 0;
        start_outputs(c);
    }
    return 0;
}

/* ---- the life cycle ------------------------------------------------------------------------------ */
int usmf_setup(usmf_Instance *c, const char *fn, int tolerance_defined, double tolerance, double start_time,
               int stop_time_defined, double stop_time) {
    char a[USMF_NUM_LEN], b[USMF_NUM_LEN];
    if (!isfinite(start_time))
        return usmf_fail(c, "%s: start time %s s is not finite", fn, usmf_repr(start_time, a, sizeof a));
    if (stop_time_defined && !(isfinite(stop_time) && stop_time >= start_time))
        return usmf_fail(c, "%s: stop time %s s is not finite and >= the start time %s s", fn,
                         usmf_repr(stop_time, a, sizeof a), usmf_repr(start_time, b, sizeof b));
    if (tolerance_defined && !(isfinite(tolerance) && tolerance > 0.0))
        return usmf_fail(c, "%s: tolerance %s is not finite and > 0", fn, usmf_repr(tolerance, a, sizeof a));
    usmf_head(c)->start_time = start_time;
    usmf_head(c)->time = start_time;
    usmf_head(c)->previewed = 0;
    return 0;
}

void usmf_enter_init(usmf_Instance *c) {
    usmf_head(c)->mode = USMF_INIT;
    usmf_head(c)->previewed = 0;
}

int usmf_exit_init(usmf_Instance *c) {
    char msg[USMF_MSG_LEN];
    usmf_Head *h = usmf_head(c);
    memset(core(c), 0, usmf_model.core_size);
    if (usmf_model.init(core(c), values_of(c), h->start_time, msg, sizeof msg)) return usmf_fail(c, "%s", msg);
    if (publish_checked(c, core(c), msg, sizeof msg)) return usmf_fail(c, "%s", msg);
    h->mode = USMF_STEP;
    h->built = 1;
    h->failed = 0;
    h->time = h->start_time;
    return 0;
}

void usmf_terminate(usmf_Instance *c) { usmf_head(c)->mode = USMF_TERMINATED; }

void usmf_reset(usmf_Instance *c) {
    memset(c->block, 0, c->block_size);
    usmf_head(c)->mode = USMF_INSTANTIATED;
    start_values(c);
}

/* Communication point continuity: a step must start where the last one ended, within
   STEP_TOLERANCE relative to the scale of the run's times, the larger of |last point| and |start
   time| (the rounding of a master that computes t_k = t0 + k h instead of summing: a few ulps of
   the larger of t0 and t_k); the tolerance does not depend on the new step size, so a huge h
   cannot stretch it; going back, jumping ahead, NaN or inf are refused (an FMU state restores an
   earlier point). A step that does not advance the time (t + h == t in double precision: h below
   half an ulp of t, e.g. at a start time of 1e308) is refused: the FMU's time would never move. */
#define STEP_TOLERANCE 1e-9

static int at_last_point(const usmf_Head *hd, double t) {
    return fabs(t - hd->time) <= STEP_TOLERANCE * fmax(fabs(hd->time), fabs(hd->start_time));
}

/* the message of a step refused by what the call brings in (usmf_do_step's first test), formatted only then */
static int refuse_step(usmf_Instance *c, double t, double h) {
    char b[USMF_NUM_LEN], g[USMF_NUM_LEN];
    usmf_Head *hd = usmf_head(c);
    if (!(h > 0.0)) return usmf_fail(c, "communication step size %s s must be > 0", usmf_repr(h, b, sizeof b));
    if (hd->failed)
        return usmf_fail(c, "doStep after a failed step: restore an FMU state (%s) or reset the instance",
                         c->api->set_state);
    if (!at_last_point(hd, t))
        return usmf_fail(c, "doStep at t = %s s: the last communication point is %s s (a step starts where the last "
                         "one ended)", usmf_repr(t, b, sizeof b), usmf_repr(hd->time, g, sizeof g));
    return usmf_fail(c, "doStep at t = %s s: communication step size %s s does not advance the time (t + h == t)",
                     usmf_repr(t, b, sizeof b), usmf_repr(h, g, sizeof g));
}

/* The step size, the instance's state and the communication point are checked here, once, in one test; the
   model's step then reads its inputs (checked as they were set) and writes its outputs only if they are finite
   (usmf_put_outputs): nothing is copied or scanned per step. A failed step leaves the values as they were. */
int usmf_do_step(usmf_Instance *c, double t, double h) {
    usmf_Head *hd = usmf_head(c);
    if (!(h > 0.0) || hd->failed || !at_last_point(hd, t) || t + h == t)
        return refuse_step(c, t, h);
    char msg[USMF_MSG_LEN];
    if (usmf_model.step(core(c), values_of(c), t, h, msg, sizeof msg)) {
        hd->failed = 1;
        return usmf_fail(c, "%s", msg);
    }
    hd->time = t + h;
    return 0;
}

/* ---- FMU state: a copy of the instance's block ----------------------------------------------- */
#define STATE_MAGIC 0x55534d46u   /* "USMF" */
#define GUID_LEN 64               /* GUID field of a state and of its serialisation (NUL padded) */

typedef struct {
    uint32_t magic;
    char guid[GUID_LEN];          /* the model whose instance made it (compared as text: a state is
                                     one of the same binary, whichever copy of it is loaded) */
    char identifier[GUID_LEN];    /* its modelIdentifier, for the messages */
    size_t size;
    unsigned char *data;
} State;

static int is_state(const State *s) { return s && s->magic == STATE_MAGIC; }

static int ours(const State *s, const usmf_Instance *c) {
    return strncmp(s->guid, usmf_model.guid, GUID_LEN) == 0 && s->size == c->block_size;
}

static int same_bits(double a, double b) { return memcmp(&a, &b, sizeof a) == 0; }

/* The outputs of a state (issue 33) are those the FMU would give in it, so that a restored state
   never hands out an output its core does not have (a NaN with OK, or any other number):
   - finite, in every state (publish_checked keeps only finite outputs): check_block, before the core;
   - Instantiated, or Initialization Mode before a preview: the start values (nothing has computed
     an output yet; usmf_set puts them back when a parameter changes after a preview);
   - Initialization Mode after a preview: the preview of its parameters (a core built from them,
     published over the start values), computed again here;
   - after the exit from Initialization Mode, while the last step has not failed: what publish writes
     from the state's core, computed again here from a copy of it (the plant's sensor values, the
     reference's f_ref); an output publish does not write (a controller's u: the step writes it) and the
     core's own output values are checked by the model's check_core against its state (the plant's
     true values from x and v, its measured force as far as the noise allows: core/model checks);
   - after a failed step: finite only. They are the outputs of the last successful step, which the
     core (advanced into the failed step) no longer holds, and no step follows before a restore.
   0 if they are, else 1 and the reason. */
static int check_outputs(const usmf_Instance *c, const unsigned char *block, const usmf_Head *h, char *msg, size_t n) {
    const double *v = (const double *)(block + c->values_offset);
    size_t bytes = usmf_model.n_vars * sizeof(double);
    char a[USMF_NUM_LEN], b[USMF_NUM_LEN], m[USMF_MSG_LEN - 128];
    if (h->built && h->failed) return 0;   /* finite: check_block */
    const char *what = "";
    double *expect = malloc(bytes ? bytes : 1);
    void *tmp = calloc(1, usmf_model.core_size ? usmf_model.core_size : 1);
    int rc = !expect || !tmp;
    if (rc) snprintf(msg, n, "out of memory");
    if (!rc) memcpy(expect, v, bytes);
    if (!rc && !h->built) {   /* the start values, then in a previewed state the preview over them */
        for (size_t i = 0; i < usmf_model.n_vars; i++)
            if (usmf_model.vars[i].causality == USMF_OUTPUT) expect[i] = usmf_model.vars[i].start;
        what = h->previewed ? "the preview of its parameters" : "its start value (no output is computed yet)";
        if (h->previewed && (usmf_model.init(tmp, expect, h->start_time, m, sizeof m)
                             || usmf_model.publish(tmp, expect, m, sizeof m))) {
            snprintf(msg, n, "its outputs are marked as previewed, but its parameters give no preview (%s)", m);
            rc = 1;
        }
    } else if (!rc) {         /* publish from a copy of the core */
        what = "the value its core gives";
        memcpy(tmp, block + c->core_offset, usmf_model.core_size);
        if (usmf_model.publish(tmp, expect, m, sizeof m)) {
            snprintf(msg, n, "its core gives no outputs (%s)", m);
            rc = 1;
        }
    }
    for (size_t i = 0; !rc && i < usmf_model.n_vars; i++)
        if (usmf_model.vars[i].causality == USMF_OUTPUT && !same_bits(v[i], expect[i])) {
            snprintf(msg, n, "output %s = %s is not %s, %s", usmf_model.vars[i].name, usmf_repr(v[i], a, sizeof a),
                     what, usmf_repr(expect[i], b, sizeof b));
            rc = 1;
        }
    free(expect);
    free(tmp);
    return rc;
}

/* A block (head, values, core) from a state, checked before anything uses it: every field of the
   head, every value as the setters check it (parameters: Var.check; inputs: finite; outputs: finite),
   the core through the model's check_core, and the outputs against what the FMU computes
   (check_outputs). Hostile or corrupted bytes give a reason, never a read outside
   the instance or a step that does not end. 0 if valid, else 1 and the reason. */
static int check_block(const usmf_Instance *c, const unsigned char *block, char *msg, size_t n) {
    usmf_Head h;
    char m[USMF_MSG_LEN - 64];   /* room for the prefixes below */
    memcpy(&h, block, sizeof h);
    if (h.mode < USMF_INSTANTIATED || h.mode > USMF_TERMINATED) {
        snprintf(msg, n, "mode %d is not one of the four states", h.mode);
        return 1;
    }
    if ((h.previewed | h.built | h.failed) & ~1) {
        snprintf(msg, n, "a flag is neither 0 nor 1 (previewed %d, built %d, failed %d)", h.previewed, h.built, h.failed);
        return 1;
    }
    if ((h.mode >= USMF_STEP) != h.built || (h.failed && !h.built)) {   /* built: after the exit from Initialization Mode */
        snprintf(msg, n, "mode %s with built %d and failed %d is not a state an instance can be in",
                 MODE_NAME[h.mode], h.built, h.failed);
        return 1;
    }
    if (!isfinite(h.start_time) || !isfinite(h.time) || h.time < h.start_time) {
        char a[USMF_NUM_LEN], b[USMF_NUM_LEN];
        snprintf(msg, n, "time %s s and start time %s s are not finite and in order", usmf_repr(h.time, a, sizeof a),
                 usmf_repr(h.start_time, b, sizeof b));
        return 1;
    }
    const double *v = (const double *)(block + c->values_offset);
    for (size_t i = 0; i < usmf_model.n_vars; i++) {
        const usmf_Var *var = &usmf_model.vars[i];
        if (var->causality == USMF_PARAMETER && usmf_check_var(var, v[i], m, sizeof m)) {
            snprintf(msg, n, "invalid parameter: %s", m);
            return 1;
        }
        if (var->causality == USMF_INPUT && !isfinite(v[i])) {
            snprintf(msg, n, "input %s = %s is not finite", var->name, usmf_repr(v[i], m, sizeof m));
            return 1;
        }
        if (var->causality == USMF_OUTPUT && !isfinite(v[i])) {   /* in every state (publish_checked) */
            snprintf(msg, n, "output %s = %s is not finite", var->name, usmf_repr(v[i], m, sizeof m));
            return 1;
        }
    }
    if (h.built && usmf_model.check_core(block + c->core_offset, v, h.time, !h.failed, m, sizeof m)) {
        snprintf(msg, n, "core: %s", m);
        return 1;
    }
    return check_outputs(c, block, &h, msg, n);
}

static State *new_state(usmf_Instance *c, unsigned char *data) {
    State *s = calloc(1, sizeof *s);
    if (!s) return NULL;
    s->magic = STATE_MAGIC;
    strncpy(s->guid, usmf_model.guid, GUID_LEN - 1);
    strncpy(s->identifier, usmf_model.identifier, GUID_LEN - 1);
    s->size = c->block_size;
    s->data = data;
    return s;
}

static int not_ours(usmf_Instance *c, const char *fn, const State *s) {
    if (!is_state(s)) return usmf_fail(c, "%s: not an FMU state", fn);
    return usmf_fail(c, "%s: the state is one of %.63s (GUID %.63s, %lu bytes), not of this %s (GUID %s, %lu bytes)",
                     fn, s->identifier, s->guid, (unsigned long)s->size, usmf_model.identifier, usmf_model.guid,
                     (unsigned long)c->block_size);
}

int usmf_get_state(usmf_Instance *c, const char *fn, void **state) {
    char what[128];
    if (!state) return usmf_fail(c, "%s: NULL argument", fn);
    State *s = *state;
    snprintf(what, sizeof what, "%s (the state given to overwrite)", fn);
    if (s && !(is_state(s) && ours(s, c))) return not_ours(c, what, s);
    if (!s) {
        unsigned char *data = malloc(c->block_size);
        s = data ? new_state(c, data) : NULL;
        if (!s) { free(data); return usmf_fail(c, "out of memory"); }
    }
    memcpy(s->data, c->block, c->block_size);
    *state = s;
    return 0;
}

int usmf_set_state(usmf_Instance *c, const char *fn, void *state) {
    State *s = state;
    char msg[USMF_MSG_LEN];
    if (!(is_state(s) && ours(s, c))) return not_ours(c, fn, s);
    if (check_block(c, s->data, msg, sizeof msg)) return usmf_fail(c, "%s: invalid state: %s", fn, msg);
    memcpy(c->block, s->data, c->block_size);
    return 0;
}

void usmf_free_state(void **state) {
    if (!state || !*state) return;
    State *s = *state;
    s->magic = 0;
    free(s->data);
    free(s);
    *state = NULL;
}

/* serialised: 8 bytes "USMFSTAT", 8 bytes block size (little-endian), 64 bytes the GUID (NUL
   padded), then the block (host byte order and layout: the same binary reads it back) */
#define SER_HEADER (16 + GUID_LEN)

int usmf_serialized_size(usmf_Instance *c, const char *fn, void *state, size_t *size) {
    State *s = state;
    if (!size) return usmf_fail(c, "%s: NULL argument", fn);
    if (!(is_state(s) && ours(s, c))) return not_ours(c, fn, s);
    *size = SER_HEADER + s->size;
    return 0;
}

int usmf_serialize(usmf_Instance *c, const char *fn, void *state, unsigned char *out, size_t size) {
    State *s = state;
    if (!out) return usmf_fail(c, "%s: NULL argument", fn);
    if (!(is_state(s) && ours(s, c))) return not_ours(c, fn, s);
    if (size < SER_HEADER + s->size) return usmf_fail(c, "%s: buffer of %lu bytes is too small", fn, (unsigned long)size);
    memset(out, 0, SER_HEADER);
    memcpy(out, "USMFSTAT", 8);
    uint64_t n = s->size;
    for (int b = 0; b < 8; b++) out[8 + b] = (unsigned char)(n >> (8 * b));
    strncpy((char *)out + 16, usmf_model.guid, GUID_LEN - 1);
    memcpy(out + SER_HEADER, s->data, s->size);
    return 0;
}

/* The bytes are user input (a file): the header must be exactly this model's (GUID, its padding,
   the size), the block passes check_block; else an error and nothing changes (neither the
   instance nor a state given to overwrite). */
int usmf_deserialize(usmf_Instance *c, const char *fn, const unsigned char *in, size_t size, void **state) {
    char msg[USMF_MSG_LEN], what[128];
    if (!in || !state || size < SER_HEADER || memcmp(in, "USMFSTAT", 8) != 0)
        return usmf_fail(c, "%s: not a serialised state of a usmforce FMU", fn);
    uint64_t n = 0;
    for (int b = 7; b >= 0; b--) n = (n << 8) | in[8 + b];
    char guid[GUID_LEN], expect[GUID_LEN] = {0};
    memcpy(guid, in + 16, GUID_LEN - 1);
    guid[GUID_LEN - 1] = '\0';
    strncpy(expect, usmf_model.guid, GUID_LEN - 1);
    if (memcmp(in + 16, expect, GUID_LEN) != 0 || n != c->block_size || size != SER_HEADER + n)
        return usmf_fail(c, "%s: the state is not one of this %s (GUID %s, %lu bytes in %lu)", fn,
                         usmf_model.identifier, guid, (unsigned long)n, (unsigned long)size);
    State *s = *state;
    snprintf(what, sizeof what, "%s (the state given to overwrite)", fn);
    if (s && !(is_state(s) && ours(s, c))) return not_ours(c, what, s);
    unsigned char *data = malloc(c->block_size);   /* aligned, and the old state kept until the new one is valid */
    if (!data) return usmf_fail(c, "out of memory");
    memcpy(data, in + SER_HEADER, c->block_size);
    if (check_block(c, data, msg, sizeof msg)) {
        free(data);
        return usmf_fail(c, "%s: invalid state: %s", fn, msg);
    }
    if (s) {
        free(s->data);
        s->data = data;
    } else if (!(s = new_state(c, data))) {
        free(data);
        return usmf_fail(c, "out of memory");
    }
    *state = s;
    return 0;
}
