/* usmf_fmi2.c: the FMI 2.0 co-simulation layer of the native usmforce FMUs.
 *
 * Every function of the FMI 2.0 co-simulation API (the standard fixes the set), each a few lines
 * over the version-neutral core (usmf_core.h: the instance block, the checks, the FMU state, the
 * messages); what is FMI 2.0's own is here: the callbacks and the logger (a printf format), the
 * calls allowed in each state (FMI 2.0 section 4.2.4), fmi2SetupExperiment, the status functions.
 * The model (usmf_model.h) is linked in beside this file: one shared object per model. The FMI 3.0
 * layer usmf_fmi3.c is the same over the same core.
 *
 * C99, libm only. The FMI 2.0 headers (fmi2/) are the standard's, BSD 2-clause.
 */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"
#include "usmf_core.h"

typedef struct {
    usmf_Instance base;   /* first: an Instance * is a usmf_Instance * */
    fmi2CallbackFunctions cb;
} Instance;

static const usmf_Api API = {{"a Real", "an Integer"}, "fmi2SetFMUstate", 0};

static fmi2Status st(int failed) { return failed ? fmi2Error : fmi2OK; }

/* ---- logging ------------------------------------------------------------------------------------ */
static void log_error(usmf_Instance *base, const char *text) {
    Instance *c = (Instance *)base;
    if (!c->cb.logger) return;
    /* the message is a printf format for the host: a literal '%' is written '%%' */
    char esc[2 * USMF_MSG_LEN + 256];
    size_t o = 0;
    for (const char *p = text; *p && o + 2 < sizeof esc; p++) {
        if (*p == '%') esc[o++] = '%';
        esc[o++] = *p;
    }
    esc[o] = '\0';
    c->cb.logger(c->cb.componentEnvironment, c->base.name, fmi2Error, "logStatusError", esc);
}

static fmi2Status fail(void *comp, const char *text) {
    usmf_fail(comp, "%s", text);
    return fmi2Error;
}

/* ---- the calls allowed in each state, in one place (FMI 2.0 section 4.2.4, co-simulation) -------
   Step Mode is stepComplete (and stepFailed: a failed step is refused again by fmi2DoStep itself);
   doStep never returns fmi2Pending, so there is no stepInProgress. The calls not listed (logging,
   FMU state, fmi2Reset, fmi2FreeInstance) are allowed in every state. */
typedef enum { F_SETUP, F_ENTER_INIT, F_EXIT_INIT, F_TERMINATE, F_GET_REAL, F_GET_INTEGER, F_SET_REAL,
               F_SET_INTEGER, F_DO_STEP, F_STATUS, F_SET_INPUT_DERIVATIVES, F_GET_OUTPUT_DERIVATIVES, N_CALLS } Call;
static const struct { const char *name; int allowed; } CALLS[N_CALLS] = {
    [F_SETUP] = {"fmi2SetupExperiment", USMF_IN_INSTANTIATED},
    [F_ENTER_INIT] = {"fmi2EnterInitializationMode", USMF_IN_INSTANTIATED},
    [F_EXIT_INIT] = {"fmi2ExitInitializationMode", USMF_IN_INIT},
    [F_TERMINATE] = {"fmi2Terminate", USMF_IN_STEP},
    [F_GET_REAL] = {"fmi2GetReal", USMF_IN_INIT | USMF_IN_STEP | USMF_IN_TERMINATED},
    [F_GET_INTEGER] = {"fmi2GetInteger", USMF_IN_INIT | USMF_IN_STEP | USMF_IN_TERMINATED},
    [F_SET_REAL] = {"fmi2SetReal", USMF_IN_INSTANTIATED | USMF_IN_INIT | USMF_IN_STEP},   /* parameters: not in Step Mode */
    [F_SET_INTEGER] = {"fmi2SetInteger", USMF_IN_INSTANTIATED | USMF_IN_INIT | USMF_IN_STEP},
    [F_DO_STEP] = {"fmi2DoStep", USMF_IN_STEP},
    [F_STATUS] = {"fmi2Get*Status", USMF_IN_STEP | USMF_IN_TERMINATED},
    [F_SET_INPUT_DERIVATIVES] = {"fmi2SetRealInputDerivatives", USMF_IN_INSTANTIATED | USMF_IN_INIT | USMF_IN_STEP},
    [F_GET_OUTPUT_DERIVATIVES] = {"fmi2GetRealOutputDerivatives", USMF_IN_STEP | USMF_IN_TERMINATED},
};

static int allowed(Instance *c, Call call) { return usmf_allowed(&c->base, CALLS[call].allowed, CALLS[call].name); }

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
    (void)fmuResourceLocation; (void)visible;
    if (!functions || !instanceName || !*instanceName) return NULL;
    Instance tmp;
    memset(&tmp, 0, sizeof tmp);
    tmp.base.api = &API;
    tmp.base.log_error = log_error;
    tmp.base.name = (char *)instanceName;
    tmp.cb = *functions;
    if (fmuType != fmi2CoSimulation) {
        usmf_fail(&tmp.base, "%s is a co-simulation FMU only (fmi2Instantiate with fmi2ModelExchange)",
                  usmf_model.identifier);
        return NULL;
    }
    if (!fmuGUID || strcmp(fmuGUID, usmf_model.guid) != 0) {
        usmf_fail(&tmp.base, "wrong GUID %s (this binary is %s of %s)", fmuGUID ? fmuGUID : "(null)",
                  usmf_model.guid, usmf_model.identifier);
        return NULL;
    }
    Instance *c = calloc(1, sizeof *c);
    if (!c) return NULL;
    *c = tmp;
    (void)loggingOn;
    if (usmf_new_block(&c->base, instanceName)) {
        free(c);
        return NULL;
    }
    return c;
}

void fmi2FreeInstance(fmi2Component comp) {
    Instance *c = comp;
    if (!c) return;
    usmf_free_block(&c->base);
    free(c);
}

fmi2Status fmi2SetupExperiment(fmi2Component comp, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime) {
    Instance *c = comp;
    if (!c) return fmi2Error;
    if (!allowed(c, F_SETUP)) return fmi2Error;
    return st(usmf_setup(&c->base, "fmi2SetupExperiment", toleranceDefined, tolerance, startTime, stopTimeDefined,
                         stopTime));
}

fmi2Status fmi2EnterInitializationMode(fmi2Component comp) {
    Instance *c = comp;
    if (!c) return fmi2Error;
    if (!allowed(c, F_ENTER_INIT)) return fmi2Error;
    usmf_enter_init(&c->base);
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component comp) {
    Instance *c = comp;
    if (!c) return fmi2Error;
    if (!allowed(c, F_EXIT_INIT)) return fmi2Error;
    return st(usmf_exit_init(&c->base));
}

fmi2Status fmi2Terminate(fmi2Component comp) {
    Instance *c = comp;
    if (!c) return fmi2Error;
    if (!allowed(c, F_TERMINATE)) return fmi2Error;
    usmf_terminate(&c->base);
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component comp) {
    Instance *c = comp;
    if (!c) return fmi2Error;
    usmf_reset(&c->base);
    return fmi2OK;
}

fmi2Status fmi2GetReal(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[]) {
    Instance *c = comp;
    if (!c) return fmi2Error;
    if (nvr && (!vr || !value)) return fail(c, "fmi2GetReal: NULL argument");
    if (!allowed(c, F_GET_REAL)) return fmi2Error;
    const double *v = usmf_read(&c->base, "fmi2GetReal", vr, nvr, USMF_REAL);
    if (!v) return fmi2Error;
    for (size_t i = 0; i < nvr; i++) value[i] = v[vr[i]];
    return fmi2OK;
}

fmi2Status fmi2GetInteger(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr, fmi2Integer value[]) {
    Instance *c = comp;
    if (!c) return fmi2Error;
    if (nvr && (!vr || !value)) return fail(c, "fmi2GetInteger: NULL argument");
    if (!allowed(c, F_GET_INTEGER)) return fmi2Error;
    const double *v = usmf_read(&c->base, "fmi2GetInteger", vr, nvr, USMF_INTEGER);
    if (!v) return fmi2Error;
    for (size_t i = 0; i < nvr; i++) value[i] = (fmi2Integer)v[vr[i]];
    return fmi2OK;
}

fmi2Status fmi2GetBoolean(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr, fmi2Boolean value[]) {
    (void)vr; (void)value;
    if (!comp) return fmi2Error;
    return nvr ? st(usmf_fail(comp, "fmi2GetBoolean: %s has no Boolean variables", usmf_model.identifier)) : fmi2OK;
}

fmi2Status fmi2GetString(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr, fmi2String value[]) {
    (void)vr; (void)value;
    if (!comp) return fmi2Error;
    return nvr ? st(usmf_fail(comp, "fmi2GetString: %s has no String variables", usmf_model.identifier)) : fmi2OK;
}

fmi2Status fmi2SetReal(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr, const fmi2Real value[]) {
    Instance *c = comp;
    if (!c) return fmi2Error;
    if (nvr && (!vr || !value)) return fail(c, "fmi2SetReal: NULL argument");
    if (!allowed(c, F_SET_REAL)) return fmi2Error;
    return st(usmf_set(&c->base, "fmi2SetReal", vr, nvr, USMF_REAL, value, NULL));
}

fmi2Status fmi2SetInteger(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr, const fmi2Integer value[]) {
    Instance *c = comp;
    if (!c) return fmi2Error;
    if (nvr && (!vr || !value)) return fail(c, "fmi2SetInteger: NULL argument");
    if (!allowed(c, F_SET_INTEGER)) return fmi2Error;
    return st(usmf_set(&c->base, "fmi2SetInteger", vr, nvr, USMF_INTEGER, NULL, value));
}

fmi2Status fmi2SetBoolean(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr, const fmi2Boolean value[]) {
    (void)vr; (void)value;
    if (!comp) return fmi2Error;
    return nvr ? st(usmf_fail(comp, "fmi2SetBoolean: %s has no Boolean variables", usmf_model.identifier)) : fmi2OK;
}

fmi2Status fmi2SetString(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr, const fmi2String value[]) {
    (void)vr; (void)value;
    if (!comp) return fmi2Error;
    return nvr ? st(usmf_fail(comp, "fmi2SetString: %s has no String variables", usmf_model.identifier)) : fmi2OK;
}

/* ---- FMU state (usmf_core.c) --------------------------------------------------------------------- */
fmi2Status fmi2GetFMUstate(fmi2Component comp, fmi2FMUstate *FMUstate) {
    if (!comp) return fmi2Error;
    return st(usmf_get_state(comp, "fmi2GetFMUstate", FMUstate));
}

fmi2Status fmi2SetFMUstate(fmi2Component comp, fmi2FMUstate FMUstate) {
    if (!comp) return fmi2Error;
    return st(usmf_set_state(comp, "fmi2SetFMUstate", FMUstate));
}

fmi2Status fmi2FreeFMUstate(fmi2Component comp, fmi2FMUstate *FMUstate) {
    (void)comp;
    usmf_free_state(FMUstate);
    return fmi2OK;
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component comp, fmi2FMUstate FMUstate, size_t *size) {
    if (!comp) return fmi2Error;
    return st(usmf_serialized_size(comp, "fmi2SerializedFMUstateSize", FMUstate, size));
}

fmi2Status fmi2SerializeFMUstate(fmi2Component comp, fmi2FMUstate FMUstate, fmi2Byte serializedState[], size_t size) {
    if (!comp) return fmi2Error;
    return st(usmf_serialize(comp, "fmi2SerializeFMUstate", FMUstate, (unsigned char *)serializedState, size));
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component comp, const fmi2Byte serializedState[], size_t size,
                                   fmi2FMUstate *FMUstate) {
    if (!comp) return fmi2Error;
    return st(usmf_deserialize(comp, "fmi2DeSerializeFMUstate", (const unsigned char *)serializedState, size,
                               FMUstate));
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component comp, const fmi2ValueReference vUnknown_ref[], size_t nUnknown,
                                        const fmi2ValueReference vKnown_ref[], size_t nKnown,
                                        const fmi2Real dvKnown[], fmi2Real dvUnknown[]) {
    (void)vUnknown_ref; (void)nUnknown; (void)vKnown_ref; (void)nKnown; (void)dvKnown; (void)dvUnknown;
    if (!comp) return fmi2Error;
    return fail(comp, "fmi2GetDirectionalDerivative is not provided (providesDirectionalDerivative=\"false\")");
}

/* ---- FMI 2.0: co-simulation -------------------------------------------------------------------- */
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
    (void)noSetFMUStatePriorToCurrentPoint;
    if (!c) return fmi2Error;
    int mode = usmf_head(&c->base)->mode;
    if (mode == USMF_INSTANTIATED || mode == USMF_INIT) return fail(c, "doStep called before initialisation");
    if (!allowed(c, F_DO_STEP)) return fmi2Error;
    return st(usmf_do_step(&c->base, currentCommunicationPoint, communicationStepSize));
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
        *value = usmf_head(&c->base)->time;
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
