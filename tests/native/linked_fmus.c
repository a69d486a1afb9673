/*
 * linked_fmus.c: the table of the FMUs whose sources are linked into a test host built with
 * -DUSMF_HOST_LINKED (host_platform.h): each model's sources compiled with
 * -DFMI2_FUNCTION_PREFIX=<MODEL>_, so that its fmi2DoStep is <MODEL>_fmi2DoStep.
 *
 * The models come from the command line, as a list macro of the identifiers:
 *   gcc -c -I <any model's sources/> '-DLINKED_MODELS(X)=X(USMPlant) X(ForceReference) X(BCITSMC)' linked_fmus.c
 * (the include path for the standard's fmi2FunctionTypes.h). Only the functions fmi_host.c calls
 * are listed. tests/native/test_linked_sources.py builds it.
 */
#include <string.h>

#include "fmi2FunctionTypes.h"

#define HOST_FUNCTIONS(M, F) F(M, Instantiate) F(M, SetupExperiment) F(M, EnterInitializationMode) \
    F(M, ExitInitializationMode) F(M, SetReal) F(M, SetInteger) F(M, GetReal) F(M, DoStep) F(M, Terminate) \
    F(M, FreeInstance)

/* extern fmi2DoStepTYPE USMPlant_fmi2DoStep; ... (the standard's function types) */
#define DECLARE(M, fn) extern fmi2##fn##TYPE M##_fmi2##fn;
#define DECLARE_MODEL(M) HOST_FUNCTIONS(M, DECLARE)
LINKED_MODELS(DECLARE_MODEL)

typedef void (*host_function)(void);
static const struct { const char *model, *name; host_function f; } FUNCTIONS[] = {
#define ROW(M, fn) {#M, "fmi2" #fn, (host_function)M##_fmi2##fn},
#define MODEL_ROWS(M) HOST_FUNCTIONS(M, ROW)
    LINKED_MODELS(MODEL_ROWS)
};
#define N_FUNCTIONS (sizeof FUNCTIONS / sizeof FUNCTIONS[0])

static const char *const MODELS[] = {
#define MODEL_NAME(M) #M,
    LINKED_MODELS(MODEL_NAME)
};

const char *host_linked_model(size_t i) {
    return i < sizeof MODELS / sizeof MODELS[0] ? MODELS[i] : NULL;
}

void *host_linked_function(const char *model, const char *name) {
    for (size_t i = 0; i < N_FUNCTIONS; i++)
        if (!strcmp(FUNCTIONS[i].model, model) && !strcmp(FUNCTIONS[i].name, name)) {
            void *p;
            memcpy(&p, &FUNCTIONS[i].f, sizeof p);   /* a function's address as void *, as dlsym returns it */
            return p;
        }
    return NULL;
}
