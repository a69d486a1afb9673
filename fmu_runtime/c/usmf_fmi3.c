/* usmf_fmi3.c: the FMI 3.0 co-simulation layer of the native usmforce FMUs.
 *
 * The same model, core and behaviour as the FMI 2.0 layer (usmf_fmi2.c): both are thin maps onto
 * the version-neutral core usmf_core.c (the instance block, the value checks, the preview in
 * Initialization Mode, finite outputs, the FMU state with its checks and serialisation, the
 * messages). What is FMI 3.0's own is here:
 * - the variables: Float64 (the Real ones) and Int32 (the Integer ones) with the value references
 *   of the FMI 2.0 FMU, and the independent variable `time` at value reference n_vars (read only);
 * - the co-simulation state machine without event mode (hasEventMode="false"): Instantiated ->
 *   fmi3EnterInitializationMode (which takes the experiment's start and stop time and tolerance:
 *   there is no fmi3SetupExperiment) -> Initialization Mode -> fmi3ExitInitializationMode -> Step
 *   Mode -> fmi3Terminate -> Terminated; the calls allowed in each state are the table CALLS;
 *   fmi3Reset, the FMU state functions and fmi3FreeInstance are allowed in every state;
 * - fmi3DoStep reports no event, no early return, and the last successful time;
 * - the logger takes a plain message (no printf format) and no instance name: the message starts
 *   "<instance>: " as in the FMI 2.0 flavour;
 * - every function of fmi3Functions.h is exported (FMI 3.0 requires it); those of Model Exchange,
 *   Scheduled Execution, clocks, configuration mode and the other variable types fail with the
 *   reason (fmi3Error), and log it.
 *
 * C99, libm only. The FMI 3.0 headers (fmi3/) are the standard's, BSD 2-clause (in each header).
 */
#include <stdlib.h>
#include <string.h>

#include "fmi3Functions.h"
#include "usmf_core.h"

typedef struct {
    usmf_Instance base;   /* first: an Instance * is a usmf_Instance * */
    fmi3InstanceEnvironment env;
    fmi3LogMessageCallback logger;
} Instance;

static const usmf_Api API = {{"a Float64", "an Int32"}, "fmi3SetFMUState", 1};

static fmi3Status st(int failed) { return failed ? fmi3Error : fmi3OK; }

static void log_error(usmf_Instance *base, const char *text) {
    Instance *c = (Instance *)base;
    if (c->logger) c->logger(c->env, fmi3Error, "logStatusError", text);
}

static fmi3Status fail(void *comp, const char *text) {
    usmf_fail(comp, "%s", text);
    return fmi3Error;
}

/* ---- the calls allowed in each state, in one place (FMI 3.0 section 4.2, co-simulation without
   event mode; Step Mode never becomes Step Discarded: doStep fails with fmi3Error instead) ----- */
typedef enum { F_ENTER_INIT, F_EXIT_INIT, F_TERMINATE, F_GET_FLOAT64, F_GET_INT32, F_SET_FLOAT64, F_SET_INT32,
               F_DO_STEP, F_GET_OUTPUT_DERIVATIVES, N_CALLS } Call;
static const struct { const char *name; int allowed; } CALLS[N_CALLS] = {
    [F_ENTER_INIT] = {"fmi3EnterInitializationMode", USMF_IN_INSTANTIATED},
    [F_EXIT_INIT] = {"fmi3ExitInitializationMode", USMF_IN_INIT},
    [F_TERMINATE] = {"fmi3Terminate", USMF_IN_STEP},
    [F_GET_FLOAT64] = {"fmi3GetFloat64", USMF_IN_INIT | USMF_IN_STEP | USMF_IN_TERMINATED},
    [F_GET_INT32] = {"fmi3GetInt32", USMF_IN_INIT | USMF_IN_STEP | USMF_IN_TERMINATED},
    [F_SET_FLOAT64] = {"fmi3SetFloat64", USMF_IN_INSTANTIATED | USMF_IN_INIT | USMF_IN_STEP},   /* parameters: not in Step Mode */
    [F_SET_INT32] = {"fmi3SetInt32", USMF_IN_INSTANTIATED | USMF_IN_INIT | USMF_IN_STEP},
    [F_DO_STEP] = {"fmi3DoStep", USMF_IN_STEP},
    [F_GET_OUTPUT_DERIVATIVES] = {"fmi3GetOutputDerivatives", USMF_IN_STEP | USMF_IN_TERMINATED},
};

static int allowed(Instance *c, Call call) { return usmf_allowed(&c->base, CALLS[call].allowed, CALLS[call].name); }

/* the arguments of a get/set: nValues is nValueReferences (every variable is a scalar) */
static int arguments(Instance *c, const char *fn, const fmi3ValueReference vr[], size_t nvr, const void *values,
                     size_t nValues) {
    if (nvr && (!vr || !values)) return !usmf_fail(&c->base, "%s: NULL argument", fn);
    if (nValues != nvr)
        return !usmf_fail(&c->base, "%s: %lu values for %lu value references (every variable is a scalar)", fn,
                          (unsigned long)nValues, (unsigned long)nvr);
    return 1;
}

/* ---- inquire version, logging, instances ------------------------------------------------------ */
const char *fmi3GetVersion(void) { return fmi3Version; }

fmi3Status fmi3SetDebugLogging(fmi3Instance instance, fmi3Boolean loggingOn, size_t nCategories,
                               const fmi3String categories[]) {
    (void)loggingOn; (void)nCategories; (void)categories;   /* errors are always logged; there are no debug messages */
    if (!instance) return fmi3Error;
    return fmi3OK;
}

fmi3Instance fmi3InstantiateCoSimulation(fmi3String instanceName, fmi3String instantiationToken,
                                         fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                         fmi3Boolean eventModeUsed, fmi3Boolean earlyReturnAllowed,
                                         const fmi3ValueReference requiredIntermediateVariables[],
                                         size_t nRequiredIntermediateVariables,
                                         fmi3InstanceEnvironment instanceEnvironment,
                                         fmi3LogMessageCallback logMessage,
                                         fmi3IntermediateUpdateCallback intermediateUpdate) {
    /* earlyReturnAllowed, the intermediate variables and their callback: doStep never returns early
       and provides no intermediate update (providesIntermediateUpdate="false") */
    (void)resourcePath; (void)visible; (void)earlyReturnAllowed; (void)requiredIntermediateVariables;
    (void)nRequiredIntermediateVariables; (void)intermediateUpdate;
    if (!instanceName || !*instanceName) return NULL;
    Instance tmp;
    memset(&tmp, 0, sizeof tmp);
    tmp.base.api = &API;
    tmp.base.log_error = log_error;
    tmp.base.name = (char *)instanceName;
    tmp.env = instanceEnvironment;
    tmp.logger = logMessage;
    if (eventModeUsed) {
        usmf_fail(&tmp.base, "%s has no event mode (hasEventMode=\"false\"): instantiate with eventModeUsed = false",
                  usmf_model.identifier);
        return NULL;
    }
    if (!instantiationToken || strcmp(instantiationToken, usmf_model.guid) != 0) {
        usmf_fail(&tmp.base, "wrong instantiation token %s (this binary is %s of %s)",
                  instantiationToken ? instantiationToken : "(null)", usmf_model.guid, usmf_model.identifier);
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

void fmi3FreeInstance(fmi3Instance instance) {
    Instance *c = instance;
    if (!c) return;
    usmf_free_block(&c->base);
    free(c);
}

/* ---- the life cycle ------------------------------------------------------------------------------ */
fmi3Status fmi3EnterInitializationMode(fmi3Instance instance, fmi3Boolean toleranceDefined, fmi3Float64 tolerance,
                                       fmi3Float64 startTime, fmi3Boolean stopTimeDefined, fmi3Float64 stopTime) {
    Instance *c = instance;
    if (!c) return fmi3Error;
    if (!allowed(c, F_ENTER_INIT)) return fmi3Error;
    if (usmf_setup(&c->base, "fmi3EnterInitializationMode", toleranceDefined, tolerance, startTime, stopTimeDefined,
                   stopTime))
        return fmi3Error;
    usmf_enter_init(&c->base);
    return fmi3OK;
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance instance) {
    Instance *c = instance;
    if (!c) return fmi3Error;
    if (!allowed(c, F_EXIT_INIT)) return fmi3Error;
    return st(usmf_exit_init(&c->base));
}

fmi3Status fmi3Terminate(fmi3Instance instance) {
    Instance *c = instance;
    if (!c) return fmi3Error;
    if (!allowed(c, F_TERMINATE)) return fmi3Error;
    usmf_terminate(&c->base);
    return fmi3OK;
}

fmi3Status fmi3Reset(fmi3Instance instance) {
    Instance *c = instance;
    if (!c) return fmi3Error;
    usmf_reset(&c->base);
    return fmi3OK;
}

/* ---- Float64 and Int32 variables ------------------------------------------------------------------ */
fmi3Status fmi3GetFloat64(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, fmi3Float64 values[],
                          size_t nValues) {
    Instance *c = instance;
    if (!c) return fmi3Error;
    if (!arguments(c, "fmi3GetFloat64", vr, nvr, values, nValues)) return fmi3Error;
    if (!allowed(c, F_GET_FLOAT64)) return fmi3Error;
    const double *v = usmf_read(&c->base, "fmi3GetFloat64", vr, nvr, USMF_REAL);
    if (!v) return fmi3Error;
    for (size_t i = 0; i < nvr; i++) values[i] = usmf_value_of(&c->base, v, vr[i]);
    return fmi3OK;
}

fmi3Status fmi3GetInt32(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, fmi3Int32 values[],
                        size_t nValues) {
    Instance *c = instance;
    if (!c) return fmi3Error;
    if (!arguments(c, "fmi3GetInt32", vr, nvr, values, nValues)) return fmi3Error;
    if (!allowed(c, F_GET_INT32)) return fmi3Error;
    const double *v = usmf_read(&c->base, "fmi3GetInt32", vr, nvr, USMF_INTEGER);
    if (!v) return fmi3Error;
    for (size_t i = 0; i < nvr; i++) values[i] = (fmi3Int32)v[vr[i]];
    return fmi3OK;
}

fmi3Status fmi3SetFloat64(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                          const fmi3Float64 values[], size_t nValues) {
    Instance *c = instance;
    if (!c) return fmi3Error;
    if (!arguments(c, "fmi3SetFloat64", vr, nvr, values, nValues)) return fmi3Error;
    if (!allowed(c, F_SET_FLOAT64)) return fmi3Error;
    return st(usmf_set(&c->base, "fmi3SetFloat64", vr, nvr, USMF_REAL, values, NULL));
}

fmi3Status fmi3SetInt32(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, const fmi3Int32 values[],
                        size_t nValues) {
    Instance *c = instance;
    if (!c) return fmi3Error;
    if (!arguments(c, "fmi3SetInt32", vr, nvr, values, nValues)) return fmi3Error;
    if (!allowed(c, F_SET_INT32)) return fmi3Error;
    return st(usmf_set(&c->base, "fmi3SetInt32", vr, nvr, USMF_INTEGER, NULL, (const int *)values));
}

/* the other variable types: the models have none */
static fmi3Status no_such_type(fmi3Instance instance, size_t nvr, const char *fn, const char *type) {
    if (!instance) return fmi3Error;
    if (!nvr) return fmi3OK;
    usmf_fail(instance, "%s: %s has no %s variables", fn, usmf_model.identifier, type);
    return fmi3Error;
}

#define NO_SUCH_TYPE(T, CT)                                                                                         \
    fmi3Status fmi3Get##T(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, CT values[],            \
                          size_t nValues) {                                                                         \
        (void)vr; (void)values; (void)nValues;                                                                      \
        return no_such_type(instance, nvr, "fmi3Get" #T, #T);                                                       \
    }                                                                                                               \
    fmi3Status fmi3Set##T(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, const CT values[],      \
                          size_t nValues) {                                                                         \
        (void)vr; (void)values; (void)nValues;                                                                      \
        return no_such_type(instance, nvr, "fmi3Set" #T, #T);                                                       \
    }
NO_SUCH_TYPE(Float32, fmi3Float32)
NO_SUCH_TYPE(Int8, fmi3Int8)
NO_SUCH_TYPE(UInt8, fmi3UInt8)
NO_SUCH_TYPE(Int16, fmi3Int16)
NO_SUCH_TYPE(UInt16, fmi3UInt16)
NO_SUCH_TYPE(UInt32, fmi3UInt32)
NO_SUCH_TYPE(Int64, fmi3Int64)
NO_SUCH_TYPE(UInt64, fmi3UInt64)
NO_SUCH_TYPE(Boolean, fmi3Boolean)
NO_SUCH_TYPE(String, fmi3String)

fmi3Status fmi3GetBinary(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, size_t valueSizes[],
                         fmi3Binary values[], size_t nValues) {
    (void)vr; (void)valueSizes; (void)values; (void)nValues;
    return no_such_type(instance, nvr, "fmi3GetBinary", "Binary");
}

fmi3Status fmi3SetBinary(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, const size_t valueSizes[],
                         const fmi3Binary values[], size_t nValues) {
    (void)vr; (void)valueSizes; (void)values; (void)nValues;
    return no_such_type(instance, nvr, "fmi3SetBinary", "Binary");
}

fmi3Status fmi3GetClock(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, fmi3Clock values[]) {
    (void)vr; (void)values;
    return no_such_type(instance, nvr, "fmi3GetClock", "Clock");
}

fmi3Status fmi3SetClock(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, const fmi3Clock values[]) {
    (void)vr; (void)values;
    return no_such_type(instance, nvr, "fmi3SetClock", "Clock");
}

/* ---- FMU state (usmf_core.c) --------------------------------------------------------------------- */
fmi3Status fmi3GetFMUState(fmi3Instance instance, fmi3FMUState *FMUState) {
    if (!instance) return fmi3Error;
    return st(usmf_get_state(instance, "fmi3GetFMUState", FMUState));
}

fmi3Status fmi3SetFMUState(fmi3Instance instance, fmi3FMUState FMUState) {
    if (!instance) return fmi3Error;
    return st(usmf_set_state(instance, "fmi3SetFMUState", FMUState));
}

fmi3Status fmi3FreeFMUState(fmi3Instance instance, fmi3FMUState *FMUState) {
    (void)instance;
    usmf_free_state(FMUState);
    return fmi3OK;
}

fmi3Status fmi3SerializedFMUStateSize(fmi3Instance instance, fmi3FMUState FMUState, size_t *size) {
    if (!instance) return fmi3Error;
    return st(usmf_serialized_size(instance, "fmi3SerializedFMUStateSize", FMUState, size));
}

fmi3Status fmi3SerializeFMUState(fmi3Instance instance, fmi3FMUState FMUState, fmi3Byte serializedState[],
                                 size_t size) {
    if (!instance) return fmi3Error;
    return st(usmf_serialize(instance, "fmi3SerializeFMUState", FMUState, serializedState, size));
}

fmi3Status fmi3DeserializeFMUState(fmi3Instance instance, const fmi3Byte serializedState[], size_t size,
                                   fmi3FMUState *FMUState) {
    if (!instance) return fmi3Error;
    return st(usmf_deserialize(instance, "fmi3DeserializeFMUState", serializedState, size, FMUState));
}

/* ---- co-simulation --------------------------------------------------------------------------------- */
fmi3Status fmi3GetOutputDerivatives(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                    const fmi3Int32 orders[], fmi3Float64 values[], size_t nValues) {
    (void)vr; (void)orders; (void)values; (void)nValues;
    if (!instance) return fmi3Error;
    if (!allowed(instance, F_GET_OUTPUT_DERIVATIVES)) return fmi3Error;
    return nvr ? fail(instance, "fmi3GetOutputDerivatives is not provided (maxOutputDerivativeOrder=0)") : fmi3OK;
}

fmi3Status fmi3DoStep(fmi3Instance instance, fmi3Float64 currentCommunicationPoint, fmi3Float64 communicationStepSize,
                      fmi3Boolean noSetFMUStatePriorToCurrentPoint, fmi3Boolean *eventHandlingNeeded,
                      fmi3Boolean *terminateSimulation, fmi3Boolean *earlyReturn, fmi3Float64 *lastSuccessfulTime) {
    Instance *c = instance;
    (void)noSetFMUStatePriorToCurrentPoint;
    if (!c) return fmi3Error;
    if (!eventHandlingNeeded || !terminateSimulation || !earlyReturn || !lastSuccessfulTime)
        return fail(c, "fmi3DoStep: NULL argument");
    int mode = usmf_head(&c->base)->mode;
    if (mode == USMF_INSTANTIATED || mode == USMF_INIT) return fail(c, "doStep called before initialisation");
    if (!allowed(c, F_DO_STEP)) return fmi3Error;
    int failed = usmf_do_step(&c->base, currentCommunicationPoint, communicationStepSize);
    *eventHandlingNeeded = fmi3False;
    *terminateSimulation = fmi3False;
    *earlyReturn = fmi3False;
    *lastSuccessfulTime = usmf_head(&c->base)->time;
    return st(failed);
}

/* ---- what a co-simulation FMU without event mode, clocks or structural parameters does not provide --- */
static fmi3Status not_provided(fmi3Instance instance, const char *fn, const char *why) {
    if (!instance) return fmi3Error;
    usmf_fail(instance, "%s is not provided (%s)", fn, why);
    return fmi3Error;
}

#define CS_ONLY "a co-simulation FMU only"
#define NO_EVENTS "hasEventMode=\"false\": no Event Mode"
#define NO_CLOCKS "the model has no clocks"

fmi3Instance fmi3InstantiateModelExchange(fmi3String instanceName, fmi3String instantiationToken,
                                          fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                          fmi3InstanceEnvironment instanceEnvironment,
                                          fmi3LogMessageCallback logMessage) {
    (void)instantiationToken; (void)resourcePath; (void)visible; (void)loggingOn;
    if (logMessage && instanceName) {
        Instance tmp;
        memset(&tmp, 0, sizeof tmp);
        tmp.base.log_error = log_error;
        tmp.base.name = (char *)instanceName;
        tmp.env = instanceEnvironment;
        tmp.logger = logMessage;
        usmf_fail(&tmp.base, "%s is %s (fmi3InstantiateModelExchange)", usmf_model.identifier, CS_ONLY);
    }
    return NULL;
}

fmi3Instance fmi3InstantiateScheduledExecution(fmi3String instanceName, fmi3String instantiationToken,
                                               fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                               fmi3InstanceEnvironment instanceEnvironment,
                                               fmi3LogMessageCallback logMessage, fmi3ClockUpdateCallback clockUpdate,
                                               fmi3LockPreemptionCallback lockPreemption,
                                               fmi3UnlockPreemptionCallback unlockPreemption) {
    (void)instantiationToken; (void)resourcePath; (void)visible; (void)loggingOn; (void)clockUpdate;
    (void)lockPreemption; (void)unlockPreemption;
    if (logMessage && instanceName) {
        Instance tmp;
        memset(&tmp, 0, sizeof tmp);
        tmp.base.log_error = log_error;
        tmp.base.name = (char *)instanceName;
        tmp.env = instanceEnvironment;
        tmp.logger = logMessage;
        usmf_fail(&tmp.base, "%s is %s (fmi3InstantiateScheduledExecution)", usmf_model.identifier, CS_ONLY);
    }
    return NULL;
}

fmi3Status fmi3EnterEventMode(fmi3Instance instance) {
    return not_provided(instance, "fmi3EnterEventMode", NO_EVENTS);
}

fmi3Status fmi3EnterStepMode(fmi3Instance instance) {
    return not_provided(instance, "fmi3EnterStepMode", NO_EVENTS ": fmi3ExitInitializationMode enters Step Mode");
}

fmi3Status fmi3GetNumberOfVariableDependencies(fmi3Instance instance, fmi3ValueReference valueReference,
                                               size_t *nDependencies) {
    (void)valueReference; (void)nDependencies;
    return not_provided(instance, "fmi3GetNumberOfVariableDependencies",
                        "providesPerElementDependencies=\"false\": the dependencies are in the model description");
}

fmi3Status fmi3GetVariableDependencies(fmi3Instance instance, fmi3ValueReference dependent,
                                       size_t elementIndicesOfDependent[], fmi3ValueReference independents[],
                                       size_t elementIndicesOfIndependents[], fmi3DependencyKind dependencyKinds[],
                                       size_t nDependencies) {
    (void)dependent; (void)elementIndicesOfDependent; (void)independents; (void)elementIndicesOfIndependents;
    (void)dependencyKinds; (void)nDependencies;
    return not_provided(instance, "fmi3GetVariableDependencies",
                        "providesPerElementDependencies=\"false\": the dependencies are in the model description");
}

fmi3Status fmi3GetDirectionalDerivative(fmi3Instance instance, const fmi3ValueReference unknowns[], size_t nUnknowns,
                                        const fmi3ValueReference knowns[], size_t nKnowns, const fmi3Float64 seed[],
                                        size_t nSeed, fmi3Float64 sensitivity[], size_t nSensitivity) {
    (void)unknowns; (void)nUnknowns; (void)knowns; (void)nKnowns; (void)seed; (void)nSeed; (void)sensitivity;
    (void)nSensitivity;
    return not_provided(instance, "fmi3GetDirectionalDerivative", "providesDirectionalDerivatives=\"false\"");
}

fmi3Status fmi3GetAdjointDerivative(fmi3Instance instance, const fmi3ValueReference unknowns[], size_t nUnknowns,
                                    const fmi3ValueReference knowns[], size_t nKnowns, const fmi3Float64 seed[],
                                    size_t nSeed, fmi3Float64 sensitivity[], size_t nSensitivity) {
    (void)unknowns; (void)nUnknowns; (void)knowns; (void)nKnowns; (void)seed; (void)nSeed; (void)sensitivity;
    (void)nSensitivity;
    return not_provided(instance, "fmi3GetAdjointDerivative", "providesAdjointDerivatives=\"false\"");
}

fmi3Status fmi3EnterConfigurationMode(fmi3Instance instance) {
    return not_provided(instance, "fmi3EnterConfigurationMode", "the model has no structural parameters");
}

fmi3Status fmi3ExitConfigurationMode(fmi3Instance instance) {
    return not_provided(instance, "fmi3ExitConfigurationMode", "the model has no structural parameters");
}

fmi3Status fmi3GetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                  fmi3Float64 intervals[], fmi3IntervalQualifier qualifiers[]) {
    (void)vr; (void)nvr; (void)intervals; (void)qualifiers;
    return not_provided(instance, "fmi3GetIntervalDecimal", NO_CLOCKS);
}

fmi3Status fmi3GetIntervalFraction(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                   fmi3UInt64 counters[], fmi3UInt64 resolutions[], fmi3IntervalQualifier qualifiers[]) {
    (void)vr; (void)nvr; (void)counters; (void)resolutions; (void)qualifiers;
    return not_provided(instance, "fmi3GetIntervalFraction", NO_CLOCKS);
}

fmi3Status fmi3GetShiftDecimal(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, fmi3Float64 shifts[]) {
    (void)vr; (void)nvr; (void)shifts;
    return not_provided(instance, "fmi3GetShiftDecimal", NO_CLOCKS);
}

fmi3Status fmi3GetShiftFraction(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                fmi3UInt64 counters[], fmi3UInt64 resolutions[]) {
    (void)vr; (void)nvr; (void)counters; (void)resolutions;
    return not_provided(instance, "fmi3GetShiftFraction", NO_CLOCKS);
}

fmi3Status fmi3SetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                  const fmi3Float64 intervals[]) {
    (void)vr; (void)nvr; (void)intervals;
    return not_provided(instance, "fmi3SetIntervalDecimal", NO_CLOCKS);
}

fmi3Status fmi3SetIntervalFraction(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                   const fmi3UInt64 counters[], const fmi3UInt64 resolutions[]) {
    (void)vr; (void)nvr; (void)counters; (void)resolutions;
    return not_provided(instance, "fmi3SetIntervalFraction", NO_CLOCKS);
}

fmi3Status fmi3SetShiftDecimal(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                               const fmi3Float64 shifts[]) {
    (void)vr; (void)nvr; (void)shifts;
    return not_provided(instance, "fmi3SetShiftDecimal", NO_CLOCKS);
}

fmi3Status fmi3SetShiftFraction(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                const fmi3UInt64 counters[], const fmi3UInt64 resolutions[]) {
    (void)vr; (void)nvr; (void)counters; (void)resolutions;
    return not_provided(instance, "fmi3SetShiftFraction", NO_CLOCKS);
}

fmi3Status fmi3EvaluateDiscreteStates(fmi3Instance instance) {
    return not_provided(instance, "fmi3EvaluateDiscreteStates", "providesEvaluateDiscreteStates=\"false\"");
}

fmi3Status fmi3UpdateDiscreteStates(fmi3Instance instance, fmi3Boolean *discreteStatesNeedUpdate,
                                    fmi3Boolean *terminateSimulation, fmi3Boolean *nominalsOfContinuousStatesChanged,
                                    fmi3Boolean *valuesOfContinuousStatesChanged, fmi3Boolean *nextEventTimeDefined,
                                    fmi3Float64 *nextEventTime) {
    (void)discreteStatesNeedUpdate; (void)terminateSimulation; (void)nominalsOfContinuousStatesChanged;
    (void)valuesOfContinuousStatesChanged; (void)nextEventTimeDefined; (void)nextEventTime;
    return not_provided(instance, "fmi3UpdateDiscreteStates", NO_EVENTS);
}

fmi3Status fmi3EnterContinuousTimeMode(fmi3Instance instance) {
    return not_provided(instance, "fmi3EnterContinuousTimeMode", CS_ONLY);
}

fmi3Status fmi3CompletedIntegratorStep(fmi3Instance instance, fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi3Boolean *enterEventMode, fmi3Boolean *terminateSimulation) {
    (void)noSetFMUStatePriorToCurrentPoint; (void)enterEventMode; (void)terminateSimulation;
    return not_provided(instance, "fmi3CompletedIntegratorStep", CS_ONLY);
}

fmi3Status fmi3SetTime(fmi3Instance instance, fmi3Float64 time) {
    (void)time;
    return not_provided(instance, "fmi3SetTime", CS_ONLY);
}

fmi3Status fmi3SetContinuousStates(fmi3Instance instance, const fmi3Float64 continuousStates[],
                                   size_t nContinuousStates) {
    (void)continuousStates; (void)nContinuousStates;
    return not_provided(instance, "fmi3SetContinuousStates", CS_ONLY);
}

fmi3Status fmi3GetContinuousStateDerivatives(fmi3Instance instance, fmi3Float64 derivatives[],
                                             size_t nContinuousStates) {
    (void)derivatives; (void)nContinuousStates;
    return not_provided(instance, "fmi3GetContinuousStateDerivatives", CS_ONLY);
}

fmi3Status fmi3GetEventIndicators(fmi3Instance instance, fmi3Float64 eventIndicators[], size_t nEventIndicators) {
    (void)eventIndicators; (void)nEventIndicators;
    return not_provided(instance, "fmi3GetEventIndicators", CS_ONLY);
}

fmi3Status fmi3GetContinuousStates(fmi3Instance instance, fmi3Float64 continuousStates[], size_t nContinuousStates) {
    (void)continuousStates; (void)nContinuousStates;
    return not_provided(instance, "fmi3GetContinuousStates", CS_ONLY);
}

fmi3Status fmi3GetNominalsOfContinuousStates(fmi3Instance instance, fmi3Float64 nominals[], size_t nContinuousStates) {
    (void)nominals; (void)nContinuousStates;
    return not_provided(instance, "fmi3GetNominalsOfContinuousStates", CS_ONLY);
}

fmi3Status fmi3GetNumberOfEventIndicators(fmi3Instance instance, size_t *nEventIndicators) {
    (void)nEventIndicators;
    return not_provided(instance, "fmi3GetNumberOfEventIndicators", CS_ONLY);
}

fmi3Status fmi3GetNumberOfContinuousStates(fmi3Instance instance, size_t *nContinuousStates) {
    (void)nContinuousStates;
    return not_provided(instance, "fmi3GetNumberOfContinuousStates", CS_ONLY);
}

fmi3Status fmi3ActivateModelPartition(fmi3Instance instance, fmi3ValueReference clockReference,
                                      fmi3Float64 activationTime) {
    (void)clockReference; (void)activationTime;
    return not_provided(instance, "fmi3ActivateModelPartition", CS_ONLY);
}
