/*
 * fmi3_host: a minimal FMI 3.0 co-simulation host in C (no Python), the FMI 3.0 twin of fmi_host.c:
 * used by tests/native/test_fmi3.py to run the paper loop on the FMI 3.0 FMUs' binaries of another
 * platform (aarch64-linux under qemu-user) and of this one, and compare the rows.
 *
 * It dlopen()s the binaries of already-unzipped FMUs, resolves the FMI 3.0 functions, instantiates
 * one co-simulation instance of each (no event mode, no early return), sets start values,
 * initialises them (fmi3EnterInitializationMode with the start time t0, fmi3ExitInitializationMode),
 * then for k = 0..N-1 and each FMU in command-line order (Gauss-Seidel): sets its inputs, calls
 * fmi3DoStep(t_k, h) with t_k = t0 + k h (integer counter) and reads its outputs; with --jacobi every
 * FMU first sets its inputs (the outputs of step k-1), then every FMU steps. It prints the outputs
 * of all FMUs as CSV on stdout (%.17g: a double round-trips): row 0 after initialisation, row k+1
 * after step k; then terminates and frees every instance.
 *
 * The FMI 3.0 types are the standard's headers (fmu_runtime/c/fmi3/fmi3FunctionTypes.h). One
 * source for every platform (host_platform.h maps dlopen/dlsym on Windows), e.g.
 *   gcc -std=c99 -O2 -ffp-contract=off -I fmu_runtime/c/fmi3 -o fmi3_host fmi3_host.c -ldl
 *   aarch64-linux-gnu-gcc (the same flags) -o fmi3_host_aarch64 ...
 *
 * Usage:
 *   fmi3_host [--jacobi] --steps N --h H [--t0 T0]  FMU [FMU...]
 * where each FMU is (a new --so starts the next FMU; the options after it belong to it):
 *            --so BINARY --token INSTANTIATION_TOKEN [--instance NAME]
 *            [--real VR=VALUE]... [--int VR=VALUE]...    start values (Float64, Int32)
 *            [--input VR=VALUE | --input VR<J.NAME]...    input: a constant, or the output NAME
 *                                                        (an --out name) of FMU number J (0-based)
 *            --out NAME=VR[,NAME=VR...]                  Float64 outputs to print
 *
 * Exit status: 0 ok; 2 usage error; 3 load error (dlopen/dlsym); 4 an FMI call failed. Every
 * error is one line on stderr naming the call; the FMUs' log messages go to stderr too.
 */
#include "host_platform.h"       /* first: its feature macro; dlopen/dlsym (POSIX) or LoadLibraryExA (Windows) */
#include <errno.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#define HOST_NAME "fmi3_host"
#include "host_args.h"         /* usage_error, parse_ulong, parse_double, sym */

#include "fmi3FunctionTypes.h"   /* the FMI 3.0 standard's types */

static const char *STATUS[] = {"OK", "Warning", "Discard", "Error", "Fatal"};

static const char *status_name(fmi3Status s) { return (s >= fmi3OK && s <= fmi3Fatal) ? STATUS[s] : "?"; }

static void logger(fmi3InstanceEnvironment env, fmi3Status status, fmi3String category, fmi3String message) {
    fprintf(stderr, "[fmu %s] %s %s: %s\n", env ? (const char *)env : "?", status_name(status),
            category ? category : "", message ? message : "");
}

#define MAXV 256
#define MAXF 8

typedef struct { fmi3ValueReference vr; double value; } RealSet;
typedef struct { fmi3ValueReference vr; fmi3Int32 value; } IntSet;
typedef struct { fmi3ValueReference vr; double value; int src; const char *src_name; size_t src_index; } Input;

typedef struct {
    const char *so, *token, *instance;
    RealSet reals[MAXV]; size_t n_reals;
    IntSet ints[MAXV]; size_t n_ints;
    Input inputs[MAXV]; size_t n_inputs;
    char *out_names[MAXV]; fmi3ValueReference out_vr[MAXV]; size_t n_out;
    fmi3Float64 y[MAXV];
    void *lib;
    fmi3Instance c;
    fmi3InstantiateCoSimulationTYPE *Instantiate;
    fmi3EnterInitializationModeTYPE *EnterInitializationMode;
    fmi3ExitInitializationModeTYPE *ExitInitializationMode;
    fmi3TerminateTYPE *Terminate;
    fmi3SetFloat64TYPE *SetFloat64;
    fmi3SetInt32TYPE *SetInt32;
    fmi3GetFloat64TYPE *GetFloat64;
    fmi3DoStepTYPE *DoStep;
    fmi3FreeInstanceTYPE *FreeInstance;
} Fmu;

/* "VR=VALUE" or "VR<J.NAME": split at the first '=' or '<' */
static char *split(char *arg, char *sep_out) {
    char *p = strpbrk(arg, "=<");
    if (!p) usage_error("expected VR=VALUE (or VR<J.NAME for an input), got %s", arg);
    *sep_out = *p;
    *p = '\0';
    return p + 1;
}

static Fmu fmus[MAXF];
static size_t n_fmus = 0;

/* An FMI call of FMU m failed: end that instance as FMI 3.0 allows (nothing after fmi3Fatal). */
#define CHECK(m, call, what)                                                                      \
    do {                                                                                          \
        fmi3Status s_ = (call);                                                                   \
        if (s_ > fmi3Warning) {                                                                   \
            fprintf(stderr, "fmi3_host: %s: %s returned fmi3%s\n", (m)->instance, what, status_name(s_)); \
            if (s_ != fmi3Fatal) (m)->FreeInstance((m)->c);                                       \
            return 4;                                                                             \
        }                                                                                         \
    } while (0)

static int step(Fmu *m, double t, double h) {
    fmi3Boolean event = fmi3False, terminate = fmi3False, early = fmi3False;
    fmi3Float64 last = 0.0;
    CHECK(m, m->DoStep(m->c, t, h, fmi3True, &event, &terminate, &early, &last), "fmi3DoStep");
    if (event || terminate || early || last != t + h) {
        fprintf(stderr, "fmi3_host: %s: fmi3DoStep(%.17g, %.17g) reported event %d, terminate %d, early return %d, "
                "last successful time %.17g\n", m->instance, t, h, event, terminate, early, last);
        return 4;
    }
    CHECK(m, m->GetFloat64(m->c, m->out_vr, m->n_out, m->y, m->n_out), "fmi3GetFloat64");
    return 0;
}

int main(int argc, char **argv) {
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
        if (!strcmp(opt, "--steps")) { steps = parse_ulong(val, "--steps"); have_steps = 1; }
        else if (!strcmp(opt, "--h")) { h = parse_double(val, "--h"); have_h = 1; }
        else if (!strcmp(opt, "--t0")) t0 = parse_double(val, "--t0");
        else if (!strcmp(opt, "--so")) {
            if (n_fmus >= MAXF) usage_error("too many FMUs (--so)%s", "");
            m = &fmus[n_fmus++];
            m->so = val;
            m->instance = "native";
        }
        else if (!m) usage_error("option %s before the first --so", opt);
        else if (!strcmp(opt, "--token")) m->token = val;
        else if (!strcmp(opt, "--instance")) m->instance = val;
        else if (!strcmp(opt, "--real") || !strcmp(opt, "--int") || !strcmp(opt, "--input")) {
            if (m->n_reals >= MAXV || m->n_ints >= MAXV || m->n_inputs >= MAXV) usage_error("too many %s", opt);
            char *rhs = split(val, &sep);
            fmi3ValueReference vr = (fmi3ValueReference)parse_ulong(val, "value reference");
            if (!strcmp(opt, "--input")) {
                Input *in = &m->inputs[m->n_inputs++];
                in->vr = vr;
                in->src = -1;
                if (sep == '<') {
                    char *dot = strchr(rhs, '.');
                    if (!dot) usage_error("--input VR<J.NAME expected, got <%s", rhs);
                    *dot = '\0';
                    in->src = (int)parse_ulong(rhs, "--input source FMU number");
                    in->src_name = dot + 1;
                } else in->value = parse_double(rhs, "--input value");
            } else if (sep != '=') {
                usage_error("%s takes VR=VALUE", opt);
            } else if (!strcmp(opt, "--real")) {
                m->reals[m->n_reals].vr = vr; m->reals[m->n_reals++].value = parse_double(rhs, "--real value");
            } else {
                double v = parse_double(rhs, "--int value");
                if (v != (double)(fmi3Int32)v) usage_error("--int value is not an integer: %s", rhs);
                m->ints[m->n_ints].vr = vr; m->ints[m->n_ints++].value = (fmi3Int32)v;
            }
        } else if (!strcmp(opt, "--out")) {
            for (char *tok = strtok(val, ","); tok; tok = strtok(NULL, ",")) {
                if (m->n_out >= MAXV) usage_error("too many outputs%s", "");
                char *rhs = split(tok, &sep);
                m->out_names[m->n_out] = tok;
                m->out_vr[m->n_out++] = (fmi3ValueReference)parse_ulong(rhs, "output value reference");
            }
        } else usage_error("unknown option %s", opt);
    }
    if (n_fmus == 0) usage_error("--so and --token are required%s", "");
    if (!have_steps || !have_h || !(h > 0.0)) usage_error("--steps N and --h H > 0 are required%s", "");
    for (size_t f = 0; f < n_fmus; f++) {
        m = &fmus[f];
        if (!m->token) usage_error("--so and --token are required%s", "");
        if (m->n_out == 0) usage_error("--out NAME=VR,... is required%s", "");
        for (size_t j = 0; j < m->n_inputs; j++) {
            Input *in = &m->inputs[j];
            if (in->src < 0) continue;
            if ((size_t)in->src >= n_fmus) usage_error("--input <J.NAME: no FMU number %s", in->src_name);
            Fmu *s = &fmus[in->src];
            size_t q = 0;
            while (q < s->n_out && strcmp(s->out_names[q], in->src_name)) q++;
            if (q == s->n_out) usage_error("--input <J.NAME: FMU J has no --out named %s", in->src_name);
            in->src_index = q;
        }
    }

    for (size_t f = 0; f < n_fmus; f++) {
        m = &fmus[f];
        m->lib = dlopen(m->so, RTLD_NOW | RTLD_LOCAL);
        if (!m->lib) {
            fprintf(stderr, "fmi3_host: dlopen(%s) failed: %s\n", m->so, dlerror());
            return 3;
        }
        m->Instantiate = (fmi3InstantiateCoSimulationTYPE *)sym(m->lib, "fmi3InstantiateCoSimulation");
        m->EnterInitializationMode = (fmi3EnterInitializationModeTYPE *)sym(m->lib, "fmi3EnterInitializationMode");
        m->ExitInitializationMode = (fmi3ExitInitializationModeTYPE *)sym(m->lib, "fmi3ExitInitializationMode");
        m->SetFloat64 = (fmi3SetFloat64TYPE *)sym(m->lib, "fmi3SetFloat64");
        m->SetInt32 = (fmi3SetInt32TYPE *)sym(m->lib, "fmi3SetInt32");
        m->GetFloat64 = (fmi3GetFloat64TYPE *)sym(m->lib, "fmi3GetFloat64");
        m->DoStep = (fmi3DoStepTYPE *)sym(m->lib, "fmi3DoStep");
        m->Terminate = (fmi3TerminateTYPE *)sym(m->lib, "fmi3Terminate");
        m->FreeInstance = (fmi3FreeInstanceTYPE *)sym(m->lib, "fmi3FreeInstance");
    }

    for (size_t f = 0; f < n_fmus; f++) {
        m = &fmus[f];
        m->c = m->Instantiate(m->instance, m->token, NULL, fmi3False, fmi3True, fmi3False, fmi3False, NULL, 0,
                              (fmi3InstanceEnvironment)m->instance, logger, NULL);
        if (!m->c) {
            fprintf(stderr, "fmi3_host: %s: fmi3InstantiateCoSimulation returned NULL\n", m->instance);
            return 4;
        }
        for (size_t j = 0; j < m->n_reals; j++)
            CHECK(m, m->SetFloat64(m->c, &m->reals[j].vr, 1, &m->reals[j].value, 1), "fmi3SetFloat64");
        for (size_t j = 0; j < m->n_ints; j++)
            CHECK(m, m->SetInt32(m->c, &m->ints[j].vr, 1, &m->ints[j].value, 1), "fmi3SetInt32");
        CHECK(m, m->EnterInitializationMode(m->c, fmi3False, 0.0, t0, fmi3False, 0.0), "fmi3EnterInitializationMode");
        CHECK(m, m->ExitInitializationMode(m->c), "fmi3ExitInitializationMode");
    }

    printf("t");
    for (size_t f = 0; f < n_fmus; f++)
        for (size_t j = 0; j < fmus[f].n_out; j++) printf(",%s", fmus[f].out_names[j]);
    printf("\n%.17g", t0);
    for (size_t f = 0; f < n_fmus; f++) {
        m = &fmus[f];
        CHECK(m, m->GetFloat64(m->c, m->out_vr, m->n_out, m->y, m->n_out), "fmi3GetFloat64");
        for (size_t j = 0; j < m->n_out; j++) printf(",%.17g", m->y[j]);
    }
    printf("\n");
    for (unsigned long k = 0; k < steps; k++) {
        double t = t0 + (double)k * h;
        for (size_t f = 0; f < n_fmus; f++) {   /* Jacobi: every FMU sets its inputs, then all step */
            m = &fmus[f];
            for (size_t j = 0; j < m->n_inputs; j++) {
                Input *in = &m->inputs[j];
                double u = in->src >= 0 ? fmus[in->src].y[in->src_index] : in->value;
                CHECK(m, m->SetFloat64(m->c, &in->vr, 1, &u, 1), "fmi3SetFloat64(input)");
            }
            if (!jacobi && step(m, t, h)) return 4;
        }
        for (size_t f = 0; jacobi && f < n_fmus; f++)
            if (step(&fmus[f], t, h)) return 4;
        printf("%.17g", t0 + (double)(k + 1) * h);
        for (size_t f = 0; f < n_fmus; f++)
            for (size_t j = 0; j < fmus[f].n_out; j++) printf(",%.17g", fmus[f].y[j]);
        printf("\n");
    }
    for (size_t f = 0; f < n_fmus; f++) {
        m = &fmus[f];
        CHECK(m, m->Terminate(m->c), "fmi3Terminate");
        m->FreeInstance(m->c);
    }
    fflush(stdout);
    return 0;
}
