/*
 * host_args.h: the command-line helpers of the FMI test hosts (fmi_host.c, fmi3_host.c), one copy:
 * usage_error (one line naming the host, exit 2), parse_ulong and parse_double (the whole string or a
 * usage error), sym (dlsym or exit 3 naming the function). Define HOST_NAME ("fmi_host") before
 * including it, after host_platform.h (dlsym) and <errno.h>.
 */
#ifndef USMF_TEST_HOST_ARGS_H
#define USMF_TEST_HOST_ARGS_H

#include <errno.h>
#include <stdio.h>
#include <stdlib.h>

#ifndef HOST_NAME
#error "define HOST_NAME before including host_args.h"
#endif

static void usage_error(const char *fmt, const char *arg) {
    fprintf(stderr, HOST_NAME ": ");
    fprintf(stderr, fmt, arg);
    fprintf(stderr, "\n(usage: see the comment at the top of tests/native/" HOST_NAME ".c)\n");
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

static void *sym(void *lib, const char *name) {
    dlerror();
    void *f = dlsym(lib, name);
    if (!f) {
        const char *err = dlerror();
        fprintf(stderr, HOST_NAME ": dlsym(%s) failed: %s\n", name, err ? err : "symbol is NULL");
        exit(3);
    }
    return f;
}

#endif
