/*
 * host_platform.h: what the test hosts (fmi_host.c, fmi3_host.c, ssp_host.c) need of the operating system beyond
 * C99, so that the same sources build for linux64 (gcc) and win64 (x86_64-w64-mingw32-gcc, run
 * under Wine by tests/native/test_win64.py):
 *   - dlopen/dlsym/dlerror/dlclose: <dlfcn.h> on POSIX; on Windows LoadLibraryExA (the DLL's own
 *     folder searched for its dependencies; the path's '/' made '\', as that flag needs),
 *     GetProcAddress with the error code as the message, FreeLibrary (a loaded DLL's file cannot
 *     be deleted);
 *   - host_platform_init(): call first in main. On Windows it puts stdout in binary mode (rows end
 *     in "\n", as on Linux) and, if USMF_X87_PRECISION=53 (or 24, 64) is set, sets the x87 precision
 *     control (mingw's start-up code leaves 64 bits; a process started by an MSVC-built program
 *     keeps 53 bits). It matters only for code that uses the x87 unit: mingw-w64's libm functions;
 *   - HOST_FMI_PLATFORM and HOST_BINARY_SUFFIX: the FMU binary this host loads
 *     (binaries/linux64/<id>.so, binaries/win64/<id>.dll);
 *   - host_mkdir(path), host_rmdir(path), host_pid(), and host_make_temp_dir(prefix): a new folder
 *     <temp>/<prefix>XXXXXX (malloc'd path, NULL on failure), <temp> being $TMPDIR or /tmp on POSIX,
 *     GetTempPathA's ($TMP, $TEMP) on Windows (static inline: a host that needs none of them is
 *     not warned about them).
 * Built with -DUSMF_HOST_LINKED (POSIX), the host loads nothing: the FMUs' sources are linked into
 * it, each model's compiled with -DFMI2_FUNCTION_PREFIX=<MODEL>_ (what a tool importing several
 * source-code FMUs builds; tests/native/test_linked_sources.py). dlopen(path) then picks the linked
 * model whose identifier is the file name's stem (binaries/linux64/USMPlant.so or just USMPlant: an
 * FMI binary is named after its model identifier) and dlsym its <MODEL>_fmi2... function, from the
 * table of tests/native/linked_fmus.c.
 */
#ifndef USMF_TEST_HOST_PLATFORM_H
#define USMF_TEST_HOST_PLATFORM_H

/* include this header before any other: POSIX's mkdtemp, rmdir, getpid beside C99 */
#if !defined(_WIN32) && !defined(_XOPEN_SOURCE)
#define _XOPEN_SOURCE 700
#endif

#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#ifdef _WIN32
#define WIN32_LEAN_AND_MEAN
#define NOMINMAX
#include <windows.h>
#include <direct.h>
#include <fcntl.h>
#include <io.h>
#include <process.h>

#define HOST_FMI_PLATFORM "win64"
#define HOST_BINARY_SUFFIX ".dll"
#define RTLD_NOW 0
#define RTLD_LOCAL 0
#define RTLD_GLOBAL 0

static char host_dl_error[64];

static void *dlopen(const char *path, int mode) {
    (void)mode;
    char *native = _strdup(path);
    for (char *p = native; p && *p; p++)
        if (*p == '/') *p = '\\';
    HMODULE lib = native ? LoadLibraryExA(native, NULL, LOAD_WITH_ALTERED_SEARCH_PATH) : NULL;
    if (!lib) snprintf(host_dl_error, sizeof host_dl_error, "LoadLibraryExA: error %lu", GetLastError());
    free(native);
    return (void *)lib;
}

static void *dlsym(void *lib, const char *name) {
    FARPROC f = GetProcAddress((HMODULE)lib, name);
    if (!f) snprintf(host_dl_error, sizeof host_dl_error, "GetProcAddress: error %lu", GetLastError());
    void *p;
    memcpy(&p, &f, sizeof p);   /* a function pointer as void *, as dlsym returns it */
    return p;
}

static inline int dlclose(void *lib) { return FreeLibrary((HMODULE)lib) ? 0 : 1; }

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

static inline int host_mkdir(const char *path) { return _mkdir(path); }
static inline int host_rmdir(const char *path) { return _rmdir(path); }
static inline long host_pid(void) { return (long)_getpid(); }

static inline char *host_make_temp_dir(const char *prefix) {
    char base[MAX_PATH + 1];
    DWORD n = GetTempPathA(sizeof base, base);   /* ends in '\' */
    if (n == 0 || n > MAX_PATH) return NULL;
    size_t len = strlen(base) + strlen(prefix) + 7;
    char *path = malloc(len);
    if (!path) return NULL;
    snprintf(path, len, "%s%sXXXXXX", base, prefix);
    if (!_mktemp(path) || _mkdir(path)) { free(path); return NULL; }
    return path;
}
#else
#include <sys/stat.h>
#include <unistd.h>

#define HOST_FMI_PLATFORM "linux64"
#define HOST_BINARY_SUFFIX ".so"

static void host_platform_init(void) {}
static inline int host_mkdir(const char *path) { return mkdir(path, 0700); }
static inline int host_rmdir(const char *path) { return rmdir(path); }
static inline long host_pid(void) { return (long)getpid(); }

static inline char *host_make_temp_dir(const char *prefix) {
    const char *tmp = getenv("TMPDIR");
    if (!tmp || !tmp[0]) tmp = "/tmp";
    size_t len = strlen(tmp) + strlen(prefix) + 8;
    char *path = malloc(len);
    if (!path) return NULL;
    snprintf(path, len, "%s/%sXXXXXX", tmp, prefix);
    if (!mkdtemp(path)) { free(path); return NULL; }
    return path;
}

#if defined(USMF_HOST_LINKED)
#define RTLD_NOW 0
#define RTLD_LOCAL 0
#define RTLD_GLOBAL 0

/* linked_fmus.c: the identifier of linked model `i` (NULL past the last), and the address of
   its function `name` (fmi2DoStep: <MODEL>_fmi2DoStep) as void *, or NULL */
const char *host_linked_model(size_t i);
void *host_linked_function(const char *model, const char *name);

static char host_dl_error[128];

static void *dlopen(const char *path, int mode) {
    (void)mode;
    const char *base = strrchr(path, '/') ? strrchr(path, '/') + 1 : path;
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
#else
#include <dlfcn.h>
#endif
#endif

#if defined(_WIN32) || defined(USMF_HOST_LINKED)
/* dlerror as POSIX's: the last message (host_dl_error) once, then NULL */
static const char *dlerror(void) {
    static char last[sizeof host_dl_error];
    if (!host_dl_error[0]) return NULL;
    memcpy(last, host_dl_error, sizeof last);
    host_dl_error[0] = '\0';
    return last;
}
#endif

#endif
