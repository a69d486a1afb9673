/*
 * state_fuzz.c: a corrupted or hostile FMU state must never hurt a native usmforce FMU (issue 22).
 *
 * Linked with one model's sources (sources/ of its native FMU) and built with
 * -fsanitize=address,undefined by tests/native/test_state_fuzz.py. It runs the model for a few
 * steps, serialises its state (the "base" bytes) and then feeds fmi2DeSerializeFMUstate with
 * variants of those bytes:
 * - every 4-byte field of the body overwritten with hostile int32 values, every 8-byte aligned
 *   field with hostile doubles (NaN, inf, huge, tiny, subnormal, -0.0);
 * - header damage (size field, GUID, a truncated buffer);
 * - random bodies behind a valid header, and the base body with a few random words;
 * - the serialised states of other models given with --foreign (their GUID, then ours patched in);
 * - every output (--output) forged in the value array: hostile doubles and values next to the base's
 *   (issue 33). The base state was made by the FMU, so its outputs are what its core computes: any
 *   other value must be refused (even the plant's noisy measured force, which its core holds).
 * The base state is taken after STEPS steps, or with --init in Initialization Mode after the outputs
 * were read (the preview).
 * A variant refused by fmi2DeSerializeFMUstate or fmi2SetFMUstate must leave the instance and the
 * FMU state it was asked to overwrite as they were; an accepted one is used (outputs read: every
 * one finite, steps from the last successful time, a serialise round trip must give the same bytes)
 * and the base state is restored after it. Any status other than fmi2OK or fmi2Error, or a broken promise, is a
 * "VIOLATION" line and exit status 1; the sanitizers end the process on the first memory or
 * undefined-behaviour error.
 *
 * usage: state_fuzz GUID OUT_STATE [--dump-only] [--init] [--param VR=VALUE]... [--input VR=VALUE]... [--read VR]...
 *                   [--output VR]... [--foreign FILE]...
 * (--read: the Real variables read from an accepted state; --output: those of them that are outputs;
 * --dump-only: write OUT_STATE, fuzz nothing)
 * writes the base serialised state to OUT_STATE; prints one line per class of variants:
 *   "<class> variants <n> refused <r> accepted <a>"
 * and one line per variant of the class "fields", "field <offset> <width> <refused: 1, accepted: 0>" (the
 * test names the field at each offset and requires a refusal in every field: test_state_fuzz.py)
 */
#include <math.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"

#define H 1e-3
#define STEPS 25
#define SER_HEADER 80
#define MAX_ARGS 64

static int violations = 0;

static void violation(const char *fmt, ...) {
    va_list ap;
    va_start(ap, fmt);
    printf("VIOLATION ");
    vprintf(fmt, ap);
    printf("\n");
    va_end(ap);
    violations++;
}

static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status, fmi2String category,
                   fmi2String message, ...) {
    (void)env; (void)name; (void)status; (void)category; (void)message;   /* reasons are tested elsewhere */
}

static const fmi2CallbackFunctions CALLBACKS = {logger, calloc, free, NULL, NULL};

typedef struct { fmi2ValueReference vr; double value; } Setting;
static Setting params[MAX_ARGS], inputs[MAX_ARGS];
static fmi2ValueReference reals[MAX_ARGS];   /* the Real variables an accepted state's use reads */
static fmi2ValueReference outs[MAX_ARGS];    /* those of them that are outputs */
static size_t n_params = 0, n_inputs = 0, n_reals = 0, n_outs = 0;

static void check_status(fmi2Status s, const char *what) {
    if (s != fmi2OK && s != fmi2Error) violation("%s returned status %d", what, (int)s);
}

/* the serialised state of the instance (malloc'ed; *n its size) */
static unsigned char *serialise(fmi2Component c, size_t *n) {
    fmi2FMUstate st = NULL;
    if (fmi2GetFMUstate(c, &st) != fmi2OK || fmi2SerializedFMUstateSize(c, st, n) != fmi2OK) {
        violation("fmi2GetFMUstate/fmi2SerializedFMUstateSize of a healthy instance failed");
        exit(1);
    }
    unsigned char *buf = malloc(*n);
    if (!buf || fmi2SerializeFMUstate(c, st, (fmi2Byte *)buf, *n) != fmi2OK) {
        violation("fmi2SerializeFMUstate of a healthy instance failed");
        exit(1);
    }
    fmi2FreeFMUstate(c, &st);
    return buf;
}

static int same_state(fmi2Component c, const unsigned char *expect, size_t n) {
    size_t m;
    unsigned char *now = serialise(c, &m);
    int same = m == n && memcmp(now, expect, n) == 0;
    free(now);
    return same;
}

static int state_bytes_equal(fmi2Component c, fmi2FMUstate st, const unsigned char *expect, size_t n) {
    size_t m;
    if (fmi2SerializedFMUstateSize(c, st, &m) != fmi2OK || m != n) return 0;
    unsigned char *buf = malloc(m);
    int same = buf && fmi2SerializeFMUstate(c, st, (fmi2Byte *)buf, m) == fmi2OK && memcmp(buf, expect, n) == 0;
    free(buf);
    return same;
}

/* the outputs of an accepted state, read at once: no NaN or infinity is ever given with fmi2OK (issue 33) */
static void outputs_finite(fmi2Component c, const char *label, long where) {
    fmi2Real v[MAX_ARGS];
    fmi2Status s = fmi2GetReal(c, outs, n_outs, v);
    check_status(s, "fmi2GetReal");
    for (size_t i = 0; s == fmi2OK && i < n_outs; i++)
        if (!isfinite(v[i])) violation("%s %ld: an accepted state gives output %u = %g with fmi2OK", label, where, outs[i], v[i]);
}

/* use an accepted state: read every Real, step from the last successful time, round trip */
static void exercise(fmi2Component c) {
    fmi2Real v[MAX_ARGS];
    check_status(fmi2GetReal(c, reals, n_reals, v), "fmi2GetReal");
    for (int k = 0; k < 3; k++) {
        fmi2Real t = 0.0;
        check_status(fmi2GetRealStatus(c, fmi2LastSuccessfulTime, &t), "fmi2GetRealStatus");
        for (size_t i = 0; i < n_inputs; i++) fmi2SetReal(c, &inputs[i].vr, 1, &inputs[i].value);
        check_status(fmi2DoStep(c, t, H, fmi2True), "fmi2DoStep");
    }
    check_status(fmi2SetupExperiment(c, fmi2False, 0.0, 0.0, fmi2False, 0.0), "fmi2SetupExperiment");
    check_status(fmi2EnterInitializationMode(c), "fmi2EnterInitializationMode");
    check_status(fmi2GetReal(c, reals, n_reals, v), "fmi2GetReal");
    check_status(fmi2ExitInitializationMode(c), "fmi2ExitInitializationMode");
    check_status(fmi2GetReal(c, reals, n_reals, v), "fmi2GetReal");
}

typedef struct { const char *name; size_t variants, refused, accepted; } Tally;

/* one variant: deserialise it over `probe` (a copy of the base state), set it, use it, restore */
static void try_variant(fmi2Component c, fmi2FMUstate base_state, fmi2FMUstate *probe, const unsigned char *base,
                        size_t base_n, const unsigned char *buf, size_t n, Tally *t,
                        const char *label, long where) {
    t->variants++;
    fmi2FMUstate st = *probe;
    fmi2Status s = fmi2DeSerializeFMUstate(c, (const fmi2Byte *)buf, n, &st);
    check_status(s, "fmi2DeSerializeFMUstate");
    if (s != fmi2OK) {
        t->refused++;
        if (st != *probe || !state_bytes_equal(c, *probe, base, base_n))
            violation("%s %ld: a refused fmi2DeSerializeFMUstate changed the state it was to overwrite", label, where);
        if (!same_state(c, base, base_n))
            violation("%s %ld: a refused fmi2DeSerializeFMUstate changed the instance", label, where);
        return;
    }
    *probe = st;
    s = fmi2SetFMUstate(c, st);
    check_status(s, "fmi2SetFMUstate");
    if (s != fmi2OK) {
        t->refused++;
        if (!same_state(c, base, base_n)) violation("%s %ld: a refused fmi2SetFMUstate changed the instance", label, where);
    } else {
        t->accepted++;
        if (!same_state(c, buf, n)) violation("%s %ld: an accepted state does not serialise to its bytes", label, where);
        outputs_finite(c, label, where);
        exercise(c);
        if (fmi2SetFMUstate(c, base_state) != fmi2OK || !same_state(c, base, base_n))
            violation("%s %ld: the base state could not be restored", label, where);
    }
    /* the probe goes back to the base state for the next variant */
    if (fmi2DeSerializeFMUstate(c, (const fmi2Byte *)base, base_n, probe) != fmi2OK)
        violation("%s %ld: the base state does not deserialise", label, where);
}

static void report(const Tally *t) {
    printf("%s variants %zu refused %zu accepted %zu\n", t->name, t->variants, t->refused, t->accepted);
}

static unsigned char *read_file(const char *path, size_t *n) {
    FILE *f = fopen(path, "rb");
    if (!f) { perror(path); exit(2); }
    fseek(f, 0, SEEK_END);
    long len = ftell(f);
    fseek(f, 0, SEEK_SET);
    unsigned char *buf = malloc(len > 0 ? (size_t)len : 1);
    if (!buf || fread(buf, 1, (size_t)len, f) != (size_t)len) { perror(path); exit(2); }
    fclose(f);
    *n = (size_t)len;
    return buf;
}

static uint64_t rng_state = 0x9e3779b97f4a7c15u;
static uint32_t rnd(void) {   /* xorshift64*: a fixed sequence, so every run fuzzes the same variants */
    rng_state ^= rng_state >> 12;
    rng_state ^= rng_state << 25;
    rng_state ^= rng_state >> 27;
    return (uint32_t)((rng_state * 2685821657736338717u) >> 32);
}

static int parse_setting(const char *s, Setting *out) {
    char *end;
    unsigned long vr = strtoul(s, &end, 10);
    if (*end != '=') return 0;
    out->vr = (fmi2ValueReference)vr;
    out->value = strtod(end + 1, &end);
    return *end == '\0';
}

int main(int argc, char **argv) {
    if (argc < 3) {
        fprintf(stderr, "usage: state_fuzz GUID OUT_STATE [--dump-only] [--init] [--param VR=VALUE]... "
                        "[--input VR=VALUE]... [--read VR]... [--output VR]... [--foreign FILE]...\n");
        return 2;
    }
    const char *guid = argv[1], *out = argv[2];
    const char *foreign[MAX_ARGS];
    size_t n_foreign = 0;
    int dump_only = 0, base_in_init = 0;
    for (int i = 3; i < argc; i += 2) {
        int ok = 1;
        if (!strcmp(argv[i], "--dump-only")) { dump_only = 1; i--; continue; }
        if (!strcmp(argv[i], "--init")) { base_in_init = 1; i--; continue; }
        if (i + 1 >= argc) { fprintf(stderr, "state_fuzz: %s needs a value\n", argv[i]); return 2; }
        if (!strcmp(argv[i], "--param") && n_params < MAX_ARGS) ok = parse_setting(argv[i + 1], &params[n_params++]);
        else if (!strcmp(argv[i], "--input") && n_inputs < MAX_ARGS) ok = parse_setting(argv[i + 1], &inputs[n_inputs++]);
        else if (!strcmp(argv[i], "--read") && n_reals < MAX_ARGS) reals[n_reals++] = (fmi2ValueReference)atol(argv[i + 1]);
        else if (!strcmp(argv[i], "--output") && n_outs < MAX_ARGS) outs[n_outs++] = (fmi2ValueReference)atol(argv[i + 1]);
        else if (!strcmp(argv[i], "--foreign") && n_foreign < MAX_ARGS) foreign[n_foreign++] = argv[i + 1];
        else ok = 0;
        if (!ok) { fprintf(stderr, "state_fuzz: bad argument %s %s\n", argv[i], argv[i + 1]); return 2; }
    }

    /* the base: a healthy run of STEPS steps, or (--init) Initialization Mode after the outputs were read */
    fmi2Component c = fmi2Instantiate("fuzz", fmi2CoSimulation, guid, "", &CALLBACKS, fmi2False, fmi2False);
    if (!c) { fprintf(stderr, "state_fuzz: fmi2Instantiate failed (GUID %s)\n", guid); return 2; }
    for (size_t i = 0; i < n_params; i++)
        if (fmi2SetReal(c, &params[i].vr, 1, &params[i].value) != fmi2OK) {
            fmi2Integer iv = (fmi2Integer)params[i].value;
            if (fmi2SetInteger(c, &params[i].vr, 1, &iv) != fmi2OK) {
                fprintf(stderr, "state_fuzz: setting value reference %u failed\n", params[i].vr);
                return 2;
            }
        }
    fmi2Real read[MAX_ARGS];
    if (fmi2SetupExperiment(c, fmi2False, 0.0, 0.0, fmi2False, 0.0) != fmi2OK || fmi2EnterInitializationMode(c) != fmi2OK
        || (base_in_init && fmi2GetReal(c, reals, n_reals, read) != fmi2OK)
        || (!base_in_init && fmi2ExitInitializationMode(c) != fmi2OK)) {
        fprintf(stderr, "state_fuzz: initialisation failed\n");
        return 2;
    }
    for (int k = 0; !base_in_init && k < STEPS; k++) {
        for (size_t i = 0; i < n_inputs; i++) fmi2SetReal(c, &inputs[i].vr, 1, &inputs[i].value);
        if (fmi2DoStep(c, k * H, H, fmi2True) != fmi2OK) { fprintf(stderr, "state_fuzz: step %d failed\n", k); return 2; }
    }
    if (fmi2GetReal(c, reals, n_reals, read) != fmi2OK) { fprintf(stderr, "state_fuzz: fmi2GetReal failed\n"); return 2; }
    size_t base_n;
    unsigned char *base = serialise(c, &base_n);
    FILE *f = fopen(out, "wb");
    if (!f || fwrite(base, 1, base_n, f) != base_n || fclose(f)) { perror(out); return 2; }
    if (dump_only) { fmi2FreeInstance(c); free(base); return 0; }
    fmi2FMUstate base_state = NULL, probe = NULL;
    if (fmi2GetFMUstate(c, &base_state) != fmi2OK || fmi2GetFMUstate(c, &probe) != fmi2OK) return 2;
    unsigned char *buf = malloc(base_n);

    /* every 4-byte field: hostile int32 values; every 8-byte aligned field: hostile doubles */
    static const int32_t INTS[] = {0, 1, -1, 2, 4, 7, 624, 625, 1000000, -1000000, INT32_MIN, INT32_MAX};
    static const double DOUBLES[] = {NAN, INFINITY, -INFINITY, 1e6, -1e6, 1e308, 1e-300, 5e-324, -0.0};
    Tally fields = {"fields", 0, 0, 0};
    for (size_t off = SER_HEADER; off + 4 <= base_n; off += 4) {
        for (size_t k = 0; k < sizeof INTS / sizeof INTS[0]; k++) {
            memcpy(buf, base, base_n);
            memcpy(buf + off, &INTS[k], 4);
            if (memcmp(buf, base, base_n) == 0) continue;
            size_t refused = fields.refused;
            try_variant(c, base_state, &probe, base, base_n, buf, base_n, &fields, "int32 at", (long)off);
            printf("field %zu 4 %d\n", off, fields.refused != refused);
        }
        if ((off - SER_HEADER) % 8 == 0 && off + 8 <= base_n)
            for (size_t k = 0; k < sizeof DOUBLES / sizeof DOUBLES[0]; k++) {
                memcpy(buf, base, base_n);
                memcpy(buf + off, &DOUBLES[k], 8);
                if (memcmp(buf, base, base_n) == 0) continue;
                size_t refused = fields.refused;
                try_variant(c, base_state, &probe, base, base_n, buf, base_n, &fields, "double at", (long)off);
                printf("field %zu 8 %d\n", off, fields.refused != refused);
            }
    }
    report(&fields);

    /* the mode field (the first int of the body) with every hostile value: each must be refused */
    Tally mode = {"mode", 0, 0, 0};
    for (size_t k = 0; k < sizeof INTS / sizeof INTS[0]; k++) {
        if (INTS[k] >= 0 && INTS[k] <= 3) continue;
        memcpy(buf, base, base_n);
        memcpy(buf + SER_HEADER, &INTS[k], 4);
        try_variant(c, base_state, &probe, base, base_n, buf, base_n, &mode, "mode", (long)INTS[k]);
    }
    report(&mode);

    /* the header: the size field, the GUID, truncated buffers */
    Tally header = {"header", 0, 0, 0};
    for (size_t off = 0; off < SER_HEADER; off += 4) {
        memcpy(buf, base, base_n);
        buf[off] ^= 0x5a;
        try_variant(c, base_state, &probe, base, base_n, buf, base_n, &header, "header byte", (long)off);
    }
    for (size_t cut = 1; cut <= base_n; cut = cut < 64 ? cut + 1 : cut * 2) {
        try_variant(c, base_state, &probe, base, base_n, base, base_n - cut, &header, "truncated by", (long)cut);
    }
    report(&header);

    /* random bodies behind the valid header; the base body with 1-4 random words */
    Tally random_bodies = {"random_bodies", 0, 0, 0}, random_words = {"random_words", 0, 0, 0};
    for (int k = 0; k < 300; k++) {
        memcpy(buf, base, SER_HEADER);
        for (size_t i = SER_HEADER; i < base_n; i++) buf[i] = (unsigned char)rnd();
        try_variant(c, base_state, &probe, base, base_n, buf, base_n, &random_bodies, "random body", k);
    }
    size_t words = (base_n - SER_HEADER) / 4;
    for (int k = 0; k < 3000; k++) {
        memcpy(buf, base, base_n);
        for (uint32_t j = 0, m = 1 + rnd() % 4; j < m; j++) {
            uint32_t w = rnd();
            memcpy(buf + SER_HEADER + 4 * (rnd() % words), &w, 4);
        }
        try_variant(c, base_state, &probe, base, base_n, buf, base_n, &random_words, "random words", k);
    }
    report(&random_bodies);
    report(&random_words);

    /* every output forged: where the value array is in the body is found from the values read (value
       reference = index, 8 bytes each), not from the FMU's layout */
    size_t values_at = 0;
    fmi2ValueReference top = 0;
    for (size_t i = 0; i < n_reals; i++) if (reals[i] > top) top = reals[i];
    for (size_t o = SER_HEADER; !values_at && o + 8 * ((size_t)top + 1) <= base_n; o += 8) {
        size_t i = 0;
        while (i < n_reals && memcmp(base + o + 8 * reals[i], &read[i], 8) == 0) i++;
        if (i == n_reals) values_at = o;
    }
    if (n_outs && !values_at) { fprintf(stderr, "state_fuzz: the values read are not in the state\n"); return 2; }
    Tally forged = {"outputs", 0, 0, 0};
    for (size_t i = 0; i < n_outs; i++) {
        size_t off = values_at + 8 * outs[i];
        double was;
        memcpy(&was, base + off, 8);
        const double near[] = {nextafter(was, INFINITY), nextafter(was, -INFINITY), was * (1 + 1e-9), was + 1e-3,
                               was - 1.0, 0.0, 2.0 * was};
        for (size_t k = 0; k < sizeof DOUBLES / sizeof DOUBLES[0] + sizeof near / sizeof near[0]; k++) {
            double forge = k < sizeof DOUBLES / sizeof DOUBLES[0] ? DOUBLES[k] : near[k - sizeof DOUBLES / sizeof DOUBLES[0]];
            memcpy(buf, base, base_n);
            memcpy(buf + off, &forge, 8);
            if (memcmp(buf, base, base_n) == 0) continue;
            size_t accepted = forged.accepted;
            try_variant(c, base_state, &probe, base, base_n, buf, base_n, &forged, "output", (long)outs[i]);
            if (forged.accepted != accepted)
                violation("output %u: forged to %.17g (the FMU's is %.17g), accepted", outs[i], forge, was);
        }
    }
    report(&forged);

    /* other models' states: as they are (their GUID), then with this model's GUID and size patched in */
    Tally as_is = {"foreign_as_is", 0, 0, 0}, patched_tally = {"foreign_patched", 0, 0, 0};
    for (size_t i = 0; i < n_foreign; i++) {
        size_t fn;
        unsigned char *fbuf = read_file(foreign[i], &fn);
        try_variant(c, base_state, &probe, base, base_n, fbuf, fn, &as_is, "foreign as is", (long)i);
        unsigned char *patched = calloc(1, base_n);
        memcpy(patched, base, SER_HEADER);
        memcpy(patched + SER_HEADER, fbuf + SER_HEADER, (fn < base_n ? fn : base_n) - SER_HEADER);
        try_variant(c, base_state, &probe, base, base_n, patched, base_n, &patched_tally, "foreign patched", (long)i);
        free(patched);
        free(fbuf);
    }
    report(&as_is);
    report(&patched_tally);

    fmi2FreeFMUstate(c, &base_state);
    fmi2FreeFMUstate(c, &probe);
    fmi2FreeInstance(c);
    free(buf);
    free(base);
    return violations ? 1 : 0;
}
