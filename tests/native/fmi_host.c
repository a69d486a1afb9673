/*
 * fmi_host: a minimal native FMI 2.0 co-simulation host (no Python in it), used by
 * tests/fmu/test_native_host.py to drive a pythonfmu FMU outside any Python process.
 *
 * It dlopen()s the binaries of one or more already-unzipped FMUs, resolves the FMI 2.0 functions,
 * instantiates one co-simulation instance of each, sets start values, initialises them, then for
 * k = 0..N-1 and each FMU in command-line order (Gauss-Seidel): sets its input(s), calls
 * fmi2DoStep(t_k, h) with t_k = t0 + k h (integer counter, never t += h) and reads its outputs;
 * with --jacobi every FMU first sets its inputs (the outputs of step k-1), then every FMU steps.
 * It prints the outputs of all FMUs as CSV on stdout: row 0 after initialisation, row k+1 after
 * step k. Numbers are printed with %.17g, which round-trips a double exactly. At the end every
 * instance is terminated and freed (in command-line order) and main returns 0.
 *
 * The FMI 2.0 types used are declared in fmi2_host.h beside this file (values from the FMI 2.0.x
 * standard headers, fmi2TypesPlatform.h / fmi2FunctionTypes.h), shared with ssp_host.c. The same
 * source builds for Windows (host_platform.h maps dlopen/dlsym to LoadLibraryExA/GetProcAddress):
 *   x86_64-w64-mingw32-gcc -std=c99 -O2 -ffp-contract=off -o fmi_host.exe fmi_host.c
 * (tests/native/test_win64.py runs it under Wine with the FMUs' binaries/win64 DLLs), and, with
 * -DUSMF_HOST_LINKED, into a host the FMUs' sources are linked into (`--so <MODEL>` then names a
 * linked model; tests/native/test_linked_sources.py).
 *
 * Usage:
 *   fmi_host [--libpython PATH] [--jacobi] --steps N --h H [--t0 T0]  FMU [FMU...]
 * where each FMU is (a new --so starts the next FMU; the options after it belong to it):
 *            --so BINARY.so --resources URI --guid GUID [--instance NAME]
 *            [--real VR=VALUE]... [--int VR=VALUE]...         start values (before initialisation)
 *            [--input VR=VALUE | --input VR@FILE | --input VR<J.NAME]...
 *                                                             input: a constant, one value per line
 *                                                             of FILE (N values; value k is applied
 *                                                             over [t_k, t_k+1)), or the output NAME
 *                                                             (an --out name) of FMU number J
 *                                                             (0-based), its latest value
 *            --out NAME=VR[,NAME=VR...]                       Real outputs to print
 * The global options may stand anywhere.
 *
 * --libpython PATH: dlopen(PATH, RTLD_NOW | RTLD_GLOBAL) before the FMU binary, so that the
 * Py* symbols the pythonfmu binary leaves undefined are found (an alternative to LD_PRELOAD).
 * --libpython-local PATH: the same with RTLD_LOCAL instead (shown by the tests not to work).
 *
 * Exit status: 0 ok; 2 usage error; 3 load error (dlopen/dlsym); 4 an FMI call failed.
 * Every error is one line on stderr naming the call; the FMU's log messages go to stderr too.
 */
#include "host_platform.h"   /* first: dlopen/dlsym: POSIX, or LoadLibraryExA/GetProcAddress on Windows */

#include <errno.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#define HOST_NAME "fmi_host"
#include "host_args.h"         /* usage_error, parse_ulong, parse_double, sym */

#include "fmi2_host.h"       /* the FMI 2.0 types, shared with ssp_host.c */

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
#define MAXF 8

typedef struct { fmi2ValueReference vr; double value; } RealSet;
typedef struct { fmi2ValueReference vr; int value; } IntSet;
typedef struct {
    fmi2ValueReference vr; double value; double *series; const char *file;
    int src; const char *src_name; size_t src_index;   /* src >= 0: linked to FMU src's output */
} Input;

typedef struct {
    const char *so, *resources, *guid, *instance;
    RealSet reals[MAXV]; size_t n_reals;
    IntSet ints[MAXV]; size_t n_ints;
    Input inputs[MAXV]; size_t n_inputs;
    char *out_names[MAXV]; fmi2ValueReference out_vr[MAXV]; size_t n_out;
    fmi2Real y[MAXV];
    void *lib;
    fmi2Component c;
    fmi2InstantiateTYPE Instantiate;
    fmi2SetupExperimentTYPE SetupExperiment;
    fmi2ComponentTYPE EnterInitializationMode, ExitInitializationMode, Terminate;
    fmi2SetRealTYPE SetReal;
    fmi2SetIntegerTYPE SetInteger;
    fmi2GetRealTYPE GetReal;
    fmi2DoStepTYPE DoStep;
    fmi2FreeInstanceTYPE FreeInstance;
} Fmu;

/* "VR=VALUE", "VR@FILE" or "VR<J.NAME": split at the first '=', '@' or '<' */
static char *split(char *arg, char *sep_out) {
    char *p = strpbrk(arg, "=@<");
    if (!p) usage_error("expected VR=VALUE (or VR@FILE, VR<J.NAME for an input), got %s", arg);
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
/* An FMI call of FMU m failed: end that instance as FMI 2.0 allows (nothing after fmi2Fatal). */
#define CHECK(m, call, what)                                                                    \
    do {                                                                                        \
        fmi2Status s_ = (call);                                                                 \
        if (s_ > fmi2Warning) {                                                                 \
            fprintf(stderr, "fmi_host: %s%s%s returned fmi2%s\n", n_fmus > 1 ? (m)->instance : "", \
                    n_fmus > 1 ? ": " : "", what, status_name(s_));                              \
            if (s_ != fmi2Fatal) { (m)->Terminate((m)->c); }                                    \
            if (s_ != fmi2Fatal) { (m)->FreeInstance((m)->c); }                                 \
            return 4;                                                                           \
        }                                                                                       \
    } while (0)

static Fmu fmus[MAXF];
static size_t n_fmus = 0;

int main(int argc, char **argv) {
    const char *libpython = NULL;
    int libpython_mode = RTLD_GLOBAL;
    unsigned long steps = 0;
    double h = 0.0, t0 = 0.0;
    int have_steps = 0, have_h = 0, jacobi = 0;
    Fmu *m = NULL;

    host_platform_init();
    for (int i = 1; i < argc; i++) {
        const char *opt = argv[i];
        if (!strcmp(opt, "--jacobi")) { jacobi = 1; continue; }
        if (i + 1 >= argc) usage_error("option %s needs a value", opt);
        char *val = argv[++i];
        char sep;
        if (!strcmp(opt, "--libpython")) { libpython = val; libpython_mode = RTLD_GLOBAL; }
        else if (!strcmp(opt, "--libpython-local")) { libpython = val; libpython_mode = RTLD_LOCAL; }
        else if (!strcmp(opt, "--steps")) { steps = parse_ulong(val, "--steps"); have_steps = 1; }
        else if (!strcmp(opt, "--h")) { h = parse_double(val, "--h"); have_h = 1; }
        else if (!strcmp(opt, "--t0")) t0 = parse_double(val, "--t0");
        else if (!strcmp(opt, "--so")) {
            if (n_fmus >= MAXF) usage_error("too many FMUs (--so)%s", "");
            m = &fmus[n_fmus++];
            m->so = val;
            m->instance = "native";
        }
        else if (!m) usage_error("option %s before the first --so", opt);
        else if (!strcmp(opt, "--resources")) m->resources = val;
        else if (!strcmp(opt, "--guid")) m->guid = val;
        else if (!strcmp(opt, "--instance")) m->instance = val;
        else if (!strcmp(opt, "--real") || !strcmp(opt, "--int") || !strcmp(opt, "--input")) {
            if (m->n_reals >= MAXV || m->n_ints >= MAXV || m->n_inputs >= MAXV) usage_error("too many %s", opt);
            char *rhs = split(val, &sep);
            fmi2ValueReference vr = (fmi2ValueReference)parse_ulong(val, "value reference");
            if (!strcmp(opt, "--input")) {
                Input *in = &m->inputs[m->n_inputs++];
                in->vr = vr;
                in->series = NULL;
                in->file = NULL;
                in->src = -1;
                if (sep == '@') in->file = rhs;
                else if (sep == '<') {
                    char *dot = strchr(rhs, '.');
                    if (!dot) usage_error("--input VR<J.NAME expected, got <%s", rhs);
                    *dot = '\0';
                    in->src = (int)parse_ulong(rhs, "--input source FMU number");
                    in->src_name = dot + 1;
                }
                else in->value = parse_double(rhs, "--input value");
            } else if (sep != '=') {
                usage_error("%s takes VR=VALUE", opt);
            } else if (!strcmp(opt, "--real")) {
                m->reals[m->n_reals].vr = vr; m->reals[m->n_reals++].value = parse_double(rhs, "--real value");
            } else {
                double v = parse_double(rhs, "--int value");
                if (v != (double)(int)v) usage_error("--int value is not an integer: %s", rhs);
                m->ints[m->n_ints].vr = vr; m->ints[m->n_ints++].value = (int)v;
            }
        } else if (!strcmp(opt, "--out")) {
            for (char *tok = strtok(val, ","); tok; tok = strtok(NULL, ",")) {
                if (m->n_out >= MAXV) usage_error("too many outputs%s", "");
                char *rhs = split(tok, &sep);
                m->out_names[m->n_out] = tok;
                m->out_vr[m->n_out++] = (fmi2ValueReference)parse_ulong(rhs, "output value reference");
            }
        } else usage_error("unknown option %s", opt);
    }
    if (n_fmus == 0) usage_error("--so, --resources and --guid are required%s", "");
    if (!have_steps || !have_h || !(h > 0.0)) usage_error("--steps N and --h H > 0 are required%s", "");
    for (size_t f = 0; f < n_fmus; f++) {
        m = &fmus[f];
        if (!m->resources || !m->guid) usage_error("--so, --resources and --guid are required%s", "");
        if (m->n_out == 0) usage_error("--out NAME=VR,... is required%s", "");
        for (size_t j = 0; j < m->n_inputs; j++) {
            Input *in = &m->inputs[j];
            if (in->file) in->series = read_series(in->file, steps);
            if (in->src >= 0) {
                if ((size_t)in->src >= n_fmus) usage_error("--input <J.NAME: no FMU number %s", in->src_name);
                Fmu *s = &fmus[in->src];
                size_t q = 0;
                while (q < s->n_out && strcmp(s->out_names[q], in->src_name)) q++;
                if (q == s->n_out) usage_error("--input <J.NAME: FMU J has no --out named %s", in->src_name);
                in->src_index = q;
            }
        }
    }

    /* Optional: load libpython (globally, unless --libpython-local) before the FMU binaries. */
    if (libpython && !dlopen(libpython, RTLD_NOW | libpython_mode)) {
        fprintf(stderr, "fmi_host: dlopen(%s) failed: %s\n", libpython, dlerror());
        return 3;
    }
    for (size_t f = 0; f < n_fmus; f++) {
        m = &fmus[f];
        m->lib = dlopen(m->so, RTLD_NOW | RTLD_LOCAL);
        if (!m->lib) {
            fprintf(stderr, "fmi_host: dlopen(%s) failed: %s\n", m->so, dlerror());
            return 3;
        }
        m->Instantiate = (fmi2InstantiateTYPE)sym(m->lib, "fmi2Instantiate");
        m->SetupExperiment = (fmi2SetupExperimentTYPE)sym(m->lib, "fmi2SetupExperiment");
        m->EnterInitializationMode = (fmi2ComponentTYPE)sym(m->lib, "fmi2EnterInitializationMode");
        m->ExitInitializationMode = (fmi2ComponentTYPE)sym(m->lib, "fmi2ExitInitializationMode");
        m->SetReal = (fmi2SetRealTYPE)sym(m->lib, "fmi2SetReal");
        m->SetInteger = (fmi2SetIntegerTYPE)sym(m->lib, "fmi2SetInteger");
        m->GetReal = (fmi2GetRealTYPE)sym(m->lib, "fmi2GetReal");
        m->DoStep = (fmi2DoStepTYPE)sym(m->lib, "fmi2DoStep");
        m->Terminate = (fmi2ComponentTYPE)sym(m->lib, "fmi2Terminate");
        m->FreeInstance = (fmi2FreeInstanceTYPE)sym(m->lib, "fmi2FreeInstance");
    }

    fmi2CallbackFunctions callbacks = {logger, alloc_memory, free, NULL, NULL};
    for (size_t f = 0; f < n_fmus; f++) {
        m = &fmus[f];
        m->c = m->Instantiate(m->instance, fmi2CoSimulation, m->guid, m->resources, &callbacks,
                              fmi2False, fmi2True);
        if (!m->c) {
            fprintf(stderr, "fmi_host: %s%sfmi2Instantiate returned NULL\n", n_fmus > 1 ? m->instance : "",
                    n_fmus > 1 ? ": " : "");
            return 4;
        }
        for (size_t j = 0; j < m->n_reals; j++) {
            char what[64];
            snprintf(what, sizeof what, "fmi2SetReal(vr %u)", m->reals[j].vr);
            CHECK(m, m->SetReal(m->c, &m->reals[j].vr, 1, &m->reals[j].value), what);
        }
        for (size_t j = 0; j < m->n_ints; j++) {
            char what[64];
            snprintf(what, sizeof what, "fmi2SetInteger(vr %u)", m->ints[j].vr);
            CHECK(m, m->SetInteger(m->c, &m->ints[j].vr, 1, &m->ints[j].value), what);
        }
        CHECK(m, m->SetupExperiment(m->c, fmi2False, 0.0, t0, fmi2False, 0.0), "fmi2SetupExperiment");
        CHECK(m, m->EnterInitializationMode(m->c), "fmi2EnterInitializationMode");
        CHECK(m, m->ExitInitializationMode(m->c), "fmi2ExitInitializationMode");
    }

    printf("t");
    for (size_t f = 0; f < n_fmus; f++)
        for (size_t j = 0; j < fmus[f].n_out; j++) printf(",%s", fmus[f].out_names[j]);
    printf("\n");
    printf("%.17g", t0);
    for (size_t f = 0; f < n_fmus; f++) {
        m = &fmus[f];
        CHECK(m, m->GetReal(m->c, m->out_vr, m->n_out, m->y), "fmi2GetReal");
        for (size_t j = 0; j < m->n_out; j++) printf(",%.17g", m->y[j]);
    }
    printf("\n");
    for (unsigned long k = 0; k < steps; k++) {
        double t = t0 + (double)k * h;
        for (size_t f = 0; f < n_fmus; f++) {   /* Jacobi: every FMU sets its inputs, then all step */
            m = &fmus[f];
            for (size_t j = 0; j < m->n_inputs; j++) {
                Input *in = &m->inputs[j];
                double u = in->src >= 0 ? fmus[in->src].y[in->src_index] : in->series ? in->series[k] : in->value;
                CHECK(m, m->SetReal(m->c, &in->vr, 1, &u), "fmi2SetReal(input)");
            }
            if (jacobi) continue;
            CHECK(m, m->DoStep(m->c, t, h, fmi2True), "fmi2DoStep");
            CHECK(m, m->GetReal(m->c, m->out_vr, m->n_out, m->y), "fmi2GetReal");
        }
        for (size_t f = 0; jacobi && f < n_fmus; f++) {
            m = &fmus[f];
            CHECK(m, m->DoStep(m->c, t, h, fmi2True), "fmi2DoStep");
            CHECK(m, m->GetReal(m->c, m->out_vr, m->n_out, m->y), "fmi2GetReal");
        }
        printf("%.17g", t0 + (double)(k + 1) * h);
        for (size_t f = 0; f < n_fmus; f++)
            for (size_t j = 0; j < fmus[f].n_out; j++) printf(",%.17g", fmus[f].y[j]);
        printf("\n");
    }
    for (size_t f = 0; f < n_fmus; f++) {
        m = &fmus[f];
        CHECK(m, m->Terminate(m->c), "fmi2Terminate");
        m->FreeInstance(m->c);
    }
    /* The libraries are not dlclose()d: pythonfmu's binary owns an embedded interpreter. */
    fflush(stdout);
    return 0;
}
