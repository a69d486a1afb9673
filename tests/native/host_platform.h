/*
 * host_platform.h: what the test hosts (fmi_host.c, ssp_host.c) need of the operating system beyond
 * C99, so that the same sources build for linux64 (gcc) and win64 (x86_64-w64-mingw32-gcc, run
 * under Wine by tests/native/test_win64.py):
 *   - dlopen/dlsym/dlerror: <dlfcn.h> on POSIX; on Windows LoadLibraryExA (the DLL's own folder
 *     searched for its dependencies) and GetProcAddress, with the error code as the message;
 *   - host_platform_init(): call first in main. On Windows it puts stdout in binary mode (rows end
 *     in "\n", as on Linux) and, if USMF_X87_PRECISION=53 (or 24, 64) is set, sets the x87 precision
 *     control (mingw's start-up code leaves 64 bits; a process started by an MSVC-built program
 *     keeps 53 bits). It matters only for code that uses the x87 unit: mingw-w64's libm functions.
 * Built with -DUSMF_HOST_LINKED, the host loads nothing: the FMUs' sources are linked into it, each
 * model's compiled with -DFMI2_FUNCTION_PREFIX=<MODEL>_ (what a tool importing several source-code
 * FMUs builds; tests/native/test_linked_sources.py). dlopen(path) then picks the linked model whose
 * identifier is the file name's stem (binaries/linux64/USMPlant.so or just USMPlant: an FMI binary
 * is named after its model identifier) and dlsym its <MODEL>_fmi2... function, from the table of
 * tests/native/linked_fmus.c.
 */
#ifndef USMF_TEST_HOST_PLATFORM_H
#define USMF_TEST_HOST_PLATFORM_H

#if defined(USMF_HOST_LINKED)
#include <stdio.h>
#include <string.h>

#define RTLD_NOW 0
#define RTLD_LOCAL 0
#define RTLD_GLOBAL 0

/* linked_fmus.c: the identifier of linked model `model` (NULL past the last), and the address of
   its function `name` (fmi2DoStep: <MODEL>_fmi2DoStep) as void *, or NULL */
const char *host_linked_model(size_t i);
void *host_linked_function(const char *model, const char *name);

static char host_dl_error[128];

static void *dlopen(const char *path, int mode) {
    (void)mode;
    const char *base = path, *p;
    for (p = path; *p; p++)
        if (*p == '/' || *p == '\\') base = p + 1;
    size_t stem = strcspn(base, ".");
    for (size_t i = 0; host_linked_model(i); i++)
        if (strlen(host_linked_model(i)) == stem && !strncmp(host_linked_model(i), base, stem))
            return (void *)host_linked_model(i);
    snprintf(host_dl_error, sizeof host_dl_error, "no linked model is named %.*s", (int)stem, base);
    return NULL;
}

static void *dlsym(void *lib, const char *name) {
    void *f = host_linked_function((const char *)lib, name);
    if (!f) snprintf(host_dl_error, sizeof host_dl_error, "model %s has no linked %s", (const char *)lib, name);
    return f;
}

static const char *dlerror(void) {
    static char last[sizeof host_dl_error];
    if (!host_dl_error[0]) return NULL;
    memcpy(last, host_dl_error, sizeof last);
    host_dl_error[0] = '\0';
    return last;
}

static void host_platform_init(void) {}
#elif defined(_WIN32)
#define WIN32_LEAN_AND_MEAN
#define NOMINMAX
#include <windows.h>
#include <fcntl.h>
#include <io.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#define RTLD_NOW 0
#define RTLD_LOCAL 0
#define RTLD_GLOBAL 0

static char host_dl_error[64];

static void *dlopen(const char *path, int mode) {
    (void)mode;
    HMODULE lib = LoadLibraryExA(path, NULL, LOAD_WITH_ALTERED_SEARCH_PATH);
    if (!lib) snprintf(host_dl_error, sizeof host_dl_error, "LoadLibraryExA: error %lu", GetLastError());
    return (void *)lib;
}

static void *dlsym(void *lib, const char *name) {
    FARPROC f = GetProcAddress((HMODULE)lib, name);
    if (!f) snprintf(host_dl_error, sizeof host_dl_error, "GetProcAddress: error %lu", GetLastError());
    void *p;
    memcpy(&p, &f, sizeof p);   /* a function pointer as void *, as dlsym returns it */
    return p;
}

static const char *dlerror(void) {
    static char last[sizeof host_dl_error];
    if (!host_dl_error[0]) return NULL;
    memcpy(last, host_dl_error, sizeof last);
    host_dl_error[0] = '\0';
    return last;
}

static void host_platform_init(void) {
    _setmode(_fileno(stdout), _O_BINARY);
    const char *bits = getenv("USMF_X87_PRECISION");
    if (bits) {   /* the precision-control field, bits 8-9 of the x87 control word: 00 24, 10 53, 11 64 bits */
        unsigned short pc = !strcmp(bits, "24") ? 0x000 : !strcmp(bits, "53") ? 0x200 : 0x300, cw;
        __asm__ volatile("fnstcw %0" : "=m"(cw));
        cw = (unsigned short)((cw & ~0x300) | pc);
        __asm__ volatile("fldcw %0" : : "m"(cw));
    }
}
#else
#include <dlfcn.h>

static void host_platform_init(void) {}
#endif

#endif
