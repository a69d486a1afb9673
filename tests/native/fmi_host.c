/*
 * fmi_host: a minimal native FMI 2.0 co-simulation host (no Python in it), used by
 * tests/fmu/test_native_host.py to drive a pythonfmu FMU outside any Python process.
 *
 * It dlopen()s an FMU's binary from an already-unzipped FMU, resolves the FMI 2.0 functions,
 * instantiates one co-simulation instance, sets start values, initialises, then for k = 0..N-1
 * sets the input(s), calls fmi2DoStep(t_k, h) with t_k = t0 + k h (integer counter, never t += h),
 * and prints the outputs as CSV on stdout: row 0 after initialisation, row k+1 after step k.
 * Numbers are printed with %.17g, which round-trips a double exactly.
 *
 * The FMI 2.0 types used are declared here (values from the FMI 2.0.x standard headers,
 * fmi2TypesPlatform.h / fmi2FunctionTypes.h); no header is downloaded or shipped.
 *
 * Usage:
 *   fmi_host --so BINARY.so --resources URI --guid GUID [--instance NAME] [--libpython PATH]
 *            --steps N --h H [--t0 T0]
 *            [--real VR=VALUE]... [--int VR=VALUE]...         start values (before initialisation)
 *            [--input VR=VALUE | --input VR@FILE]...          input: a constant, or one value per
 *                                                             line of FILE (N values; value k is
 *                                                             applied over [t_k, t_k+1))
 *            --out NAME=VR[,NAME=VR...]                       Real outputs to print
 *
 * --libpython PATH: dlopen(PATH, RTLD_NOW | RTLD_GLOBAL) before the FMU binary, so that the
 * Py* symbols the pythonfmu binary leaves undefined are found (an alternative to LD_PRELOAD).
 * --libpython-local PATH: the same with RTLD_LOCAL instead (shown by the tests not to work).
 *
 * Exit status: 0 ok; 2 usage error; 3 load error (dlopen/dlsym); 4 an FMI call failed.
 * Every error is one line on stderr naming the call; the FMU's log messages go to stderr too.
 */
#include <dlfcn.h>
#include <errno.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

/* ---- FMI 2.0 types (fmi2TypesPlatform.h, fmi2FunctionTypes.h) ------------------------------ */
typedef void *fmi2Component;
typedef void *fmi2ComponentEnvironment;
typedef unsigned int fmi2ValueReference;
typedef double fmi2Real;
typedef int fmi2Integer;
typedef int fmi2Boolean;
typedef const char *fmi2String;
#define fmi2True 1
#define fmi2False 0

typedef enum { fmi2OK, fmi2Warning, fmi2Discard, fmi2Error, fmi2Fatal, fmi2Pending } fmi2Status;
typedef enum { fmi2ModelExchange, fmi2CoSimulation } fmi2Type;

typedef void (*fmi2CallbackLogger)(fmi2ComponentEnvironment, fmi2String, fmi2Status, fmi2String, fmi2String, ...);
typedef void *(*fmi2CallbackAllocateMemory)(size_t, size_t);
typedef void (*fmi2CallbackFreeMemory)(void *);
typedef void (*fmi2StepFinished)(fmi2ComponentEnvironment, fmi2Status);

typedef struct {
    fmi2CallbackLogger logger;
    fmi2CallbackAllocateMemory allocateMemory;
    fmi2CallbackFreeMemory freeMemory;
    fmi2StepFinished stepFinished;
    fmi2ComponentEnvironment componentEnvironment;
} fmi2CallbackFunctions;

typedef fmi2Component (*fmi2InstantiateTYPE)(fmi2String, fmi2Type, fmi2String, fmi2String,
                                             const fmi2CallbackFunctions *, fmi2Boolean, fmi2Boolean);
typedef fmi2Status (*fmi2SetupExperimentTYPE)(fmi2Component, fmi2Boolean, fmi2Real, fmi2Real, fmi2Boolean, fmi2Real);
typedef fmi2Status (*fmi2ComponentTYPE)(fmi2Component);  /* Enter/ExitInitializationMode, Terminate */
typedef fmi2Status (*fmi2SetRealTYPE)(fmi2Component, const fmi2ValueReference[], size_t, const fmi2Real[]);
typedef fmi2Status (*fmi2GetRealTYPE)(fmi2Component, const fmi2ValueReference[], size_t, fmi2Real[]);
typedef fmi2Status (*fmi2SetIntegerTYPE)(fmi2Component, const fmi2ValueReference[], size_t, const fmi2Integer[]);
typedef fmi2Status (*fmi2DoStepTYPE)(fmi2Component, fmi2Real, fmi2Real, fmi2Boolean);
typedef void (*fmi2FreeInstanceTYPE)(fmi2Component);

static const char *STATUS[] = {"OK", "Warning", "Discard", "Error", "Fatal", "Pending"};

static const char *status_name(fmi2Status s) {
    return (s >= fmi2OK && s <= fmi2Pending) ? STATUS[s] : "?";
}

/* ---- logger: the FMU's messages go to stderr, one line each ----------------------------------- */
static void logger(fmi2ComponentEnvironment env, fmi2String instance, fmi2Status status,
                   fmi2String category, fmi2String message, ...) {
    (void)env;
    char text[4096];
    va_list ap;
    va_start(ap, message);
    vsnprintf(text, sizeof text, message ? message : "", ap);
    va_end(ap);
    fprintf(stderr, "[fmu %s] %s %s: %s\n", instance ? instance : "?", status_name(status),
            category ? category : "", text);
}

static void *alloc_memory(size_t n, size_t size) { return calloc(n, size); }

/* ---- command line ------------------------------------------------------------------------------- */
#define MAXV 256

typedef struct { fmi2ValueReference vr; double value; } RealSet;
typedef struct { fmi2ValueReference vr; int value; } IntSet;
typedef struct { fmi2ValueReference vr; double value; double *series; } Input;

static void usage_error(const char *fmt, const char *arg) {
    fprintf(stderr, "fmi_host: ");
    fprintf(stderr, fmt, arg);
    fprintf(stderr, "\n(usage: see the comment at the top of tests/native/fmi_host.c)\n");
    exit(2);
}

static unsigned long parse_ulong(const char *s, const char *what) {
    char *end;
    errno = 0;
    unsigned long v = strtoul(s, &end, 10);
    if (errno || end == s || *end || s[0] == '-') usage_error("not a non-negative integer: %s", what);
    return v;
}

static double parse_double(const char *s, const char *what) {
    char *end;
    errno = 0;
    double v = strtod(s, &end);
    if (errno == ERANGE || end == s || *end) usage_error("not a number: %s", what);
    return v;
}

/* "VR=VALUE" or "VR@FILE": split at the first '=' or '@' */
static char *split(char *arg, char *sep_out) {
    char *p = strpbrk(arg, "=@");
    if (!p) usage_error("expected VR=VALUE (or VR@FILE for an input), got %s", arg);
    *sep_out = *p;
    *p = '\0';
    return p + 1;
}

static double *read_series(const char *path, unsigned long n) {
    FILE *fp = fopen(path, "r");
    if (!fp) usage_error("cannot open input file %s", path);
    double *x = malloc(n * sizeof *x);
    char line[256];
    unsigned long k = 0;
    while (k < n && fgets(line, sizeof line, fp)) {
        line[strcspn(line, "\r\n")] = '\0';
        if (!line[0]) continue;
        x[k++] = parse_double(line, path);
    }
    fclose(fp);
    if (k < n) usage_error("input file %s has fewer values than --steps", path);
    return x;
}

/* ---- main ---------------------------------------------------------------------------------- */
static void *sym(void *lib, const char *name) {
    dlerror();
    void *f = dlsym(lib, name);
    if (!f) {
        const char *err = dlerror();
        fprintf(stderr, "fmi_host: dlsym(%s) failed: %s\n", name, err ? err : "symbol is NULL");
        exit(3);
    }
    return f;
}

#define CHECK(call, what)                                                                       \
    do {                                                                                        \
        fmi2Status s_ = (call);                                                                 \
        if (s_ > fmi2Warning) {                                                                 \
            fprintf(stderr, "fmi_host: %s returned fmi2%s\n", what, status_name(s_));            \
            if (s_ != fmi2Fatal) { fmi2Terminate(c); }                                          \
            if (s_ != fmi2Fatal) { fmi2FreeInstance(c); }                                       \
            return 4;                                                                           \
        }                                                                                       \
    } while (0)

int main(int argc, char **argv) {
    const char *so = NULL, *resources = NULL, *guid = NULL, *instance = "native", *libpython = NULL;
    int libpython_mode = RTLD_GLOBAL;
    unsigned long steps = 0;
    double h = 0.0, t0 = 0.0;
    int have_steps = 0, have_h = 0;
    RealSet reals[MAXV]; size_t n_reals = 0;
    IntSet ints[MAXV]; size_t n_ints = 0;
    Input inputs[MAXV]; size_t n_inputs = 0;
    char *out_names[MAXV]; fmi2ValueReference out_vr[MAXV]; size_t n_out = 0;
    char *input_files[MAXV];

    for (int i = 1; i < argc; i++) {
        const char *opt = argv[i];
        if (i + 1 >= argc) usage_error("option %s needs a value", opt);
        char *val = argv[++i];
        char sep;
        if (!strcmp(opt, "--so")) so = val;
        else if (!strcmp(opt, "--resources")) resources = val;
        else if (!strcmp(opt, "--guid")) guid = val;
        else if (!strcmp(opt, "--instance")) instance = val;
        else if (!strcmp(opt, "--libpython")) { libpython = val; libpython_mode = RTLD_GLOBAL; }
        else if (!strcmp(opt, "--libpython-local")) { libpython = val; libpython_mode = RTLD_LOCAL; }
        else if (!strcmp(opt, "--steps")) { steps = parse_ulong(val, "--steps"); have_steps = 1; }
        else if (!strcmp(opt, "--h")) { h = parse_double(val, "--h"); have_h = 1; }
        else if (!strcmp(opt, "--t0")) t0 = parse_double(val, "--t0");
        else if (!strcmp(opt, "--real") || !strcmp(opt, "--int") || !strcmp(opt, "--input")) {
            if (n_reals >= MAXV || n_ints >= MAXV || n_inputs >= MAXV) usage_error("too many %s", opt);
            char *rhs = split(val, &sep);
            fmi2ValueReference vr = (fmi2ValueReference)parse_ulong(val, "value reference");
            if (!strcmp(opt, "--input")) {
                inputs[n_inputs].vr = vr;
                inputs[n_inputs].series = NULL;
                input_files[n_inputs] = NULL;
                if (sep == '@') input_files[n_inputs] = rhs;
                else inputs[n_inputs].value = parse_double(rhs, "--input value");
                n_inputs++;
            } else if (sep != '=') {
                usage_error("%s takes VR=VALUE", opt);
            } else if (!strcmp(opt, "--real")) {
                reals[n_reals].vr = vr; reals[n_reals++].value = parse_double(rhs, "--real value");
            } else {
                double v = parse_double(rhs, "--int value");
                if (v != (double)(int)v) usage_error("--int value is not an integer: %s", rhs);
                ints[n_ints].vr = vr; ints[n_ints++].value = (int)v;
            }
        } else if (!strcmp(opt, "--out")) {
            for (char *tok = strtok(val, ","); tok; tok = strtok(NULL, ",")) {
                if (n_out >= MAXV) usage_error("too many outputs%s", "");
                char *rhs = split(tok, &sep);
                out_names[n_out] = tok;
                out_vr[n_out++] = (fmi2ValueReference)parse_ulong(rhs, "output value reference");
            }
        } else usage_error("unknown option %s", opt);
    }
    if (!so || !resources || !guid) usage_error("--so, --resources and --guid are required%s", "");
    if (!have_steps || !have_h || !(h > 0.0)) usage_error("--steps N and --h H > 0 are required%s", "");
    if (n_out == 0) usage_error("--out NAME=VR,... is required%s", "");
    for (size_t j = 0; j < n_inputs; j++)
        if (input_files[j]) inputs[j].series = read_series(input_files[j], steps);

    /* Optional: load libpython (globally, unless --libpython-local) before the FMU binary. */
    if (libpython && !dlopen(libpython, RTLD_NOW | libpython_mode)) {
        fprintf(stderr, "fmi_host: dlopen(%s) failed: %s\n", libpython, dlerror());
        return 3;
    }
    void *lib = dlopen(so, RTLD_NOW | RTLD_LOCAL);
    if (!lib) {
        fprintf(stderr, "fmi_host: dlopen(%s) failed: %s\n", so, dlerror());
        return 3;
    }
    fmi2InstantiateTYPE fmi2Instantiate = (fmi2InstantiateTYPE)sym(lib, "fmi2Instantiate");
    fmi2SetupExperimentTYPE fmi2SetupExperiment = (fmi2SetupExperimentTYPE)sym(lib, "fmi2SetupExperiment");
    fmi2ComponentTYPE fmi2EnterInitializationMode = (fmi2ComponentTYPE)sym(lib, "fmi2EnterInitializationMode");
    fmi2ComponentTYPE fmi2ExitInitializationMode = (fmi2ComponentTYPE)sym(lib, "fmi2ExitInitializationMode");
    fmi2SetRealTYPE fmi2SetReal = (fmi2SetRealTYPE)sym(lib, "fmi2SetReal");
    fmi2SetIntegerTYPE fmi2SetInteger = (fmi2SetIntegerTYPE)sym(lib, "fmi2SetInteger");
    fmi2GetRealTYPE fmi2GetReal = (fmi2GetRealTYPE)sym(lib, "fmi2GetReal");
    fmi2DoStepTYPE fmi2DoStep = (fmi2DoStepTYPE)sym(lib, "fmi2DoStep");
    fmi2ComponentTYPE fmi2Terminate = (fmi2ComponentTYPE)sym(lib, "fmi2Terminate");
    fmi2FreeInstanceTYPE fmi2FreeInstance = (fmi2FreeInstanceTYPE)sym(lib, "fmi2FreeInstance");

    fmi2CallbackFunctions callbacks = {logger, alloc_memory, free, NULL, NULL};
    fmi2Component c = fmi2Instantiate(instance, fmi2CoSimulation, guid, resources, &callbacks,
                                      fmi2False, fmi2True);
    if (!c) {
        fprintf(stderr, "fmi_host: fmi2Instantiate returned NULL\n");
        return 4;
    }
    for (size_t j = 0; j < n_reals; j++) {
        char what[64];
        snprintf(what, sizeof what, "fmi2SetReal(vr %u)", reals[j].vr);
        CHECK(fmi2SetReal(c, &reals[j].vr, 1, &reals[j].value), what);
    }
    for (size_t j = 0; j < n_ints; j++) {
        char what[64];
        snprintf(what, sizeof what, "fmi2SetInteger(vr %u)", ints[j].vr);
        CHECK(fmi2SetInteger(c, &ints[j].vr, 1, &ints[j].value), what);
    }
    CHECK(fmi2SetupExperiment(c, fmi2False, 0.0, t0, fmi2False, 0.0), "fmi2SetupExperiment");
    CHECK(fmi2EnterInitializationMode(c), "fmi2EnterInitializationMode");
    CHECK(fmi2ExitInitializationMode(c), "fmi2ExitInitializationMode");

    fmi2Real y[MAXV];
    printf("t");
    for (size_t j = 0; j < n_out; j++) printf(",%s", out_names[j]);
    printf("\n");
    CHECK(fmi2GetReal(c, out_vr, n_out, y), "fmi2GetReal");
    printf("%.17g", t0);
    for (size_t j = 0; j < n_out; j++) printf(",%.17g", y[j]);
    printf("\n");
    for (unsigned long k = 0; k < steps; k++) {
        double t = t0 + (double)k * h;
        for (size_t j = 0; j < n_inputs; j++) {
            double u = inputs[j].series ? inputs[j].series[k] : inputs[j].value;
            CHECK(fmi2SetReal(c, &inputs[j].vr, 1, &u), "fmi2SetReal(input)");
        }
        CHECK(fmi2DoStep(c, t, h, fmi2True), "fmi2DoStep");
        CHECK(fmi2GetReal(c, out_vr, n_out, y), "fmi2GetReal");
        printf("%.17g", t0 + (double)(k + 1) * h);
        for (size_t j = 0; j < n_out; j++) printf(",%.17g", y[j]);
        printf("\n");
    }
    CHECK(fmi2Terminate(c), "fmi2Terminate");
    fmi2FreeInstance(c);
    /* The library is not dlclose()d: pythonfmu's binary owns an embedded interpreter. */
    fflush(stdout);
    return 0;
}
