/* usmf_fmi2.c: the shared FMI 2.0 co-simulation layer of the native usmforce FMUs.
 *
 * One instance = one contiguous block of plain old data: a header (mode, flags, times), the
 * value array (values[vr], Integer values as exact doubles) and the model core; the FMU state
 * functions copy that block (get/set/free) and serialise it (a short header, then the bytes).
 * The model (usmf_model.h) is linked in beside this file: one shared object per model.
 *
 * Why one file of ~560 lines: it is every function of the FMI 2.0 co-simulation API (the standard
 * fixes the set), each a few lines over one instance layout; split, the layout would be shared
 * across files for no reader's gain.
 *
 * Behaviour taken from the pythonfmu runtime (usmforce.runtime.slave.TableSlave), so that both
 * flavours log the same messages, "<instance>: <text>", category logStatusError:
 * - a parameter value is checked as it is set (Var.check); an invalid one is not stored and the
 *   call returns fmi2Error ("invalid parameter: ..."); a non-finite input is refused likewise;
 * - outputs read in Initialization Mode are those the FMU will have at the start time: they
 *   come from a throwaway core built from the current parameters (a "preview"), dropped again;
 * - exitInitializationMode builds the core (table checks, model checks: "invalid parameters:
 *   ...") and publishes its outputs;
 * - doStep refuses a call before initialisation and a step size that is not > 0, and reports a
 *   failing core step ("step at t = ...: <Type>: ...").
 * Unlike pythonfmu (which turns every failure into fmi2Fatal) every such failure is fmi2Error:
 * the instance stays usable for fmi2SetFMUstate, fmi2Reset, fmi2Terminate and fmi2FreeInstance
 * (doStep is refused until a state is restored or the instance is reset).
 *
 * C99, libm only. The FMI 2.0 headers (fmi2/) are the standard's, BSD 2-clause.
 */
#include <math.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"
#include "usmf_model.h"
#include "usmf_pyfmt.h"

/* ---- the instance ----------------------------------------------------------------------------- */
typedef enum { M_INSTANTIATED = 0, M_INIT = 1, M_STEP = 2, M_TERMINATED = 3 } Mode;

typedef struct {
    int mode;        /* Mode */
    int previewed;   /* the outputs hold the preview of the current parameters (Initialization Mode) */
    int built;       /* the core was built (exitInitializationMode succeeded) */
    int failed;      /* the last doStep failed: no further step before a state restore or reset */
    double start_time;
    double time;     /* the communication point the outputs belong to */
} Head;

#define ALIGN16(n) (((n) + 15u) & ~(size_t)15u)

typedef struct {
    fmi2CallbackFunctions cb;
    char *name;
    size_t values_offset, core_offset, block_size;
    unsigned char *block;   /* Head, values, core */
} Instance;

static Head *head(Instance *c) { return (Head *)c->block; }
static double *values(Instance *c) { return (double *)(c->block + c->values_offset); }
static void *core(Instance *c) { return c->block + c->core_offset; }

/* ---- logging ------------------------------------------------------------------------------------ */
static void log_text(Instance *c, fmi2Status status, const char *category, const char *text) {
    if (!c || !c->cb.logger) return;
    /* the message is a printf format for the host: a literal '%' is written '%%' */
    char esc[2 * USMF_MSG_LEN + 256];
    size_t o = 0;
    for (const char *p = text; *p && o + 2 < sizeof esc; p++) {
        if (*p == '%') esc[o++] = '%';
        esc[o++] = *p;
    }
    esc[o] = '\0';
    c->cb.logger(c->cb.componentEnvironment, c->name, status, category, esc);
}

/* "<instance>: <text>" with status fmi2Error (what TableSlave.fail logs), returns fmi2Error */
static fmi2Status fail(Instance *c, const char *fmt, ...) {
    char text[USMF_MSG_LEN], full[USMF_MSG_LEN + 256];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(text, sizeof text, fmt, ap);
    va_end(ap);
    snprintf(full, sizeof full, "%s: %s", c->name, text);
    log_text(c, fmi2Error, "logStatusError", full);
    return fmi2Error;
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

/* ---- helpers ---------------------------------------------------------------------------------- */
static const char *MODE_NAME[] = {"Instantiated", "Initialization Mode", "Step Mode", "Terminated"};

static fmi2Status bad_state(Instance *c, const char *fn) {
    return fail(c, "%s is not allowed in state %s", fn, MODE_NAME[head(c)->mode]);
}

/* ---- the calls allowed in each state, in one place (FMI 2.0 section 4.2.4, co-simulation) -------
   Step Mode is stepComplete (and stepFailed: a failed step is refused again by fmi2DoStep itself);
   doStep never returns fmi2Pending, so there is no stepInProgress. The calls not listed (logging,
   FMU state, fmi2Reset, fmi2FreeInstance) are allowed in every state. */
enum { IN_INSTANTIATED = 1 << M_INSTANTIATED, IN_INIT = 1 << M_INIT, IN_STEP = 1 << M_STEP,
       IN_TERMINATED = 1 << M_TERMINATED };
typedef enum { F_SETUP, F_ENTER_INIT, F_EXIT_INIT, F_TERMINATE, F_GET_REAL, F_GET_INTEGER, F_SET_REAL,
               F_SET_INTEGER, F_DO_STEP, F_STATUS, F_SET_INPUT_DERIVATIVES, F_GET_OUTPUT_DERIVATIVES, N_CALLS } Call;
static const struct { const char *name; int allowed; } CALLS[N_CALLS] = {
    [F_SETUP] = {"fmi2SetupExperiment", IN_INSTANTIATED},
    [F_ENTER_INIT] = {"fmi2EnterInitializationMode", IN_INSTANTIATED},
    [F_EXIT_INIT] = {"fmi2ExitInitializationMode", IN_INIT},
    [F_TERMINATE] = {"fmi2Terminate", IN_STEP},
    [F_GET_REAL] = {"fmi2GetReal", IN_INIT | IN_STEP | IN_TERMINATED},
    [F_GET_INTEGER] = {"fmi2GetInteger", IN_INIT | IN_STEP | IN_TERMINATED},
    [F_SET_REAL] = {"fmi2SetReal", IN_INSTANTIATED | IN_INIT | IN_STEP},     /* parameters: not in Step Mode */
    [F_SET_INTEGER] = {"fmi2SetInteger", IN_INSTANTIATED | IN_INIT | IN_STEP},
    [F_DO_STEP] = {"fmi2DoStep", IN_STEP},
    [F_STATUS] = {"fmi2Get*Status", IN_STEP | IN_TERMINATED},
    [F_SET_INPUT_DERIVATIVES] = {"fmi2SetRealInputDerivatives", IN_INSTANTIATED | IN_INIT | IN_STEP},
    [F_GET_OUTPUT_DERIVATIVES] = {"fmi2GetRealOutputDerivatives", IN_STEP | IN_TERMINATED},
};

/* 1 if `call` is allowed in the instance's state; else logs why and returns 0 */
static int allowed(Instance *c, Call call) {
    if (CALLS[call].allowed & (1 << head(c)->mode)) return 1;
    bad_state(c, CALLS[call].name);
    return 0;
}

/* the outputs of `v` finite (no NaN is ever given with fmi2OK); else the message, with `when` */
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

static void start_values(Instance *c) {
    double *v = values(c);
    for (size_t i = 0; i < usmf_model.n_vars; i++) v[i] = usmf_model.vars[i].start;
}

/* publish (or step, h > 0) into a copy of the values; they are kept only if every output is finite */
static int publish_checked(Instance *c, void *core_, double t, double h, char *msg, size_t n) {
    size_t bytes = usmf_model.n_vars * sizeof(double);
    double *scratch = malloc(bytes ? bytes : 1);
    char g[USMF_NUM_LEN], when[64];
    if (!scratch) { snprintf(msg, n, "out of memory"); return 1; }
    memcpy(scratch, values(c), bytes);
    int rc = h > 0.0 ? usmf_model.step(core_, scratch, t, h, msg, n) : usmf_model.publish(core_, scratch, msg, n);
    if (h > 0.0) snprintf(when, sizeof when, "step at t = %s s", usmf_fmt_g(t, 6, g, sizeof g));
    else snprintf(when, sizeof when, "initialisation");
    if (!rc && !outputs_finite(scratch, when, msg, n)) rc = 1;
    if (!rc) memcpy(values(c), scratch, bytes);
    free(scratch);
    return rc;
}

static fmi2Status preview(Instance *c) {
    char msg[USMF_MSG_LEN];
    void *tmp = calloc(1, usmf_model.core_size ? usmf_model.core_size : 1);
    if (!tmp) return fail(c, "out of memory");
    int rc = usmf_model.init(tmp, values(c), head(c)->start_time, msg, sizeof msg);
    if (!rc) rc = publish_checked(c, tmp, head(c)->start_time, 0.0, msg, sizeof msg);
    free(tmp);
    if (rc) return fail(c, "%s", msg);
    head(c)->previewed = 1;
    return fmi2OK;
}

static int check_vrs(Instance *c, const fmi2ValueReference vr[], size_t nvr, int type, const char *fn) {
    for (size_t i = 0; i < nvr; i++) {
        if (vr[i] >= usmf_model.n_vars) {
            fail(c, "%s: no variable has value reference %u", fn, (unsigned)vr[i]);
            return 0;
        }
        if (usmf_model.vars[vr[i]].type != type) {
            fail(c, "%s: variable %s (value reference %u) is not %s", fn, usmf_model.vars[vr[i]].name,
                 (unsigned)vr[i], type == USMF_REAL ? "a Real" : "an Integer");
            return 0;
        }
    }
    return 1;
}

/* check one value as the pythonfmu setters check it (nothing is stored) */
static fmi2Status check_value(Instance *c, fmi2ValueReference vr, double value, const char *fn) {
    const usmf_Var *var = &usmf_model.vars[vr];
    Head *h = head(c);
    char msg[USMF_MSG_LEN], b[USMF_NUM_LEN];
    if (var->causality == USMF_PARAMETER) {
        if (h->mode != M_INSTANTIATED && h->mode != M_INIT)
            return fail(c, "%s: parameter %s is fixed: it can only be set before the end of initialisation",
                        fn, var->name);
        if (usmf_check_var(var, value, msg, sizeof msg)) return fail(c, "invalid parameter: %s", msg);
        return fmi2OK;
    }
    if (var->causality == USMF_INPUT) {
        if (!isfinite(value))
            return fail(c, "input %s = %s is not finite; refused (last finite value kept)", var->name,
                        usmf_repr(value, b, sizeof b));
        return fmi2OK;
    }
    return fail(c, "%s: %s is an output: it cannot be set", fn, var->name);
}

/* fmi2SetReal / fmi2SetInteger: all or nothing (every value checked, then all stored) */
static fmi2Status set_values(Instance *c, const fmi2ValueReference vr[], size_t nvr, const double *value,
                             const fmi2Integer *ivalue, const char *fn) {
    for (size_t i = 0; i < nvr; i++) {
        fmi2Status s = check_value(c, vr[i], value ? value[i] : (double)ivalue[i], fn);
        if (s != fmi2OK) return s;
    }
    for (size_t i = 0; i < nvr; i++) {
        values(c)[vr[i]] = value ? value[i] : (double)ivalue[i];
        if (usmf_model.vars[vr[i]].causality == USMF_PARAMETER)
            head(c)->previewed = 0;   /* outputs read in Initialization Mode are computed again */
    }
    return fmi2OK;
}

/* ---- FMI 2.0: common functions ---------------------------------------------------------------- */
const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component comp, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[]) {
    (void)loggingOn; (void)nCategories; (void)categories;   /* errors are always logged; there are no debug messages */
    if (!comp) return fmi2Error;
    return fmi2OK;
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation, const fmi2CallbackFunctions *functions,
                              fmi2Boolean visible, fmi2Boolean loggingOn) {
    (void)fmuResourceLocation; (void)visible; (void)loggingOn;   /* errors are always logged */
    if (!functions || !instanceName || !*instanceName) return NULL;
    Instance tmp;
    memset(&tmp, 0, sizeof tmp);
    tmp.cb = *functions;
    tmp.name = (char *)instanceName;
    if (fmuType != fmi2CoSimulation) {
        fail(&tmp, "%s is a co-simulation FMU only (fmi2Instantiate with fmi2ModelExchange)",
             usmf_model.identifier);
        return NULL;
    }
    if (!fmuGUID || strcmp(fmuGUID, usmf_model.guid) != 0) {
        fail(&tmp, "wrong GUID %s (this binary is %s of %s)", fmuGUID ? fmuGUID : "(null)",
             usmf_model.guid, usmf_model.identifier);
        return NULL;
    }
    Instance *c = calloc(1, sizeof *c);
    if (!c) return NULL;
    c->cb = *functions;
    c->name = malloc(strlen(instanceName) + 1);
    c->values_offset = ALIGN16(sizeof(Head));
    c->core_offset = ALIGN16(c->values_offset + usmf_model.n_vars * sizeof(double));
    c->block_size = ALIGN16(c->core_offset + usmf_model.core_size);
    c->block = calloc(1, c->block_size);
    if (!c->name || !c->block) {
        free(c->name); free(c->block); free(c);
        return NULL;
    }
    strcpy(c->name, instanceName);
    head(c)->mode = M_INSTANTIATED;
    start_values(c);
    return c;
}

void fmi2FreeInstance(fmi2Component comp) {
    Instance *c = comp;
    if (!c) return;
    free(c->block);
    free(c->name);
    free(c);
}

fmi2Status fmi2SetupExperiment(fmi2Component comp, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime) {
    Instance *c = comp;
    char a[USMF_NUM_LEN], b[USMF_NUM_LEN];
    if (!c) return fmi2Error;
    if (!allowed(c, F_SETUP)) return fmi2Error;
    if (!isfinite(startTime))
        return fail(c, "fmi2SetupExperiment: start time %s s is not finite", usmf_repr(startTime, a, sizeof a));
    if (stopTimeDefined && !(isfinite(stopTime) && stopTime >= startTime))
        return fail(c, "fmi2SetupExperiment: stop time %s s is not finite and >= the start time %s s",
                    usmf_repr(stopTime, a, sizeof a), usmf_repr(startTime, b, sizeof b));
    if (toleranceDefined && !(isfinite(tolerance) && tolerance > 0.0))
        return fail(c, "fmi2SetupExperiment: tolerance %s is not finite and > 0", usmf_repr(tolerance, a, sizeof a));
    head(c)->start_time = startTime;
    head(c)->time = startTime;
    head(c)->previewed = 0;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component comp) {
    Instance *c = comp;
    if (!c) return fmi2Error;
    if (!allowed(c, F_ENTER_INIT)) return fmi2Error;
    head(c)->mode = M_INIT;
    head(c)->previewed = 0;
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component comp) {
    Instance *c = comp;
    char msg[USMF_MSG_LEN];
    if (!c) return fmi2Error;
    Head *h = head(c);
    if (!allowed(c, F_EXIT_INIT)) return fmi2Error;
    memset(core(c), 0, usmf_model.core_size);
    if (usmf_model.init(core(c), values(c), h->start_time, msg, sizeof msg)) return fail(c, "%s", msg);
    if (publish_checked(c, core(c), h->start_time, 0.0, msg, sizeof msg)) return fail(c, "%s", msg);
    h->mode = M_STEP;
    h->built = 1;
    h->failed = 0;
    h->time = h->start_time;
    return fmi2OK;
}

fmi2Status fmi2Terminate(fmi2Component comp) {
    Instance *c = comp;
    if (!c) return fmi2Error;
    if (!allowed(c, F_TERMINATE)) return fmi2Error;
    head(c)->mode = M_TERMINATED;
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component comp) {
    Instance *c = comp;
    if (!c) return fmi2Error;
    memset(c->block, 0, c->block_size);
    head(c)->mode = M_INSTANTIATED;
    start_values(c);
    return fmi2OK;
}

fmi2Status fmi2GetReal(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[]) {
    Instance *c = comp;
    if (!c) return fmi2Error;
    if (nvr && (!vr || !value)) return fail(c, "fmi2GetReal: NULL argument");
    if (!allowed(c, F_GET_REAL)) return fmi2Error;
    if (!check_vrs(c, vr, nvr, USMF_REAL, "fmi2GetReal")) return fmi2Error;
    if (head(c)->mode == M_INIT && !head(c)->previewed) {
        fmi2Status s = preview(c);
        if (s != fmi2OK) return s;
    }
    const double *v = values(c);
    for (size_t i = 0; i < nvr; i++) value[i] = v[vr[i]];
    return fmi2OK;
}

fmi2Status fmi2GetInteger(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr, fmi2Integer value[]) {
    Instance *c = comp;
    if (!c) return fmi2Error;
    if (nvr && (!vr || !value)) return fail(c, "fmi2GetInteger: NULL argument");
    if (!allowed(c, F_GET_INTEGER)) return fmi2Error;
    if (!check_vrs(c, vr, nvr, USMF_INTEGER, "fmi2GetInteger")) return fmi2Error;
    if (head(c)->mode == M_INIT && !head(c)->previewed) {
        fmi2Status s = preview(c);
        if (s != fmi2OK) return s;
    }
    const double *v = values(c);
    for (size_t i = 0; i < nvr; i++) value[i] = (fmi2Integer)v[vr[i]];
    return fmi2OK;
}

fmi2Status fmi2GetBoolean(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr, fmi2Boolean value[]) {
    Instance *c = comp;
    (void)vr; (void)value;
    if (!c) return fmi2Error;
    return nvr ? fail(c, "fmi2GetBoolean: %s has no Boolean variables", usmf_model.identifier) : fmi2OK;
}

fmi2Status fmi2GetString(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr, fmi2String value[]) {
    Instance *c = comp;
    (void)vr; (void)value;
    if (!c) return fmi2Error;
    return nvr ? fail(c, "fmi2GetString: %s has no String variables", usmf_model.identifier) : fmi2OK;
}

fmi2Status fmi2SetReal(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr, const fmi2Real value[]) {
    Instance *c = comp;
    if (!c) return fmi2Error;
    if (nvr && (!vr || !value)) return fail(c, "fmi2SetReal: NULL argument");
    if (!allowed(c, F_SET_REAL)) return fmi2Error;
    if (!check_vrs(c, vr, nvr, USMF_REAL, "fmi2SetReal")) return fmi2Error;
    return set_values(c, vr, nvr, value, NULL, "fmi2SetReal");
}

fmi2Status fmi2SetInteger(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr, const fmi2Integer value[]) {
    Instance *c = comp;
    if (!c) return fmi2Error;
    if (nvr && (!vr || !value)) return fail(c, "fmi2SetInteger: NULL argument");
    if (!allowed(c, F_SET_INTEGER)) return fmi2Error;
    if (!check_vrs(c, vr, nvr, USMF_INTEGER, "fmi2SetInteger")) return fmi2Error;
    return set_values(c, vr, nvr, NULL, value, "fmi2SetInteger");
}

fmi2Status fmi2SetBoolean(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr, const fmi2Boolean value[]) {
    Instance *c = comp;
    (void)vr; (void)value;
    if (!c) return fmi2Error;
    return nvr ? fail(c, "fmi2SetBoolean: %s has no Boolean variables", usmf_model.identifier) : fmi2OK;
}

fmi2Status fmi2SetString(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr, const fmi2String value[]) {
    Instance *c = comp;
    (void)vr; (void)value;
    if (!c) return fmi2Error;
    return nvr ? fail(c, "fmi2SetString: %s has no String variables", usmf_model.identifier) : fmi2OK;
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

static int ours(const State *s, const Instance *c) {
    return strncmp(s->guid, usmf_model.guid, GUID_LEN) == 0 && s->size == c->block_size;
}

/* A block (Head, values, core) from a state, checked before anything uses it: every field of the
   head, every value as the setters check it (parameters: Var.check; inputs: finite), and the core
   through the model's check_core. Hostile or corrupted bytes give a reason, never a read outside
   the instance or a step that does not end. 0 if valid, else 1 and the reason. */
static int check_block(const Instance *c, const unsigned char *block, char *msg, size_t n) {
    Head h;
    char m[USMF_MSG_LEN - 64];   /* room for the prefixes below */
    memcpy(&h, block, sizeof h);
    if (h.mode < M_INSTANTIATED || h.mode > M_TERMINATED) {
        snprintf(msg, n, "mode %d is not one of the four states", h.mode);
        return 1;
    }
    if ((h.previewed | h.built | h.failed) & ~1) {
        snprintf(msg, n, "a flag is neither 0 nor 1 (previewed %d, built %d, failed %d)", h.previewed, h.built, h.failed);
        return 1;
    }
    if ((h.mode >= M_STEP) != h.built || (h.failed && !h.built)) {   /* built: after exitInitializationMode */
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
    }
    if (h.built && usmf_model.check_core(block + c->core_offset, v, !h.failed, m, sizeof m)) {
        snprintf(msg, n, "core: %s", m);
        return 1;
    }
    return 0;
}

static State *new_state(Instance *c, unsigned char *data) {
    State *s = calloc(1, sizeof *s);
    if (!s) return NULL;
    s->magic = STATE_MAGIC;
    strncpy(s->guid, usmf_model.guid, GUID_LEN - 1);
    strncpy(s->identifier, usmf_model.identifier, GUID_LEN - 1);
    s->size = c->block_size;
    s->data = data;
    return s;
}

static fmi2Status not_ours(Instance *c, const char *fn, const State *s) {
    if (!is_state(s)) return fail(c, "%s: not an FMU state", fn);
    return fail(c, "%s: the state is one of %.63s (GUID %.63s, %lu bytes), not of this %s (GUID %s, %lu bytes)", fn,
                s->identifier, s->guid, (unsigned long)s->size, usmf_model.identifier, usmf_model.guid,
                (unsigned long)c->block_size);
}

fmi2Status fmi2GetFMUstate(fmi2Component comp, fmi2FMUstate *FMUstate) {
    Instance *c = comp;
    if (!c) return fmi2Error;
    if (!FMUstate) return fail(c, "fmi2GetFMUstate: NULL argument");
    State *s = *FMUstate;
    if (s && !(is_state(s) && ours(s, c))) return not_ours(c, "fmi2GetFMUstate (the state given to overwrite)", s);
    if (!s) {
        unsigned char *data = malloc(c->block_size);
        s = data ? new_state(c, data) : NULL;
        if (!s) { free(data); return fail(c, "out of memory"); }
    }
    memcpy(s->data, c->block, c->block_size);
    *FMUstate = s;
    return fmi2OK;
}

fmi2Status fmi2SetFMUstate(fmi2Component comp, fmi2FMUstate FMUstate) {
    Instance *c = comp;
    State *s = FMUstate;
    char msg[USMF_MSG_LEN];
    if (!c) return fmi2Error;
    if (!(is_state(s) && ours(s, c))) return not_ours(c, "fmi2SetFMUstate", s);
    if (check_block(c, s->data, msg, sizeof msg)) return fail(c, "fmi2SetFMUstate: invalid state: %s", msg);
    memcpy(c->block, s->data, c->block_size);
    return fmi2OK;
}

fmi2Status fmi2FreeFMUstate(fmi2Component comp, fmi2FMUstate *FMUstate) {
    (void)comp;
    if (!FMUstate || !*FMUstate) return fmi2OK;
    State *s = *FMUstate;
    s->magic = 0;
    free(s->data);
    free(s);
    *FMUstate = NULL;
    return fmi2OK;
}

/* serialised: 8 bytes "USMFSTAT", 8 bytes block size (little-endian), 64 bytes the GUID (NUL
   padded), then the block (host byte order and layout: the same binary reads it back) */
#define SER_HEADER (16 + GUID_LEN)

fmi2Status fmi2SerializedFMUstateSize(fmi2Component comp, fmi2FMUstate FMUstate, size_t *size) {
    Instance *c = comp;
    State *s = FMUstate;
    if (!c) return fmi2Error;
    if (!size) return fail(c, "fmi2SerializedFMUstateSize: NULL argument");
    if (!(is_state(s) && ours(s, c))) return not_ours(c, "fmi2SerializedFMUstateSize", s);
    *size = SER_HEADER + s->size;
    return fmi2OK;
}

fmi2Status fmi2SerializeFMUstate(fmi2Component comp, fmi2FMUstate FMUstate, fmi2Byte serializedState[], size_t size) {
    Instance *c = comp;
    State *s = FMUstate;
    if (!c) return fmi2Error;
    if (!serializedState) return fail(c, "fmi2SerializeFMUstate: NULL argument");
    if (!(is_state(s) && ours(s, c))) return not_ours(c, "fmi2SerializeFMUstate", s);
    if (size < SER_HEADER + s->size) return fail(c, "fmi2SerializeFMUstate: buffer of %lu bytes is too small",
                                                (unsigned long)size);
    unsigned char *o = (unsigned char *)serializedState;
    memset(o, 0, SER_HEADER);
    memcpy(o, "USMFSTAT", 8);
    uint64_t n = s->size;
    for (int b = 0; b < 8; b++) o[8 + b] = (unsigned char)(n >> (8 * b));
    strncpy((char *)o + 16, usmf_model.guid, GUID_LEN - 1);
    memcpy(o + SER_HEADER, s->data, s->size);
    return fmi2OK;
}

/* The bytes are user input (a file): the header must be exactly this model's (GUID, its padding,
   the size), the block passes check_block; else fmi2Error and nothing changes (neither the
   instance nor a state given to overwrite). */
fmi2Status fmi2DeSerializeFMUstate(fmi2Component comp, const fmi2Byte serializedState[], size_t size,
                                   fmi2FMUstate *FMUstate) {
    Instance *c = comp;
    char msg[USMF_MSG_LEN];
    if (!c) return fmi2Error;
    const unsigned char *in = (const unsigned char *)serializedState;
    if (!in || !FMUstate || size < SER_HEADER || memcmp(in, "USMFSTAT", 8) != 0)
        return fail(c, "fmi2DeSerializeFMUstate: not a serialised state of a usmforce FMU");
    uint64_t n = 0;
    for (int b = 7; b >= 0; b--) n = (n << 8) | in[8 + b];
    char guid[GUID_LEN], expect[GUID_LEN] = {0};
    memcpy(guid, in + 16, GUID_LEN - 1);
    guid[GUID_LEN - 1] = '\0';
    strncpy(expect, usmf_model.guid, GUID_LEN - 1);
    if (memcmp(in + 16, expect, GUID_LEN) != 0 || n != c->block_size || size != SER_HEADER + n)
        return fail(c, "fmi2DeSerializeFMUstate: the state is not one of this %s (GUID %s, %lu bytes in %lu)",
                    usmf_model.identifier, guid, (unsigned long)n, (unsigned long)size);
    State *s = *FMUstate;
    if (s && !(is_state(s) && ours(s, c)))
        return not_ours(c, "fmi2DeSerializeFMUstate (the state given to overwrite)", s);
    unsigned char *data = malloc(c->block_size);   /* aligned, and the old state kept until the new one is valid */
    if (!data) return fail(c, "out of memory");
    memcpy(data, in + SER_HEADER, c->block_size);
    if (check_block(c, data, msg, sizeof msg)) {
        free(data);
        return fail(c, "fmi2DeSerializeFMUstate: invalid state: %s", msg);
    }
    if (s) {
        free(s->data);
        s->data = data;
    } else if (!(s = new_state(c, data))) {
        free(data);
        return fail(c, "out of memory");
    }
    *FMUstate = s;
    return fmi2OK;
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component comp, const fmi2ValueReference vUnknown_ref[], size_t nUnknown,
                                        const fmi2ValueReference vKnown_ref[], size_t nKnown,
                                        const fmi2Real dvKnown[], fmi2Real dvUnknown[]) {
    (void)vUnknown_ref; (void)nUnknown; (void)vKnown_ref; (void)nKnown; (void)dvKnown; (void)dvUnknown;
    if (!comp) return fmi2Error;
    return fail(comp, "fmi2GetDirectionalDerivative is not provided (providesDirectionalDerivative=\"false\")");
}

/* ---- FMI 2.0: co-simulation -------------------------------------------------------------------- */
/* Communication point continuity: a step must start where the last one ended, within
   STEP_TOLERANCE relative to the larger of that time and the step (the rounding of a master that
   computes t_k = t0 + k h instead of summing); going back, jumping ahead, NaN or inf are refused
   (an FMU state restores an earlier point). */
#define STEP_TOLERANCE 1e-9

fmi2Status fmi2SetRealInputDerivatives(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr,
                                       const fmi2Integer order[], const fmi2Real value[]) {
    (void)vr; (void)order; (void)value;
    if (!comp) return fmi2Error;
    if (!allowed(comp, F_SET_INPUT_DERIVATIVES)) return fmi2Error;
    return nvr ? fail(comp, "fmi2SetRealInputDerivatives: the inputs are held constant over a step "
                            "(canInterpolateInputs=\"false\")") : fmi2OK;
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr,
                                        const fmi2Integer order[], fmi2Real value[]) {
    (void)vr; (void)order; (void)value;
    if (!comp) return fmi2Error;
    if (!allowed(comp, F_GET_OUTPUT_DERIVATIVES)) return fmi2Error;
    return nvr ? fail(comp, "fmi2GetRealOutputDerivatives is not provided (maxOutputDerivativeOrder=0)") : fmi2OK;
}

fmi2Status fmi2DoStep(fmi2Component comp, fmi2Real currentCommunicationPoint, fmi2Real communicationStepSize,
                      fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
    Instance *c = comp;
    char msg[USMF_MSG_LEN], b[USMF_NUM_LEN], g[USMF_NUM_LEN];
    (void)noSetFMUStatePriorToCurrentPoint;
    if (!c) return fmi2Error;
    Head *h = head(c);
    if (h->mode == M_INSTANTIATED || h->mode == M_INIT) return fail(c, "doStep called before initialisation");
    if (!allowed(c, F_DO_STEP)) return fmi2Error;
    if (!(communicationStepSize > 0.0))
        return fail(c, "communication step size %s s must be > 0", usmf_repr(communicationStepSize, b, sizeof b));
    if (h->failed)
        return fail(c, "doStep after a failed step: restore an FMU state (fmi2SetFMUstate) or reset the instance");
    if (!(fabs(currentCommunicationPoint - h->time) <= STEP_TOLERANCE * fmax(fabs(h->time), communicationStepSize)))
        return fail(c, "doStep at t = %s s: the last communication point is %s s (a step starts where the last "
                    "one ended)", usmf_repr(currentCommunicationPoint, b, sizeof b), usmf_repr(h->time, g, sizeof g));
    if (publish_checked(c, core(c), currentCommunicationPoint, communicationStepSize, msg, sizeof msg)) {
        h->failed = 1;
        return fail(c, "%s", msg);
    }
    h->time = currentCommunicationPoint + communicationStepSize;
    return fmi2OK;
}

fmi2Status fmi2CancelStep(fmi2Component comp) {
    if (!comp) return fmi2Error;
    return fail(comp, "fmi2CancelStep: doStep never returns fmi2Pending");
}

fmi2Status fmi2GetStatus(fmi2Component comp, const fmi2StatusKind s, fmi2Status *value) {
    (void)s; (void)value;
    if (!comp) return fmi2Error;
    return fail(comp, "fmi2GetStatus: doStep never returns fmi2Pending");
}

fmi2Status fmi2GetRealStatus(fmi2Component comp, const fmi2StatusKind s, fmi2Real *value) {
    Instance *c = comp;
    if (!c) return fmi2Error;
    if (!allowed(c, F_STATUS)) return fmi2Error;
    if (s == fmi2LastSuccessfulTime && value) {
        *value = head(c)->time;
        return fmi2OK;
    }
    return fail(c, "fmi2GetRealStatus: only fmi2LastSuccessfulTime is provided");
}

fmi2Status fmi2GetIntegerStatus(fmi2Component comp, const fmi2StatusKind s, fmi2Integer *value) {
    (void)s; (void)value;
    if (!comp) return fmi2Error;
    return fail(comp, "fmi2GetIntegerStatus: no integer status is provided");
}

fmi2Status fmi2GetBooleanStatus(fmi2Component comp, const fmi2StatusKind s, fmi2Boolean *value) {
    Instance *c = comp;
    if (!c) return fmi2Error;
    if (!allowed(c, F_STATUS)) return fmi2Error;
    if (s == fmi2Terminated && value) {
        *value = fmi2False;
        return fmi2OK;
    }
    return fail(c, "fmi2GetBooleanStatus: only fmi2Terminated is provided");
}

fmi2Status fmi2GetStringStatus(fmi2Component comp, const fmi2StatusKind s, fmi2String *value) {
    (void)s; (void)value;
    if (!comp) return fmi2Error;
    return fail(comp, "fmi2GetStringStatus: no string status is provided");
}
