/*
 * FaultController: a minimal native FMI 2.0 co-simulation FMU with usmforce's controller interface,
 * written in C (no pythonfmu), that injects an fmi2Error or a NaN at a chosen time. Used by
 * tests/faults/test_native_fault_fmu.py; pythonfmu cannot return fmi2Error (every Python exception
 * becomes fmi2Fatal, do_step False becomes fmi2Discard).
 *
 * Variables (value references; the test writes the matching modelDescription.xml):
 *   0 x      [m]  Real input         stage position (unused by the law)
 *   1 f      [N]  Real input         measured contact force
 *   2 f_ref  [N]  Real input         force reference
 *   3 u      [V]  Real output        command, direct feedthrough of f and f_ref
 *   4 t_fail [s]  Real parameter     time of the fault, default FAULT_T_FAIL (0.5 s)
 *   5 mode   [-]  Integer parameter  what happens in the step starting at t >= t_fail
 *                                    (default FAULT_MODE = 1):
 *                 0 nothing (healthy), 1 fmi2DoStep returns fmi2Error,
 *                 2 fmi2GetReal returns fmi2Error after that step, 3 u = NaN
 * Before the fault: PI force law e = f_ref - f, I += e h, u = 20 e + 2000 I, clipped to +/-10 V,
 * with I held within +/-10 V / 2000 V/(N s) (anti-windup). The gains are test values chosen so
 * that the loop tracks the paper's S-curve; they come from no source.
 *
 * Protocol (FMI 2.0, section 2.1.3): after a function returned fmi2Error only fmi2FreeInstance,
 * fmi2Reset and (debug) getters are allowed; fmi2Terminate then logs an error and returns
 * fmi2Error. Every fault is logged through the logger callback (category "logStatusError").
 *
 * Lifecycle log: if the environment variable FAULT_FMU_LOG names a file when fmi2Instantiate is
 * called, one line per call is appended to it: "instantiate NAME", "terminate NAME STATE",
 * "reset NAME", "free NAME" (the test counts instantiate == free).
 *
 * The FMI 2.0 types are declared here (values of fmi2TypesPlatform.h / fmi2FunctionTypes.h of the
 * standard); no header is downloaded. Build: gcc -shared -fPIC -o FaultController.so fault_controller.c
 * Compile-time options: -DFAULT_GUID="{...}" -DFAULT_T_FAIL=0.5 -DFAULT_MODE=1
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#ifndef FAULT_GUID
#define FAULT_GUID "{8c4e810f-3df3-4a00-8276-176fa3c9f000}"
#endif
#ifndef FAULT_T_FAIL
#define FAULT_T_FAIL 0.5
#endif
#ifndef FAULT_MODE
#define FAULT_MODE 1
#endif

#define EXPORT __attribute__((visibility("default")))

/* ---- FMI 2.0 types ---------------------------------------------------------------------------- */
typedef void *fmi2Component;
typedef void *fmi2ComponentEnvironment;
typedef void *fmi2FMUstate;
typedef unsigned int fmi2ValueReference;
typedef double fmi2Real;
typedef int fmi2Integer;
typedef int fmi2Boolean;
typedef char fmi2Char;
typedef const fmi2Char *fmi2String;
typedef char fmi2Byte;
#define fmi2True 1
#define fmi2False 0

typedef enum { fmi2OK, fmi2Warning, fmi2Discard, fmi2Error, fmi2Fatal, fmi2Pending } fmi2Status;
typedef enum { fmi2ModelExchange, fmi2CoSimulation } fmi2Type;
typedef enum { fmi2DoStepStatus, fmi2PendingStatus, fmi2LastSuccessfulTime, fmi2Terminated } fmi2StatusKind;

typedef void (*fmi2CallbackLogger)(fmi2ComponentEnvironment, fmi2String, fmi2Status, fmi2String, fmi2String, ...);
typedef void *(*fmi2CallbackAllocateMemory)(size_t, size_t);
typedef void (*fmi2CallbackFreeMemory)(void *);
typedef void (*fmi2StepFinished)(fmi2ComponentEnvironment, fmi2Status);
typedef struct {
    const fmi2CallbackLogger logger;
    const fmi2CallbackAllocateMemory allocateMemory;
    const fmi2CallbackFreeMemory freeMemory;
    const fmi2StepFinished stepFinished;
    const fmi2ComponentEnvironment componentEnvironment;
} fmi2CallbackFunctions;

/* ---- instance ------------------------------------------------------------------------------------ */
enum { VR_X, VR_F, VR_FREF, VR_U, VR_TFAIL, VR_MODE };
typedef enum { S_INSTANTIATED, S_INIT, S_STEP_COMPLETE, S_TERMINATED, S_ERROR } State;
static const char *STATE_NAME[] = {"instantiated", "initialization", "stepComplete", "terminated", "error"};

#define U_MAX 10.0       /* V, command range of the plant's driver */
#define KP 20.0          /* V/N, test value */
#define KI 2000.0        /* V/(N s), test value */

typedef struct {
    fmi2CallbackLogger logger;
    fmi2CallbackFreeMemory freeMemory;
    fmi2ComponentEnvironment env;
    char name[256];
    char log_path[1024];
    int logging_on;
    State state;
    double x, f, f_ref, u, t_fail, integral, time;
    int mode;
    int get_fails;       /* mode 2: the fault happened, fmi2GetReal refuses */
    double t_fault;
} Instance;

static void say(Instance *c, fmi2Status status, const char *category, const char *text) {
    /* the message is passed pre-formatted: escape '%' so that no logger treats it as a format */
    char safe[1024];
    size_t j = 0;
    for (size_t i = 0; text[i] && j + 2 < sizeof safe; i++) {
        if (text[i] == '%') safe[j++] = '%';
        safe[j++] = text[i];
    }
    safe[j] = '\0';
    if (c && c->logger && (c->logging_on || status >= fmi2Error))
        c->logger(c->env, c->name, status, category, safe);
}

static fmi2Status fail(Instance *c, const char *text) {
    c->state = S_ERROR;
    say(c, fmi2Error, "logStatusError", text);
    return fmi2Error;
}

static void lifecycle(Instance *c, const char *what) {
    if (!c->log_path[0]) return;
    FILE *fp = fopen(c->log_path, "a");
    if (!fp) return;
    if (strcmp(what, "terminate") == 0)
        fprintf(fp, "%s %s %s\n", what, c->name, STATE_NAME[c->state]);
    else
        fprintf(fp, "%s %s\n", what, c->name);
    fclose(fp);
}

static void defaults(Instance *c) {
    c->state = S_INSTANTIATED;
    c->x = c->f = c->f_ref = c->u = c->integral = c->time = 0.0;
    c->t_fail = FAULT_T_FAIL;
    c->mode = FAULT_MODE;
    c->get_fails = 0;
    c->t_fault = 0.0;
}

/* ---- creation and destruction ------------------------------------------------------------------- */
EXPORT const char *fmi2GetTypesPlatform(void) { return "default"; }
EXPORT const char *fmi2GetVersion(void) { return "2.0"; }

EXPORT fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                                     fmi2String fmuResourceLocation, const fmi2CallbackFunctions *functions,
                                     fmi2Boolean visible, fmi2Boolean loggingOn) {
    (void)fmuResourceLocation;
    (void)visible;
    if (!functions || !functions->allocateMemory || !functions->freeMemory) return NULL;
    Instance *c = (Instance *)functions->allocateMemory(1, sizeof(Instance));
    if (!c) return NULL;
    c->logger = functions->logger;
    c->freeMemory = functions->freeMemory;
    c->env = functions->componentEnvironment;
    c->logging_on = loggingOn;
    snprintf(c->name, sizeof c->name, "%s", instanceName ? instanceName : "?");
    const char *log = getenv("FAULT_FMU_LOG");
    snprintf(c->log_path, sizeof c->log_path, "%s", log ? log : "");
    defaults(c);
    char msg[512];
    if (fmuType != fmi2CoSimulation) {
        say(c, fmi2Error, "logStatusError", "FaultController is a co-simulation FMU only");
        c->freeMemory(c);
        return NULL;
    }
    if (!fmuGUID || strcmp(fmuGUID, FAULT_GUID) != 0) {
        snprintf(msg, sizeof msg, "GUID %s does not match the binary's %s", fmuGUID ? fmuGUID : "(null)", FAULT_GUID);
        say(c, fmi2Error, "logStatusError", msg);
        c->freeMemory(c);
        return NULL;
    }
    lifecycle(c, "instantiate");
    return c;
}

EXPORT void fmi2FreeInstance(fmi2Component comp) {
    Instance *c = (Instance *)comp;
    if (!c) return;
    lifecycle(c, "free");
    c->freeMemory(c);
}

EXPORT fmi2Status fmi2SetDebugLogging(fmi2Component comp, fmi2Boolean loggingOn, size_t n, const fmi2String categories[]) {
    (void)n;
    (void)categories;
    ((Instance *)comp)->logging_on = loggingOn;
    return fmi2OK;
}

/* ---- initialisation, termination, reset ----------------------------------------------------------- */
EXPORT fmi2Status fmi2SetupExperiment(fmi2Component comp, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                                      fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime) {
    Instance *c = (Instance *)comp;
    (void)toleranceDefined; (void)tolerance; (void)stopTimeDefined; (void)stopTime;
    if (c->state != S_INSTANTIATED) return fail(c, "fmi2SetupExperiment is only allowed after fmi2Instantiate");
    c->time = startTime;
    return fmi2OK;
}

EXPORT fmi2Status fmi2EnterInitializationMode(fmi2Component comp) {
    Instance *c = (Instance *)comp;
    if (c->state != S_INSTANTIATED) return fail(c, "fmi2EnterInitializationMode is only allowed after fmi2Instantiate");
    c->state = S_INIT;
    return fmi2OK;
}

EXPORT fmi2Status fmi2ExitInitializationMode(fmi2Component comp) {
    Instance *c = (Instance *)comp;
    if (c->state != S_INIT) return fail(c, "fmi2ExitInitializationMode outside initialization mode");
    c->state = S_STEP_COMPLETE;
    return fmi2OK;
}

EXPORT fmi2Status fmi2Terminate(fmi2Component comp) {
    Instance *c = (Instance *)comp;
    lifecycle(c, "terminate");
    if (c->state == S_ERROR) {
        say(c, fmi2Error, "logStatusError",
            "fmi2Terminate called after fmi2Error: FMI 2.0 (2.1.3) allows only fmi2FreeInstance or fmi2Reset");
        return fmi2Error;
    }
    if (c->state != S_STEP_COMPLETE) return fail(c, "fmi2Terminate is only allowed after initialization");
    c->state = S_TERMINATED;
    return fmi2OK;
}

EXPORT fmi2Status fmi2Reset(fmi2Component comp) {
    Instance *c = (Instance *)comp;
    lifecycle(c, "reset");
    defaults(c);
    return fmi2OK;
}

/* ---- getting and setting values ---------------------------------------------------------------------- */
EXPORT fmi2Status fmi2GetReal(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[]) {
    Instance *c = (Instance *)comp;
    char msg[512];
    if (c->get_fails) {
        snprintf(msg, sizeof msg, "injected fault (mode 2): fmi2GetReal refuses to return u after the step from "
                 "t = %.6g s (t_fail = %.6g s)", c->t_fault, c->t_fail);
        return fail(c, msg);
    }
    for (size_t i = 0; i < nvr; i++) {
        switch (vr[i]) {
        case VR_X: value[i] = c->x; break;
        case VR_F: value[i] = c->f; break;
        case VR_FREF: value[i] = c->f_ref; break;
        case VR_U: value[i] = c->u; break;
        case VR_TFAIL: value[i] = c->t_fail; break;
        default:
            snprintf(msg, sizeof msg, "fmi2GetReal: no Real variable with value reference %u", vr[i]);
            return fail(c, msg);
        }
    }
    return fmi2OK;
}

EXPORT fmi2Status fmi2SetReal(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr, const fmi2Real value[]) {
    Instance *c = (Instance *)comp;
    char msg[512];
    if (c->state == S_ERROR || c->state == S_TERMINATED) return fail(c, "fmi2SetReal after an error or fmi2Terminate");
    for (size_t i = 0; i < nvr; i++) {
        double v = value[i];
        if (!isfinite(v)) {
            snprintf(msg, sizeof msg, "fmi2SetReal: non-finite value %g for value reference %u refused", v, vr[i]);
            return fail(c, msg);
        }
        switch (vr[i]) {
        case VR_X: c->x = v; break;
        case VR_F: c->f = v; break;
        case VR_FREF: c->f_ref = v; break;
        case VR_TFAIL:
            if (c->state != S_INSTANTIATED && c->state != S_INIT)
                return fail(c, "t_fail is a fixed parameter: it can only be set before initialization ends");
            c->t_fail = v;
            break;
        default:
            snprintf(msg, sizeof msg, "fmi2SetReal: value reference %u is not a settable Real", vr[i]);
            return fail(c, msg);
        }
    }
    return fmi2OK;
}

EXPORT fmi2Status fmi2GetInteger(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr, fmi2Integer value[]) {
    Instance *c = (Instance *)comp;
    for (size_t i = 0; i < nvr; i++) {
        if (vr[i] != VR_MODE) return fail(c, "fmi2GetInteger: the only Integer is mode (value reference 5)");
        value[i] = c->mode;
    }
    return fmi2OK;
}

EXPORT fmi2Status fmi2SetInteger(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr, const fmi2Integer value[]) {
    Instance *c = (Instance *)comp;
    char msg[512];
    for (size_t i = 0; i < nvr; i++) {
        if (vr[i] != VR_MODE) return fail(c, "fmi2SetInteger: the only Integer is mode (value reference 5)");
        if (c->state != S_INSTANTIATED && c->state != S_INIT)
            return fail(c, "mode is a fixed parameter: it can only be set before initialization ends");
        if (value[i] < 0 || value[i] > 3) {
            snprintf(msg, sizeof msg, "mode = %d: allowed 0 (no fault), 1 (fmi2DoStep error), "
                     "2 (fmi2GetReal error), 3 (NaN output)", value[i]);
            return fail(c, msg);
        }
        c->mode = value[i];
    }
    return fmi2OK;
}

EXPORT fmi2Status fmi2GetBoolean(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr, fmi2Boolean value[]) {
    (void)vr; (void)value;
    return nvr ? fail((Instance *)comp, "fmi2GetBoolean: FaultController has no Boolean variables") : fmi2OK;
}

EXPORT fmi2Status fmi2SetBoolean(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr, const fmi2Boolean value[]) {
    (void)vr; (void)value;
    return nvr ? fail((Instance *)comp, "fmi2SetBoolean: FaultController has no Boolean variables") : fmi2OK;
}

EXPORT fmi2Status fmi2GetString(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr, fmi2String value[]) {
    (void)vr; (void)value;
    return nvr ? fail((Instance *)comp, "fmi2GetString: FaultController has no String variables") : fmi2OK;
}

EXPORT fmi2Status fmi2SetString(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr, const fmi2String value[]) {
    (void)vr; (void)value;
    return nvr ? fail((Instance *)comp, "fmi2SetString: FaultController has no String variables") : fmi2OK;
}

/* ---- unsupported capabilities (canGetAndSetFMUstate etc. are false in the modelDescription) ---------- */
static fmi2Status unsupported(fmi2Component comp, const char *fn) {
    Instance *c = (Instance *)comp;
    char msg[256];
    snprintf(msg, sizeof msg, "%s is not supported by FaultController", fn);
    say(c, fmi2Error, "logStatusError", msg);
    return fmi2Error;  /* the instance stays usable: no state change */
}

EXPORT fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *s) { (void)s; return unsupported(c, "fmi2GetFMUstate"); }
EXPORT fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate s) { (void)s; return unsupported(c, "fmi2SetFMUstate"); }
EXPORT fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *s) { (void)s; return unsupported(c, "fmi2FreeFMUstate"); }
EXPORT fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate s, size_t *n) {
    (void)s; (void)n; return unsupported(c, "fmi2SerializedFMUstateSize");
}
EXPORT fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate s, fmi2Byte b[], size_t n) {
    (void)s; (void)b; (void)n; return unsupported(c, "fmi2SerializeFMUstate");
}
EXPORT fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte b[], size_t n, fmi2FMUstate *s) {
    (void)b; (void)n; (void)s; return unsupported(c, "fmi2DeSerializeFMUstate");
}
EXPORT fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference u[], size_t nu,
                                               const fmi2ValueReference k[], size_t nk, const fmi2Real dk[], fmi2Real du[]) {
    (void)u; (void)nu; (void)k; (void)nk; (void)dk; (void)du;
    return unsupported(c, "fmi2GetDirectionalDerivative");
}
EXPORT fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                              const fmi2Integer order[], const fmi2Real value[]) {
    (void)vr; (void)nvr; (void)order; (void)value; return unsupported(c, "fmi2SetRealInputDerivatives");
}
EXPORT fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                               const fmi2Integer order[], fmi2Real value[]) {
    (void)vr; (void)nvr; (void)order; (void)value; return unsupported(c, "fmi2GetRealOutputDerivatives");
}
EXPORT fmi2Status fmi2CancelStep(fmi2Component c) { return unsupported(c, "fmi2CancelStep"); }
EXPORT fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind k, fmi2Status *v) {
    (void)k; (void)v; return unsupported(c, "fmi2GetStatus");
}
EXPORT fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind k, fmi2Real *v) {
    (void)k; (void)v; return unsupported(c, "fmi2GetRealStatus");
}
EXPORT fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind k, fmi2Integer *v) {
    (void)k; (void)v; return unsupported(c, "fmi2GetIntegerStatus");
}
EXPORT fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind k, fmi2Boolean *v) {
    (void)k; (void)v; return unsupported(c, "fmi2GetBooleanStatus");
}
EXPORT fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind k, fmi2String *v) {
    (void)k; (void)v; return unsupported(c, "fmi2GetStringStatus");
}

/* ---- the step ---------------------------------------------------------------------------------------- */
EXPORT fmi2Status fmi2DoStep(fmi2Component comp, fmi2Real t, fmi2Real h, fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
    Instance *c = (Instance *)comp;
    char msg[512];
    (void)noSetFMUStatePriorToCurrentPoint;
    if (c->state != S_STEP_COMPLETE) return fail(c, "fmi2DoStep is only allowed after initialization, before an error");
    if (!(h > 0.0)) return fail(c, "fmi2DoStep: the communication step size must be positive");
    if (c->mode != 0 && t >= c->t_fail - 1e-9) {
        c->t_fault = t;
        if (c->mode == 1) {
            snprintf(msg, sizeof msg, "injected fault (mode 1): fmi2DoStep from t = %.6g s returns fmi2Error "
                     "(t_fail = %.6g s)", t, c->t_fail);
            return fail(c, msg);
        }
        if (c->mode == 2) {
            c->get_fails = 1;
            c->time = t + h;
            return fmi2OK;
        }
        c->u = NAN;  /* mode 3: no error status, a non-finite output */
        c->time = t + h;
        return fmi2OK;
    }
    double e = c->f_ref - c->f;
    double imax = U_MAX / KI;
    c->integral += e * h;
    if (c->integral > imax) c->integral = imax;
    if (c->integral < -imax) c->integral = -imax;
    double u = KP * e + KI * c->integral;
    c->u = u > U_MAX ? U_MAX : (u < -U_MAX ? -U_MAX : u);
    c->time = t + h;
    return fmi2OK;
}
