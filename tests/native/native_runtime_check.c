/*
 * native_runtime_check: drives the Python-equal helpers of fmu_runtime/c/ for
 * tests/native/test_native_fmus.py, which compares every answer with Python's own.
 *
 * One command per line on stdin, one answer line on stdout (doubles as 16 hex digits of their bits):
 *   sha HEX                 -> the SHA-512 of the bytes HEX, in hex
 *   seed HEX N              -> random.Random(bytes HEX): N random(), then N gauss(0, 1), then N
 *                              uniform(0.2, 1.0), space separated
 *   fmt BITS                -> repr(x) and format(x, ".6g"), separated by one space
 *   pow BITS BITS           -> x ** y and the Python exception type ("-" for none)
 *   round BITS              -> round(x) as a float and the exception type
 *   exp BITS | sin BITS     -> math.exp(x) / math.sin(x) and the exception type
 *   fmod BITS BITS          -> math.fmod(x, y) and the exception type
 */
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "usmf_pyfmt.h"
#include "usmf_pymath.h"
#include "usmf_random.h"

static double bits_to_double(const char *hex) {
    uint64_t u = strtoull(hex, NULL, 16);
    double x;
    memcpy(&x, &u, sizeof x);
    return x;
}

static void print_double(double x) {
    uint64_t u;
    memcpy(&u, &x, sizeof u);
    printf("%016llx", (unsigned long long)u);
}

static size_t unhex(const char *hex, unsigned char *out) {
    size_t n = 0;
    if (!strcmp(hex, "-")) return 0;   /* the empty byte string */
    for (; hex[0] && hex[1]; hex += 2) {
        unsigned v;
        sscanf(hex, "%2x", &v);
        out[n++] = (unsigned char)v;
    }
    return n;
}

static void result(double x, const usmf_PyError *e) {
    print_double(x);
    printf(" %s\n", e->type ? e->type : "-");
}

int main(void) {
    static char line[8192];
    static unsigned char bytes[4096];
    char cmd[16], a[4096], b[64];
    while (fgets(line, sizeof line, stdin)) {
        usmf_PyError e = {NULL, NULL};
        int n = 0;
        if (sscanf(line, "%15s", cmd) != 1) continue;
        if (!strcmp(cmd, "sha") && sscanf(line, "%*s %4095s", a) == 1) {
            unsigned char d[64];
            usmf_sha512(bytes, unhex(a, bytes), d);
            for (int i = 0; i < 64; i++) printf("%02x", d[i]);
            printf("\n");
        } else if (!strcmp(cmd, "seed") && sscanf(line, "%*s %4095s %d", a, &n) == 2) {
            usmf_PyRandom r;
            usmf_pyrandom_seed_bytes(&r, bytes, unhex(a, bytes));
            for (int i = 0; i < n; i++) { print_double(usmf_pyrandom_random(&r)); printf(" "); }
            for (int i = 0; i < n; i++) { print_double(usmf_pyrandom_gauss(&r, 0.0, 1.0)); printf(" "); }
            for (int i = 0; i < n; i++) { print_double(usmf_pyrandom_uniform(&r, 0.2, 1.0)); printf(i + 1 < n ? " " : ""); }
            printf("\n");
        } else if (!strcmp(cmd, "fmt") && sscanf(line, "%*s %4095s", a) == 1) {
            char r1[USMF_NUM_LEN], r2[USMF_NUM_LEN];
            double x = bits_to_double(a);
            printf("%s %s\n", usmf_repr(x, r1, sizeof r1), usmf_fmt_g(x, 6, r2, sizeof r2));
        } else if (!strcmp(cmd, "pow") && sscanf(line, "%*s %4095s %63s", a, b) == 2) {
            double x = usmf_py_pow(bits_to_double(a), bits_to_double(b), &e);
            result(x, &e);
        } else if (!strcmp(cmd, "round") && sscanf(line, "%*s %4095s", a) == 1) {
            double x = usmf_py_round(bits_to_double(a), &e);
            result(x, &e);
        } else if (!strcmp(cmd, "exp") && sscanf(line, "%*s %4095s", a) == 1) {
            double x = usmf_py_exp(bits_to_double(a), &e);
            result(x, &e);
        } else if (!strcmp(cmd, "sin") && sscanf(line, "%*s %4095s", a) == 1) {
            double x = usmf_py_sin(bits_to_double(a), &e);
            result(x, &e);
        } else if (!strcmp(cmd, "fmod") && sscanf(line, "%*s %4095s %63s", a, b) == 2) {
            double x = usmf_py_fmod(bits_to_double(a), bits_to_double(b), &e);
            result(x, &e);
        } else {
            printf("? %s", line);
        }
    }
    return 0;
}
