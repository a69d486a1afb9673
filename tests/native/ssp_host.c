/*
 * ssp_host: a native FMI 2.0 co-simulation host that runs a whole system FROM ITS SSP, with no
 * Python anywhere in its process (C99, libc + libdl + libm + zlib: the archives are read here, their
 * entries inflated by zlib). Used by tests/native/test_ssp_host.py on the native flavour
 * (ssp/native/), compared with the project's master (usmforce.cosim.master) bit for bit. The same
 * source builds for Windows (host_platform.h: the loader, folders, the platform's binaries/win64
 * DLLs); tests/native/test_win64.py runs it under Wine on the whole paper suite.
 *
 * Usage:
 *   ssp_host [options] SSP          SSP: an SSP folder (its SystemStructure.ssd or a variant
 *                                   <LAW>.ssd, resources/ with the .fmu and .ssv files), an .ssp archive,
 *                                   or one .ssd file
 * Options (anywhere on the line):
 *   --variant LAW        the SSD whose component "controller" has the source <LAW>.fmu (as
 *                        usmforce.ssp.read.SspFolder.variants finds them); default SystemStructure.ssd
 *   --stop T             stop time [s] (default: the SSD's DefaultExperiment stopTime, else 10)
 *   --step H             communication step [s] (default 0.001)
 *   --jacobi             Jacobi instead of the default Gauss-Seidel
 *   --set comp.name=VALUE  a parameter value after the SSD's bindings (repeatable)
 *   --pause              after the last step, before freeing the FMUs: print "ssp_host: paused"
 *                        on stderr and wait for a line (or EOF) on stdin (for /proc/<pid>/maps)
 *   --help
 *
 * What it does, as the project's master does it (usmforce/cosim/master.py, schedule.py,
 * stepping.py, system.py, ssp/read.py):
 *   - reads the SSD (the subset usmforce/ssp/write.py writes: components with a source FMU,
 *     Real input/output connectors and ParameterBindings to .ssv files; connections;
 *     DefaultExperiment; annotations and geometry are ignored) and rejects, with a message naming
 *     the file, the line and the element, anything else (nested systems, system connectors,
 *     inline parameter values, parameter mappings, prefixes, connection transformations, unit
 *     conversions, non-Real connectors, other component types, DTDs, ...);
 *   - reads every bound .ssv (Real and Integer values; a later binding overrides an earlier one),
 *     then applies --set; every name must be a variable of the FMU (--set: a parameter);
 *   - per component: unzips the FMU, reads its modelDescription.xml (GUID, model identifier,
 *     value references by name, output dependencies), dlopen()s binaries/linux64/<id>.so (win64:
 *     binaries/win64/<id>.dll),
 *     fmi2Instantiate (instance name = component name, loggingOn), sets the parameters (Integer
 *     variables with fmi2SetInteger), then every instance fmi2SetupExperiment(start, stop defined),
 *     fmi2EnterInitializationMode, fmi2ExitInitializationMode, fmi2GetReal of its outputs;
 *   - steps k = 0 .. N-1, t_k = start + k h (an integer counter), fmi2DoStep(t_k, h, fmi2True):
 *     Gauss-Seidel: the FMUs with direct feedthrough (the controller: its modelDescription's
 *     output dependencies) read their inputs and step first, in dependency order; then row k is
 *     printed; then the others (reference, plant) in SSD order, each reading its inputs then
 *     stepping. At t_N the feedthrough FMUs read and step once more and row N is printed.
 *     Jacobi: every FMU with inputs reads them (all values of the last exchange), row k is
 *     printed, then every FMU steps, in SSD order. At t_N: the inputs, then row N;
 *   - prints CSV on stdout: "time", then "<component>.<output>" of every output connector in SSD
 *     order, every number with %.17g (which round-trips a double).
 * Every FMI status above fmi2Warning and every non-finite output is an error.
 *
 * Exit status: 0 ok; 2 usage error; 3 the SSP, an SSD, an .ssv or an FMU is missing, unreadable
 * or not supported; 4 an FMI call failed. Every error is one line on stderr, "ssp_host: ...".
 *
 * Build: gcc -std=c99 -O2 -ffp-contract=off -Wall -Wextra -o ssp_host ssp_host.c -ldl -lm -lz
 *        x86_64-w64-mingw32-gcc -std=c99 -O2 -ffp-contract=off -Wall -Wextra -o ssp_host.exe ssp_host.c -l:libz.a
 * (-ffp-contract=off: t_k = start + k h must not become a fused multiply-add; zlib: Debian's
 * zlib1g-dev, libz-mingw-w64-dev, linked statically into the .exe so that it needs no zlib1.dll.)
 */
#include "host_platform.h"   /* first: dlopen/dlsym, folders, the platform's FMU binaries */

#include <dirent.h>
#include <errno.h>
#include <limits.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <strings.h>
#include <sys/stat.h>
#include <sys/types.h>
#include <zlib.h>

#include "fmi2_host.h"   /* the FMI 2.0 types, shared with fmi_host.c */

static const char *STATUS[] = {"OK", "Warning", "Discard", "Error", "Fatal", "Pending"};
static const char *status_name(int s) { return (s >= 0 && s <= 5) ? STATUS[s] : "?"; }

/* ---- errors ------------------------------------------------------------------------------------ */
enum { EXIT_USAGE = 2, EXIT_INPUT = 3, EXIT_FMI = 4 };

static void die(int code, const char *fmt, ...) {
    char text[8192];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(text, sizeof text, fmt, ap);
    va_end(ap);
    for (char *p = text; *p; p++)   /* one line, whatever the FMU or the file said */
        if (*p == '\n' || *p == '\r') *p = ' ';
    fflush(stdout);
    fprintf(stderr, "ssp_host: %s\n", text);
    exit(code);   /* the atexit handler frees the instances and removes the temporary folder */
}

static void *xmalloc(size_t n) {
    void *p = malloc(n ? n : 1);
    if (!p) die(EXIT_INPUT, "out of memory");
    return p;
}

static void *xrealloc(void *p, size_t n) {
    p = realloc(p, n ? n : 1);
    if (!p) die(EXIT_INPUT, "out of memory");
    return p;
}

static char *xstrdup(const char *s) {
    size_t n = strlen(s) + 1;
    return memcpy(xmalloc(n), s, n);
}

static char *xprintf(const char *fmt, ...) {
    va_list ap;
    va_start(ap, fmt);
    int n = vsnprintf(NULL, 0, fmt, ap);
    va_end(ap);
    char *s = xmalloc((size_t)n + 1);
    va_start(ap, fmt);
    vsnprintf(s, (size_t)n + 1, fmt, ap);
    va_end(ap);
    return s;
}

#define PUSH(arr, n, value) do { (arr) = xrealloc((arr), ((n) + 1) * sizeof *(arr)); (arr)[(n)++] = (value); } while (0)

/* ---- a small XML reader --------------------------------------------------------------------------
 * Well-formed XML 1.0 in UTF-8 without a DTD: elements, attributes (both quote styles, the five
 * predefined entities and character references, attribute-value whitespace normalised), text,
 * CDATA, comments, processing instructions. Namespaces are resolved (xmlns, xmlns:p): an element
 * or attribute is matched by namespace URI and local name, never by its prefix. Any other
 * construct (a DOCTYPE, an undefined entity, a mismatched end tag, a non-UTF-8 encoding
 * declaration, an unbound prefix, a duplicate attribute) is an error naming the file and line. */
typedef struct { char *qname, *ns, *local, *value; } XAttr;
typedef struct XNode {
    char *qname, *ns, *local;
    XAttr *attrs; size_t n_attrs;
    struct XNode **kids; size_t n_kids;
    struct XNode *parent;
    int line;
} XNode;

typedef struct { const char *file, *s, *p, *end; int line; } XParser;

static void xml_fail(XParser *x, const char *what) {
    die(EXIT_INPUT, "%s:%d: not well-formed XML (or not supported by this reader): %s", x->file, x->line, what);
}

static void xadvance(XParser *x, size_t n) {
    for (size_t i = 0; i < n && x->p < x->end; i++, x->p++)
        if (*x->p == '\n') x->line++;
}

static int xstarts(XParser *x, const char *lit) {
    size_t n = strlen(lit);
    return (size_t)(x->end - x->p) >= n && !memcmp(x->p, lit, n);
}

static void xskip_ws(XParser *x) {
    while (x->p < x->end && (*x->p == ' ' || *x->p == '\t' || *x->p == '\n' || *x->p == '\r')) xadvance(x, 1);
}

static int is_alpha(unsigned char c) { return (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z'); }
static int is_digit(unsigned char c) { return c >= '0' && c <= '9'; }
static int name_start(unsigned char c) { return c == '_' || c == ':' || is_alpha(c) || c >= 0x80; }
static int name_char(unsigned char c) { return name_start(c) || c == '-' || c == '.' || is_digit(c); }

static char *xname(XParser *x) {
    const char *a = x->p;
    if (x->p >= x->end || !name_start((unsigned char)*x->p)) xml_fail(x, "expected a name");
    while (x->p < x->end && name_char((unsigned char)*x->p)) x->p++;
    size_t n = (size_t)(x->p - a);
    char *s = xmalloc(n + 1);
    memcpy(s, a, n);
    s[n] = '\0';
    return s;
}

static void put_utf8(char **out, unsigned long cp) {
    char *o = *out;
    if (cp < 0x80) *o++ = (char)cp;
    else if (cp < 0x800) { *o++ = (char)(0xC0 | (cp >> 6)); *o++ = (char)(0x80 | (cp & 0x3F)); }
    else if (cp < 0x10000) { *o++ = (char)(0xE0 | (cp >> 12)); *o++ = (char)(0x80 | ((cp >> 6) & 0x3F)); *o++ = (char)(0x80 | (cp & 0x3F)); }
    else { *o++ = (char)(0xF0 | (cp >> 18)); *o++ = (char)(0x80 | ((cp >> 12) & 0x3F)); *o++ = (char)(0x80 | ((cp >> 6) & 0x3F)); *o++ = (char)(0x80 | (cp & 0x3F)); }
    *out = o;
}

/* Decode the entity at x->p ('&'), append it to *out. */
static void xentity(XParser *x, char **out) {
    static const struct { const char *name; char c; } ENT[] = {
        {"&lt;", '<'}, {"&gt;", '>'}, {"&amp;", '&'}, {"&quot;", '"'}, {"&apos;", '\''}};
    for (size_t i = 0; i < sizeof ENT / sizeof ENT[0]; i++)
        if (xstarts(x, ENT[i].name)) { *(*out)++ = ENT[i].c; xadvance(x, strlen(ENT[i].name)); return; }
    if (xstarts(x, "&#")) {
        const char *q = x->p + 2;
        int hex = q < x->end && *q == 'x';
        if (hex) q++;
        unsigned long cp = 0;
        const char *digits = q;
        while (q < x->end && *q != ';') {
            int d = (*q >= '0' && *q <= '9') ? *q - '0'
                  : (hex && (*q | 32) >= 'a' && (*q | 32) <= 'f') ? (*q | 32) - 'a' + 10 : -1;
            if (d < 0 || cp > 0x10FFFF) xml_fail(x, "bad character reference");
            cp = cp * (hex ? 16 : 10) + (unsigned long)d;
            q++;
        }
        if (q == digits || q >= x->end || cp == 0 || cp > 0x10FFFF || (cp >= 0xD800 && cp <= 0xDFFF))
            xml_fail(x, "bad character reference");
        put_utf8(out, cp);
        xadvance(x, (size_t)(q + 1 - x->p));
        return;
    }
    xml_fail(x, "undefined entity (only &lt; &gt; &amp; &quot; &apos; and &#...; are defined without a DTD)");
}

static char *xattr_value(XParser *x) {
    if (x->p >= x->end || (*x->p != '"' && *x->p != '\'')) xml_fail(x, "expected a quoted attribute value");
    char quote = *x->p;
    xadvance(x, 1);
    char *buf = xmalloc((size_t)(x->end - x->p) + 1), *o = buf;  /* decoding never lengthens */
    while (x->p < x->end && *x->p != quote) {
        char c = *x->p;
        if (c == '<') xml_fail(x, "'<' in an attribute value");
        if (c == '&') { xentity(x, &o); continue; }
        *o++ = (c == '\t' || c == '\n' || c == '\r') ? ' ' : c;  /* attribute-value normalisation */
        xadvance(x, 1);
    }
    if (x->p >= x->end) xml_fail(x, "unterminated attribute value");
    xadvance(x, 1);
    *o = '\0';
    return buf;
}

static void xskip_until(XParser *x, const char *lit, const char *what) {
    while (x->p < x->end && !xstarts(x, lit)) xadvance(x, 1);
    if (x->p >= x->end) xml_fail(x, what);
    xadvance(x, strlen(lit));
}

/* comments, processing instructions and whitespace between elements */
static void xskip_misc(XParser *x) {
    for (;;) {
        xskip_ws(x);
        if (xstarts(x, "<!--")) xskip_until(x, "-->", "unterminated comment");
        else if (xstarts(x, "<?")) xskip_until(x, "?>", "unterminated processing instruction");
        else return;
    }
}

static XNode *xelement(XParser *x, XNode *parent, int depth);

static void xcontent(XParser *x, XNode *node, int depth) {
    for (;;) {
        if (x->p >= x->end) xml_fail(x, "unexpected end of file inside an element");
        if (xstarts(x, "</")) return;
        if (xstarts(x, "<!--")) { xskip_until(x, "-->", "unterminated comment"); continue; }
        if (xstarts(x, "<![CDATA[")) { xskip_until(x, "]]>", "unterminated CDATA section"); continue; }
        if (xstarts(x, "<?")) { xskip_until(x, "?>", "unterminated processing instruction"); continue; }
        if (xstarts(x, "<!")) xml_fail(x, "markup declaration inside an element");
        if (*x->p == '<') { XNode *k = xelement(x, node, depth + 1); PUSH(node->kids, node->n_kids, k); continue; }
        /* text: no meaning in the formats read here (all data is in attributes); checked, dropped */
        if (*x->p == '&') { char tmp[8], *o = tmp; xentity(x, &o); continue; }
        xadvance(x, 1);
    }
}

static XNode *xelement(XParser *x, XNode *parent, int depth) {
    if (depth > 64) xml_fail(x, "elements nested more than 64 deep");
    XNode *n = xmalloc(sizeof *n);
    memset(n, 0, sizeof *n);
    n->parent = parent;
    n->line = x->line;
    xadvance(x, 1);                          /* '<' */
    n->qname = xname(x);
    for (;;) {
        const char *before = x->p;
        xskip_ws(x);
        if (xstarts(x, "/>")) { xadvance(x, 2); return n; }
        if (xstarts(x, ">")) { xadvance(x, 1); break; }
        if (x->p == before) xml_fail(x, "expected whitespace, an attribute, '>' or '/>'");
        XAttr a = {0};
        a.qname = xname(x);
        xskip_ws(x);
        if (!xstarts(x, "=")) xml_fail(x, "expected '=' after an attribute name");
        xadvance(x, 1);
        xskip_ws(x);
        a.value = xattr_value(x);
        for (size_t i = 0; i < n->n_attrs; i++)
            if (!strcmp(n->attrs[i].qname, a.qname)) xml_fail(x, "duplicate attribute");
        PUSH(n->attrs, n->n_attrs, a);
    }
    xcontent(x, n, depth);
    xadvance(x, 2);                          /* '</' */
    char *end = xname(x);
    if (strcmp(end, n->qname)) {
        char msg[512];
        snprintf(msg, sizeof msg, "end tag </%.200s> does not match <%.200s> of line %d", end, n->qname, n->line);
        xml_fail(x, msg);
    }
    free(end);
    xskip_ws(x);
    if (!xstarts(x, ">")) xml_fail(x, "expected '>' to close an end tag");
    xadvance(x, 1);
    return n;
}

/* The URI bound to prefix (NULL: the default namespace) in the scope of node; NULL if unbound. */
static const char *xlookup(const XNode *node, const char *prefix, size_t len) {
    for (; node; node = node->parent)
        for (size_t i = 0; i < node->n_attrs; i++) {
            const char *q = node->attrs[i].qname;
            if (prefix == NULL ? !strcmp(q, "xmlns")
                               : (!strncmp(q, "xmlns:", 6) && strlen(q + 6) == len && !strncmp(q + 6, prefix, len)))
                return node->attrs[i].value;
        }
    if (prefix && len == 3 && !strncmp(prefix, "xml", 3)) return "http://www.w3.org/XML/1998/namespace";
    return NULL;
}

static void xresolve(const char *file, XNode *n) {
    const char *colon = strchr(n->qname, ':');
    if (colon) {
        n->ns = (char *)xlookup(n, n->qname, (size_t)(colon - n->qname));
        if (!n->ns) die(EXIT_INPUT, "%s:%d: element <%s>: its namespace prefix is not declared", file, n->line, n->qname);
        n->local = (char *)colon + 1;
    } else {
        const char *d = xlookup(n, NULL, 0);
        n->ns = (char *)(d ? d : "");
        n->local = n->qname;
    }
    for (size_t i = 0; i < n->n_attrs; i++) {
        XAttr *a = &n->attrs[i];
        colon = strchr(a->qname, ':');
        if (!strcmp(a->qname, "xmlns") || !strncmp(a->qname, "xmlns:", 6)) {
            a->ns = "http://www.w3.org/2000/xmlns/";
            a->local = a->qname;
        } else if (colon) {
            a->ns = (char *)xlookup(n, a->qname, (size_t)(colon - a->qname));
            if (!a->ns) die(EXIT_INPUT, "%s:%d: attribute %s of <%s>: its namespace prefix is not declared", file, n->line, a->qname, n->qname);
            a->local = (char *)colon + 1;
        } else {
            a->ns = "";                      /* an unprefixed attribute is in no namespace */
            a->local = a->qname;
        }
    }
    for (size_t i = 0; i < n->n_kids; i++) xresolve(file, n->kids[i]);
}

static char *read_file(const char *path, size_t *len, const char *what) {
    FILE *fp = fopen(path, "rb");
    if (!fp) die(EXIT_INPUT, "%s: cannot open %s: %s", path, what, strerror(errno));
    char *buf = NULL;
    size_t n = 0, cap = 0;
    for (;;) {
        if (n + 65536 > cap) buf = xrealloc(buf, cap = 2 * cap + 65536);
        size_t got = fread(buf + n, 1, cap - n - 1, fp);
        n += got;
        if (got == 0) break;
        if (n > (64u << 20)) die(EXIT_INPUT, "%s: larger than 64 MB", path);
    }
    int err = ferror(fp);
    fclose(fp);
    if (err) die(EXIT_INPUT, "%s: read error", path);
    buf[n] = '\0';
    *len = n;
    return buf;
}

static XNode *xml_parse(const char *path, const char *what) {
    size_t len;
    char *text = read_file(path, &len, what);
    if (memchr(text, '\0', len)) die(EXIT_INPUT, "%s: not a text file (a NUL byte): not an XML %s", path, what);
    XParser x = {path, text, text, text + len, 1};
    if (xstarts(&x, "\xEF\xBB\xBF")) xadvance(&x, 3);
    if (xstarts(&x, "<?xml") && len > 5 && (x.p[5] == ' ' || x.p[5] == '\t' || x.p[5] == '\n' || x.p[5] == '\r')) {
        const char *decl = x.p, *close = strstr(x.p, "?>");
        if (!close) xml_fail(&x, "unterminated XML declaration");
        const char *enc = strstr(decl, "encoding");
        if (enc && enc < close) {
            const char *q = enc + 8;
            while (*q == ' ' || *q == '=' || *q == '"' || *q == '\'') q++;
            if (strncasecmp(q, "UTF-8", 5) && strncasecmp(q, "US-ASCII", 8) && strncasecmp(q, "ASCII", 5))
                xml_fail(&x, "encoding other than UTF-8");
        }
        xadvance(&x, (size_t)(close + 2 - x.p));
    }
    xskip_misc(&x);
    if (xstarts(&x, "<!DOCTYPE")) xml_fail(&x, "a DOCTYPE (DTDs are not supported)");
    if (x.p >= x.end || *x.p != '<') xml_fail(&x, "no root element");
    XNode *root = xelement(&x, NULL, 0);
    xskip_misc(&x);
    if (x.p != x.end) xml_fail(&x, "content after the root element");
    free(text);
    xresolve(path, root);
    return root;
}

static const char *xattr(const XNode *n, const char *local) {
    for (size_t i = 0; i < n->n_attrs; i++)
        if (!n->attrs[i].ns[0] && !strcmp(n->attrs[i].local, local)) return n->attrs[i].value;
    return NULL;
}

static int xis(const XNode *n, const char *ns, const char *local) {
    return !strcmp(n->ns, ns) && !strcmp(n->local, local);
}

/* ---- the SSP subset ---------------------------------------------------------------------------- */
#define NS_SSD "http://ssp-standard.org/SSP1/SystemStructureDescription"
#define NS_SSC "http://ssp-standard.org/SSP1/SystemStructureCommon"
#define NS_SSV "http://ssp-standard.org/SSP1/SystemStructureParameterValues"
#define NS_XSI "http://www.w3.org/2001/XMLSchema-instance"

static void unsupported(const char *file, const XNode *n, const char *why) {
    die(EXIT_INPUT, "%s:%d: <%s> not supported: %s", file, n->line, n->qname, why);
}

/* Every attribute of n is one of `allowed` (NULL-terminated), a namespace declaration or xsi:*. */
static void check_attrs(const char *file, const XNode *n, const char *const *allowed) {
    for (size_t i = 0; i < n->n_attrs; i++) {
        const XAttr *a = &n->attrs[i];
        if (!strcmp(a->ns, "http://www.w3.org/2000/xmlns/") || !strcmp(a->ns, NS_XSI)) continue;
        int ok = 0;
        for (const char *const *p = allowed; *p && !a->ns[0]; p++) ok |= !strcmp(*p, a->local);
        if (!ok) die(EXIT_INPUT, "%s:%d: <%s> has the attribute %s, which this host does not support",
                     file, n->line, n->qname, a->qname);
    }
}

static const char *need_attr(const char *file, const XNode *n, const char *name) {
    const char *v = xattr(n, name);
    if (!v || !v[0]) die(EXIT_INPUT, "%s:%d: <%s> has no %s attribute", file, n->line, n->qname, name);
    return v;
}

/* Elements every reader may skip: annotations and layout. */
static int ignorable(const XNode *n) {
    if ((xis(n, NS_SSD, "Annotations") || xis(n, NS_SSC, "Annotations"))) return 1;
    static const char *const GEOMETRY[] = {"SystemGeometry", "GraphicalElements", "ElementGeometry",
                                           "ConnectorGeometry", "ConnectionGeometry", NULL};
    for (const char *const *g = GEOMETRY; *g; g++)
        if (xis(n, NS_SSD, *g)) return 1;
    return 0;
}

static int parse_real(const char *s, double *out) {
    while (*s == ' ') s++;
    if (!*s) return 0;
    char *end;
    errno = 0;
    double v = strtod(s, &end);
    while (*end == ' ') end++;
    if (end == s || *end) return 0;
    if (errno == ERANGE && fabs(v) < 1.0) errno = 0;   /* a subnormal is a value, as for float() */
    if (errno) return 0;
    *out = v;
    return 1;
}

static int parse_integer(const char *s, long *out) {
    while (*s == ' ') s++;
    char *end;
    errno = 0;
    long v = strtol(s, &end, 10);
    while (*end == ' ') end++;
    if (end == s || *end || errno || v < INT_MIN || v > INT_MAX) return 0;
    *out = v;
    return 1;
}

typedef struct { char *name; double value; int is_int; const char *origin; } Param;

typedef struct { char *name; int kind; char *unit; } Connector;   /* kind: 0 input, 1 output */

enum { C_PARAMETER, C_CALCULATED, C_INPUT, C_OUTPUT, C_LOCAL, C_INDEPENDENT, C_OTHER };
enum { T_REAL, T_INTEGER, T_BOOLEAN, T_STRING, T_ENUMERATION, T_NONE };
static const char *TYPE_NAME[] = {"Real", "Integer", "Boolean", "String", "Enumeration", "?"};

typedef struct { char *name; fmi2ValueReference vr; int causality, type; } MVar;

typedef struct Unit {
    /* from the SSD */
    char *name, *source, *fmu_path, *fmu_file;
    Connector *conns; size_t n_conns;
    Param *params; size_t n_params;
    char **outputs; size_t n_out;          /* output connectors, SSD order */
    char **in_names; size_t *in_src, *in_src_out; size_t n_in;   /* input wiring, connection order */
    /* from the FMU */
    char *dir, *guid, *model_id;
    MVar *vars; size_t n_vars;
    int feedthrough;
    void *lib;
    fmi2Component c;
    int state;                             /* 0 none, 1 instantiated, 2 after fmi2Error, 3 after fmi2Fatal */
    fmi2CallbackFunctions cb;
    fmi2SetupExperimentTYPE SetupExperiment;
    fmi2ComponentTYPE EnterInitializationMode, ExitInitializationMode, Terminate;
    fmi2SetRealTYPE SetReal;
    fmi2GetRealTYPE GetReal;
    fmi2SetIntegerTYPE SetInteger;
    fmi2DoStepTYPE DoStep;
    fmi2FreeInstanceTYPE FreeInstance;
    fmi2ValueReference *in_vr, *out_vr;
    fmi2Real *in, *out;
    char msgs[3][2048]; int n_msgs;        /* the FMU's last warnings and errors, for the error line */
} Unit;

static Unit *units;
static size_t n_units;
static char *tmp_root;

static void add_param(Unit *u, const char *name, double value, int is_int, const char *origin) {
    for (size_t i = 0; i < u->n_params; i++)
        if (!strcmp(u->params[i].name, name)) {   /* a later value replaces it, in its place */
            u->params[i].value = value; u->params[i].is_int = is_int; u->params[i].origin = origin;
            return;
        }
    Param p = {xstrdup(name), value, is_int, origin};
    PUSH(u->params, u->n_params, p);
}

static void read_ssv(Unit *u, const char *path) {
    static const char *const SET_ATTRS[] = {"version", "name", "id", "description", "author", "fileversion",
                                            "copyright", "license", "generationTool", "generationDateAndTime", NULL};
    static const char *const P_ATTRS[] = {"name", "id", "description", NULL};
    static const char *const REAL_ATTRS[] = {"value", "unit", NULL};
    static const char *const INT_ATTRS[] = {"value", NULL};
    XNode *root = xml_parse(path, "parameter set (.ssv)");
    if (!xis(root, NS_SSV, "ParameterSet"))
        die(EXIT_INPUT, "%s: the root element is <%s>, not an SSP 1.0 <ssv:ParameterSet>", path, root->qname);
    check_attrs(path, root, SET_ATTRS);
    int n_sets = 0;
    for (size_t i = 0; i < root->n_kids; i++) {
        XNode *ps = root->kids[i];
        if (ignorable(ps) || xis(ps, NS_SSV, "Units")) continue;
        if (!xis(ps, NS_SSV, "Parameters")) unsupported(path, ps, "only <ssv:Parameters> is read in a parameter set");
        n_sets++;
        for (size_t j = 0; j < ps->n_kids; j++) {
            XNode *p = ps->kids[j];
            if (ignorable(p)) continue;
            if (!xis(p, NS_SSV, "Parameter")) unsupported(path, p, "expected <ssv:Parameter>");
            check_attrs(path, p, P_ATTRS);
            const char *name = need_attr(path, p, "name");
            int found = 0;
            for (size_t k = 0; k < p->n_kids; k++) {
                XNode *v = p->kids[k];
                if (ignorable(v)) continue;
                if (found) unsupported(path, v, "a parameter has one value");
                found = 1;
                if (xis(v, NS_SSV, "Real")) {
                    check_attrs(path, v, REAL_ATTRS);
                    double d;
                    if (!parse_real(need_attr(path, v, "value"), &d))
                        die(EXIT_INPUT, "%s:%d: parameter '%s': %s is not a number", path, v->line, name, xattr(v, "value"));
                    add_param(u, name, d, 0, path);
                } else if (xis(v, NS_SSV, "Integer")) {
                    check_attrs(path, v, INT_ATTRS);
                    long l;
                    if (!parse_integer(need_attr(path, v, "value"), &l))
                        die(EXIT_INPUT, "%s:%d: parameter '%s': %s is not a 32-bit integer", path, v->line, name, xattr(v, "value"));
                    add_param(u, name, (double)l, 1, path);
                } else {
                    die(EXIT_INPUT, "%s:%d: parameter '%s' is <%s>: only Real and Integer values are supported",
                        path, v->line, name, v->qname);
                }
            }
            if (!found) die(EXIT_INPUT, "%s:%d: parameter '%s' has no value", path, p->line, name);
        }
    }
    if (n_sets != 1) die(EXIT_INPUT, "%s: expected one <ssv:Parameters>, found %d", path, n_sets);
}

/* "resources/X.fmu" (relative, percent-decoded) or "file:///abs" against the SSD's folder. */
static char *resolve_source(const char *ssd, const XNode *n, const char *base, const char *uri) {
    const char *path = uri;
    if (!strncmp(uri, "file:", 5)) {
        path = uri + 5;
        if (!strncmp(path, "//", 2)) {
            path += 2;
            if (strncmp(path, "localhost/", 10) == 0) path += 9;
            if (*path != '/') die(EXIT_INPUT, "%s:%d: source %s: a file URI on another host is not supported", ssd, n->line, uri);
        }
    } else {
        for (const char *p = uri; *p && *p != '/'; p++)
            if (*p == ':') die(EXIT_INPUT, "%s:%d: source %s: only relative paths and file: URIs are supported", ssd, n->line, uri);
    }
    if (strpbrk(path, "?#")) die(EXIT_INPUT, "%s:%d: source %s: a query or fragment is not supported", ssd, n->line, uri);
    char *dec = xmalloc(strlen(path) + 1), *o = dec;
    for (const char *p = path; *p; p++) {
        unsigned hi, lo;
        if (*p == '%' && p[1] && p[2] && sscanf(p + 1, "%1x%1x", &hi, &lo) == 2) { *o++ = (char)(hi * 16 + lo); p += 2; }
        else if (*p == '%') die(EXIT_INPUT, "%s:%d: source %s: a bad percent escape", ssd, n->line, uri);
        else *o++ = *p;
    }
    *o = '\0';
    char *out = dec[0] == '/' ? xstrdup(dec) : xprintf("%s/%s", base, dec);
    free(dec);
    return out;
}

static const char *base_name(const char *path) {
    const char *s = strrchr(path, '/');
    return s ? s + 1 : path;
}

static char *dir_name(const char *path) {
    const char *s = strrchr(path, '/');
    if (!s) return xstrdup(".");
    if (s == path) return xstrdup("/");
    char *d = xstrdup(path);
    d[s - path] = '\0';
    return d;
}

static int is_file(const char *p) { struct stat st; return stat(p, &st) == 0 && S_ISREG(st.st_mode); }
static int is_dir(const char *p) { struct stat st; return stat(p, &st) == 0 && S_ISDIR(st.st_mode); }

static void read_component(const char *ssd, const char *base, XNode *c) {
    static const char *const C_ATTRS[] = {"name", "source", "type", "implementation", "id", "description", NULL};
    static const char *const CONN_ATTRS[] = {"name", "kind", "id", "description", NULL};
    static const char *const PB_ATTRS[] = {"source", "type", "prefix", "sourceBase", "id", "description", NULL};
    check_attrs(ssd, c, C_ATTRS);
    Unit u;
    memset(&u, 0, sizeof u);
    u.name = xstrdup(need_attr(ssd, c, "name"));
    for (size_t i = 0; i < n_units; i++)
        if (!strcmp(units[i].name, u.name)) die(EXIT_INPUT, "%s:%d: a second component named '%s'", ssd, c->line, u.name);
    const char *type = xattr(c, "type"), *impl = xattr(c, "implementation");
    if (type && strcmp(type, "application/x-fmu-sharedlibrary"))
        unsupported(ssd, c, "only components of type application/x-fmu-sharedlibrary (FMUs)");
    if (impl && strcmp(impl, "CoSimulation") && strcmp(impl, "any"))
        unsupported(ssd, c, "only the CoSimulation implementation");
    u.source = xstrdup(need_attr(ssd, c, "source"));
    u.fmu_path = resolve_source(ssd, c, base, u.source);
    u.fmu_file = xstrdup(base_name(u.fmu_path));
    if (!is_file(u.fmu_path))
        die(EXIT_INPUT, "%s: component '%s' references '%s', which does not exist (%s)", ssd, u.name, u.source, u.fmu_path);
    for (size_t i = 0; i < c->n_kids; i++) {
        XNode *k = c->kids[i];
        if (ignorable(k)) continue;
        if (xis(k, NS_SSD, "Connectors")) {
            for (size_t j = 0; j < k->n_kids; j++) {
                XNode *cn = k->kids[j];
                if (ignorable(cn)) continue;
                if (!xis(cn, NS_SSD, "Connector")) unsupported(ssd, cn, "expected <ssd:Connector>");
                check_attrs(ssd, cn, CONN_ATTRS);
                Connector conn = {xstrdup(need_attr(ssd, cn, "name")), 0, NULL};
                const char *kind = need_attr(ssd, cn, "kind");
                if (!strcmp(kind, "input")) conn.kind = 0;
                else if (!strcmp(kind, "output")) conn.kind = 1;
                else die(EXIT_INPUT, "%s:%d: connector %s.%s has kind '%s': only input and output connectors are supported",
                         ssd, cn->line, u.name, conn.name, kind);
                for (size_t q = 0; q < u.n_conns; q++)
                    if (!strcmp(u.conns[q].name, conn.name)) die(EXIT_INPUT, "%s:%d: a second connector %s.%s", ssd, cn->line, u.name, conn.name);
                int typed = 0;
                for (size_t q = 0; q < cn->n_kids; q++) {
                    XNode *t = cn->kids[q];
                    if (ignorable(t)) continue;
                    if (!xis(t, NS_SSC, "Real") || typed)
                        die(EXIT_INPUT, "%s:%d: connector %s.%s: <%s>: only one <ssc:Real> type is supported",
                            ssd, t->line, u.name, conn.name, t->qname);
                    static const char *const R_ATTRS[] = {"unit", NULL};
                    check_attrs(ssd, t, R_ATTRS);
                    typed = 1;
                    if (xattr(t, "unit")) conn.unit = xstrdup(xattr(t, "unit"));
                }
                PUSH(u.conns, u.n_conns, conn);
                if (conn.kind == 1) PUSH(u.outputs, u.n_out, conn.name);
            }
        } else if (xis(k, NS_SSD, "ParameterBindings")) {
            for (size_t j = 0; j < k->n_kids; j++) {
                XNode *b = k->kids[j];
                if (ignorable(b)) continue;
                if (!xis(b, NS_SSD, "ParameterBinding")) unsupported(ssd, b, "expected <ssd:ParameterBinding>");
                check_attrs(ssd, b, PB_ATTRS);
                const char *btype = xattr(b, "type"), *prefix = xattr(b, "prefix"), *sb = xattr(b, "sourceBase");
                if (btype && strcmp(btype, "application/x-ssp-parameter-set"))
                    unsupported(ssd, b, "only bindings of type application/x-ssp-parameter-set (.ssv)");
                if (prefix && prefix[0]) unsupported(ssd, b, "a parameter binding with a prefix");
                if (sb && strcmp(sb, "SSD")) unsupported(ssd, b, "sourceBase other than SSD");
                for (size_t q = 0; q < b->n_kids; q++) {
                    XNode *t = b->kids[q];
                    if (ignorable(t)) continue;
                    if (xis(t, NS_SSD, "ParameterValues")) unsupported(ssd, t, "inline parameter values (use a .ssv file)");
                    if (xis(t, NS_SSD, "ParameterMapping")) unsupported(ssd, t, "parameter mappings");
                    unsupported(ssd, t, "unknown element in a parameter binding");
                }
                const char *src = xattr(b, "source");
                if (!src || !src[0]) unsupported(ssd, b, "a parameter binding without a source .ssv file");
                char *path = resolve_source(ssd, b, base, src);
                if (!is_file(path))
                    die(EXIT_INPUT, "%s: a parameter binding of component '%s' references '%s', which does not exist (%s)",
                        ssd, u.name, src, path);
                read_ssv(&u, path);
            }
        } else {
            unsupported(ssd, k, "a component holds only connectors, parameter bindings, geometry and annotations here");
        }
    }
    PUSH(units, n_units, u);
}

static const Connector *connector(const Unit *u, const char *name) {
    for (size_t i = 0; i < u->n_conns; i++)
        if (!strcmp(u->conns[i].name, name)) return &u->conns[i];
    return NULL;
}

static size_t unit_index(const char *name) {
    for (size_t i = 0; i < n_units; i++)
        if (!strcmp(units[i].name, name)) return i;
    return (size_t)-1;
}

static double de_start = 0.0, de_stop = 10.0;

static void read_ssd(const char *ssd) {
    static const char *const ROOT_ATTRS[] = {"version", "name", "id", "description", "author", "fileversion", "copyright",
                                             "license", "generationTool", "generationDateAndTime", NULL};
    static const char *const SYS_ATTRS[] = {"name", "id", "description", NULL};
    static const char *const CONN_ATTRS[] = {"startElement", "startConnector", "endElement", "endConnector",
                                             "suppressUnitConversion", "id", "description", NULL};
    static const char *const DE_ATTRS[] = {"startTime", "stopTime", NULL};
    XNode *root = xml_parse(ssd, "system structure description (.ssd)");
    char *base = dir_name(ssd);
    if (!xis(root, NS_SSD, "SystemStructureDescription"))
        die(EXIT_INPUT, "%s: the root element is <%s>, not an SSP 1.0 <ssd:SystemStructureDescription>", ssd, root->qname);
    check_attrs(ssd, root, ROOT_ATTRS);
    const char *version = xattr(root, "version");
    if (version && strcmp(version, "1.0")) die(EXIT_INPUT, "%s: SSP version %s is not supported (1.0 only)", ssd, version);
    XNode *system = NULL;
    for (size_t i = 0; i < root->n_kids; i++) {
        XNode *k = root->kids[i];
        if (ignorable(k) || xis(k, NS_SSD, "Units") || xis(k, NS_SSD, "MetaData")) continue;
        if (xis(k, NS_SSD, "System")) {
            if (system) unsupported(ssd, k, "a second system");
            system = k;
        } else if (xis(k, NS_SSD, "DefaultExperiment")) {
            check_attrs(ssd, k, DE_ATTRS);
            const char *a = xattr(k, "startTime"), *b = xattr(k, "stopTime");
            if (a && !parse_real(a, &de_start)) die(EXIT_INPUT, "%s:%d: startTime %s is not a number", ssd, k->line, a);
            if (b && !parse_real(b, &de_stop)) die(EXIT_INPUT, "%s:%d: stopTime %s is not a number", ssd, k->line, b);
            for (size_t j = 0; j < k->n_kids; j++)
                if (!ignorable(k->kids[j])) unsupported(ssd, k->kids[j], "a default experiment holds only annotations");
        } else {
            unsupported(ssd, k, "unknown element of a system structure description");
        }
    }
    if (!system) die(EXIT_INPUT, "%s: no <ssd:System>", ssd);
    check_attrs(ssd, system, SYS_ATTRS);
    XNode *elements = NULL, *connections = NULL;
    for (size_t i = 0; i < system->n_kids; i++) {
        XNode *k = system->kids[i];
        if (ignorable(k)) continue;
        if (xis(k, NS_SSD, "Elements") && !elements) elements = k;
        else if (xis(k, NS_SSD, "Connections") && !connections) connections = k;
        else if (xis(k, NS_SSD, "Connectors")) unsupported(ssd, k, "connectors of the system itself (only of its components)");
        else if (xis(k, NS_SSD, "ParameterBindings")) unsupported(ssd, k, "parameter bindings of the system (only of its components)");
        else unsupported(ssd, k, "a system holds one <ssd:Elements> and one <ssd:Connections> here");
    }
    if (!elements) die(EXIT_INPUT, "%s: the system has no <ssd:Elements>", ssd);
    for (size_t i = 0; i < elements->n_kids; i++) {
        XNode *k = elements->kids[i];
        if (ignorable(k)) continue;
        if (xis(k, NS_SSD, "Component")) read_component(ssd, base, k);
        else if (xis(k, NS_SSD, "System")) unsupported(ssd, k, "nested systems");
        else unsupported(ssd, k, "only <ssd:Component> elements");
    }
    if (n_units == 0) die(EXIT_INPUT, "%s: the system has no components", ssd);
    for (size_t i = 0; connections && i < connections->n_kids; i++) {
        XNode *e = connections->kids[i];
        if (ignorable(e)) continue;
        if (!xis(e, NS_SSD, "Connection")) unsupported(ssd, e, "expected <ssd:Connection>");
        check_attrs(ssd, e, CONN_ATTRS);
        for (size_t j = 0; j < e->n_kids; j++)
            if (!ignorable(e->kids[j])) unsupported(ssd, e->kids[j], "transformations on a connection");
        const char *a = xattr(e, "startElement"), *b = xattr(e, "endElement");
        if (!a || !b) unsupported(ssd, e, "a connection to the system's own connectors (no startElement or endElement)");
        const char *ac = need_attr(ssd, e, "startConnector"), *bc = need_attr(ssd, e, "endConnector");
        const char *names[2] = {a, b}, *conns[2] = {ac, bc};
        const Connector *cs[2];
        for (int s = 0; s < 2; s++) {
            size_t ui = unit_index(names[s]);
            if (ui == (size_t)-1)
                die(EXIT_INPUT, "%s: connection %s.%s -> %s.%s names the missing component '%s'", ssd, a, ac, b, bc, names[s]);
            cs[s] = connector(&units[ui], conns[s]);
            if (!cs[s])
                die(EXIT_INPUT, "%s: connection %s.%s -> %s.%s: component '%s' has no connector '%s'", ssd, a, ac, b, bc, names[s], conns[s]);
            if (cs[s]->kind != (s == 0))
                die(EXIT_INPUT, "%s: connection %s.%s -> %s.%s: %s.%s is not an %s", ssd, a, ac, b, bc, names[s], conns[s],
                    s == 0 ? "output" : "input");
        }
        const char *suppress = xattr(e, "suppressUnitConversion");
        if (cs[0]->unit && cs[1]->unit && strcmp(cs[0]->unit, cs[1]->unit) && !(suppress && !strcmp(suppress, "true")))
            die(EXIT_INPUT, "%s:%d: connection %s.%s [%s] -> %s.%s [%s]: unit conversion is not supported",
                ssd, e->line, a, ac, cs[0]->unit, b, bc, cs[1]->unit);
        Unit *dst = &units[unit_index(b)];
        for (size_t j = 0; j < dst->n_in; j++)
            if (!strcmp(dst->in_names[j], bc)) die(EXIT_INPUT, "%s:%d: input %s.%s is connected twice", ssd, e->line, b, bc);
        size_t src = unit_index(a), src_out = 0;
        while (strcmp(units[src].outputs[src_out], ac)) src_out++;
        size_t n = dst->n_in;
        PUSH(dst->in_names, dst->n_in, xstrdup(bc));
        dst->n_in = n; PUSH(dst->in_src, dst->n_in, src);
        dst->n_in = n; PUSH(dst->in_src_out, dst->n_in, src_out);
    }
    free(base);
}

/* ---- temporary folder, unzip, clean-up -------------------------------------------------------- */
/* Remove `path` and, for a folder, everything in it (what this host wrote: files and folders). */
static void remove_tree(const char *path) {
    struct stat st;
    if (stat(path, &st)) return;
    if (S_ISDIR(st.st_mode)) {
        DIR *d = opendir(path);
        for (struct dirent *e; d && (e = readdir(d));) {
            if (!strcmp(e->d_name, ".") || !strcmp(e->d_name, "..")) continue;
            char *sub = xprintf("%s/%s", path, e->d_name);
            remove_tree(sub);
            free(sub);
        }
        if (d) closedir(d);
        host_rmdir(path);
    } else {
        remove(path);
    }
}

static void cleanup(void) {
    for (size_t i = 0; i < n_units; i++) {
        Unit *u = &units[i];
        if (u->state == 1 && u->Terminate) u->Terminate(u->c);
        if ((u->state == 1 || u->state == 2) && u->FreeInstance) u->FreeInstance(u->c);
        u->state = 0;                       /* after fmi2Fatal: no call at all (FMI 2.0) */
        if (u->lib) dlclose(u->lib);        /* before its file is removed (Windows keeps a loaded DLL's file) */
        u->lib = NULL;
    }
    if (tmp_root) {
        remove_tree(tmp_root);
        tmp_root = NULL;
    }
}

static unsigned rd16(const unsigned char *p) { return (unsigned)p[0] | (unsigned)p[1] << 8; }
static unsigned long rd32(const unsigned char *p) { return rd16(p) | (unsigned long)rd16(p + 2) << 16; }

/* An entry's name is written below the destination only: relative, '/'-separated, no "..". */
static int safe_name(const char *name) {
    if (!name[0] || name[0] == '/' || strchr(name, '\\') || strchr(name, ':')) return 0;
    for (const char *p = name; *p;) {
        size_t n = strcspn(p, "/");
        if (n == 2 && p[0] == '.' && p[1] == '.') return 0;
        p += n + (p[n] == '/');
    }
    return 1;
}

/* Every entry of the zip archive (APPNOTE.TXT: the end of central directory record, the central
   directory, each entry's local header; stored or deflated, CRC-32 checked) into `dest`. An error
   names the archive and what is wrong; ZIP64, encryption and other methods are not supported. */
static void unzip_to(const char *archive, const char *dest, const char *what) {
    FILE *fp = fopen(archive, "rb");
    if (!fp) die(EXIT_INPUT, "%s: cannot open %s: %s", archive, what, strerror(errno));
    unsigned char *data = NULL;
    size_t size = 0, got;
    unsigned char chunk[65536];
    while ((got = fread(chunk, 1, sizeof chunk, fp)) > 0) {
        data = xrealloc(data, size + got);
        memcpy(data + size, chunk, got);
        size += got;
    }
    int read_error = ferror(fp);
    fclose(fp);
    if (read_error) die(EXIT_INPUT, "%s: cannot read %s", archive, what);
    if (size < 4 || memcmp(data, "PK\x03\x04", 4)) die(EXIT_INPUT, "%s: not a zip archive, so not an %s", archive, what);
#define BROKEN(why) die(EXIT_INPUT, "%s: a broken %s: %s", archive, what, why)
    size_t eocd = size >= 22 ? size - 22 : 0;   /* the record, searched backwards over its comment */
    while (eocd > 0 && memcmp(data + eocd, "PK\x05\x06", 4) && size - eocd < 22 + 65535) eocd--;
    if (size < 22 || memcmp(data + eocd, "PK\x05\x06", 4)) BROKEN("no end of central directory record");
    unsigned n_entries = rd16(data + eocd + 10);
    unsigned long cd_size = rd32(data + eocd + 12), cd_off = rd32(data + eocd + 16);
    if (n_entries == 0xFFFF || cd_off == 0xFFFFFFFFul) BROKEN("a ZIP64 archive (not supported)");
    if (cd_off > eocd || cd_size > eocd - cd_off) BROKEN("the central directory lies outside the file");
    if (host_mkdir(dest) && errno != EEXIST) die(EXIT_INPUT, "%s: cannot create: %s", dest, strerror(errno));
    const unsigned char *p = data + cd_off, *cd_end = data + cd_off + cd_size;
    for (unsigned i = 0; i < n_entries; i++) {
        if (cd_end - p < 46 || memcmp(p, "PK\x01\x02", 4)) BROKEN("a bad central directory entry");
        unsigned flags = rd16(p + 8), method = rd16(p + 10), nlen = rd16(p + 28);
        unsigned long crc = rd32(p + 16), csize = rd32(p + 20), usize = rd32(p + 24), lho = rd32(p + 42);
        size_t skip = 46 + (size_t)nlen + rd16(p + 30) + rd16(p + 32);
        if ((size_t)(cd_end - p) < skip) BROKEN("a bad central directory entry");
        char *name = xmalloc(nlen + 1);
        memcpy(name, p + 46, nlen);
        name[nlen] = '\0';
        p += skip;
        if (strlen(name) != nlen || !safe_name(name)) BROKEN(xprintf("an entry named '%s' outside the folder", name));
        if (flags & 1) BROKEN(xprintf("%s is encrypted (not supported)", name));
        if (lho > cd_off || cd_off - lho < 30 || memcmp(data + lho, "PK\x03\x04", 4))
            BROKEN(xprintf("%s: no local header", name));
        size_t at = lho + 30 + (size_t)rd16(data + lho + 26) + rd16(data + lho + 28);
        if (at > cd_off || csize > cd_off - at) BROKEN(xprintf("%s: its data lie outside the file", name));
        for (char *q = name; (q = strchr(q, '/')); q++) {   /* the folders of the entry */
            *q = '\0';
            char *sub = xprintf("%s/%s", dest, name);
            if (host_mkdir(sub) && errno != EEXIST) die(EXIT_INPUT, "%s: cannot create: %s", sub, strerror(errno));
            free(sub);
            *q = '/';
        }
        if (name[nlen - 1] == '/') { free(name); continue; }
        unsigned char *out = xmalloc(usize);
        if (method == 0) {
            if (csize != usize) BROKEN(xprintf("%s: stored with two sizes", name));
            memcpy(out, data + at, usize);
        } else if (method == 8) {
            z_stream z;
            memset(&z, 0, sizeof z);
            if (inflateInit2(&z, -MAX_WBITS) != Z_OK) die(EXIT_INPUT, "zlib: inflateInit2 failed");
            z.next_in = data + at;
            z.avail_in = (uInt)csize;
            z.next_out = out;
            z.avail_out = (uInt)usize;
            int rc = inflate(&z, Z_FINISH);
            unsigned long total = z.total_out;
            inflateEnd(&z);
            if (rc != Z_STREAM_END || total != usize) BROKEN(xprintf("%s: its deflated data do not inflate", name));
        } else {
            BROKEN(xprintf("%s: compression method %u (only stored and deflated are supported)", name, method));
        }
        if (crc32(0L, out, (uInt)usize) != crc) BROKEN(xprintf("%s: CRC-32 mismatch", name));
        char *path = xprintf("%s/%s", dest, name);
        FILE *w = fopen(path, "wb");
        if (!w || fwrite(out, 1, usize, w) != usize || fclose(w))
            die(EXIT_INPUT, "%s: cannot write: %s", path, strerror(errno));
        free(path);
        free(out);
        free(name);
    }
#undef BROKEN
    free(data);
}

/* ---- the FMUs ----------------------------------------------------------------------------------- */
static void logger(fmi2ComponentEnvironment env, fmi2String instance, fmi2Status status,
                   fmi2String category, fmi2String message, ...) {
    (void)instance; (void)category;
    Unit *u = env;
    if (!u || status < fmi2Warning) return;
    char text[2048];
    va_list ap;
    va_start(ap, message);
    vsnprintf(text, sizeof text, message ? message : "", ap);
    va_end(ap);
    if (u->n_msgs == 3) { memmove(u->msgs[0], u->msgs[1], 2 * sizeof u->msgs[0]); u->n_msgs = 2; }
    snprintf(u->msgs[u->n_msgs++], sizeof u->msgs[0], "%s", text);
}

static void *alloc_memory(size_t n, size_t size) { return calloc(n, size); }

/* One error line for a failed FMI call: what failed, when, and what the FMU logged. */
static void fmi_failed(Unit *u, int status, const char *call, int has_t, double t) {
    if (status == fmi2Fatal) u->state = 3;
    else if (status == fmi2Error || status == fmi2Discard || status == fmi2Pending) u->state = u->state ? 2 : 0;
    char when[64] = "", says[6200] = "";
    if (has_t) snprintf(when, sizeof when, " at t = %.6g s", t);
    for (int i = 0; i < u->n_msgs; i++) {
        size_t n = strlen(says);
        snprintf(says + n, sizeof says - n, "%s%s", i ? " | " : "; FMU says: ", u->msgs[i]);
    }
    die(EXIT_FMI, "FMU '%s' (%s): %s (status %s) failed%s%s", u->name, u->fmu_file, call, status_name(status), when, says);
}

static const MVar *var(const Unit *u, const char *name) {
    for (size_t i = 0; i < u->n_vars; i++)
        if (!strcmp(u->vars[i].name, name)) return &u->vars[i];
    return NULL;
}

static void read_model_description(Unit *u) {
    char *path = xprintf("%s/modelDescription.xml", u->dir);
    char *label = xprintf("%s (%s)", u->fmu_path, "modelDescription.xml");
    if (!is_file(path)) die(EXIT_INPUT, "%s: no modelDescription.xml in the archive: not an FMU", u->fmu_path);
    XNode *root = xml_parse(path, "FMI model description");
    if (!xis(root, "", "fmiModelDescription")) die(EXIT_INPUT, "%s: the root element is <%s>, not <fmiModelDescription>", label, root->qname);
    const char *version = xattr(root, "fmiVersion");
    if (!version || strncmp(version, "2.0", 3)) die(EXIT_INPUT, "%s: FMI version %s: only FMI 2.0 is supported", u->fmu_path, version ? version : "(none)");
    u->guid = xstrdup(need_attr(label, root, "guid"));
    XNode *cs = NULL, *vars = NULL, *structure = NULL;
    for (size_t i = 0; i < root->n_kids; i++) {
        XNode *k = root->kids[i];
        if (xis(k, "", "CoSimulation")) cs = k;
        else if (xis(k, "", "ModelVariables")) vars = k;
        else if (xis(k, "", "ModelStructure")) structure = k;
    }
    if (!cs) die(EXIT_INPUT, "%s: not a co-simulation FMU (no <CoSimulation> in its modelDescription)", u->fmu_path);
    u->model_id = xstrdup(need_attr(label, cs, "modelIdentifier"));
    const char *net = xattr(cs, "needsExecutionTool");
    if (net && (!strcmp(net, "true") || !strcmp(net, "1")))
        die(EXIT_INPUT, "%s: needs an execution tool (needsExecutionTool=\"true\": a pythonfmu FMU needs a CPython in the host); "
            "this host runs FMUs without one: use the native flavour (ssp/native)", u->fmu_path);
    for (size_t i = 0; vars && i < vars->n_kids; i++) {
        XNode *sv = vars->kids[i];
        if (!xis(sv, "", "ScalarVariable")) continue;
        MVar v = {xstrdup(need_attr(label, sv, "name")), 0, C_LOCAL, T_NONE};
        long long vr;   /* not long: 32 bits on win64 */
        const char *vrs = need_attr(label, sv, "valueReference");
        char *end;
        errno = 0;
        vr = strtoll(vrs, &end, 10);
        if (*end || end == vrs || errno || vr < 0 || vr > (long long)UINT_MAX)
            die(EXIT_INPUT, "%s:%d: valueReference %s of %s is not an unsigned integer", label, sv->line, vrs, v.name);
        v.vr = (fmi2ValueReference)vr;
        const char *c = xattr(sv, "causality");
        static const char *const CAUS[] = {"parameter", "calculatedParameter", "input", "output", "local", "independent"};
        if (c) {
            v.causality = C_OTHER;
            for (int q = 0; q < 6; q++) if (!strcmp(c, CAUS[q])) v.causality = q;
        }
        for (size_t q = 0; q < sv->n_kids; q++)
            for (int t = 0; t < 5; t++)
                if (xis(sv->kids[q], "", TYPE_NAME[t])) v.type = t;
        PUSH(u->vars, u->n_vars, v);
    }
    /* direct feedthrough, as usmforce.cosim.schedule.has_feedthrough: an output without a
       dependencies attribute depends on every input; with one, on the variables it lists */
    u->feedthrough = 0;
    for (size_t i = 0; structure && i < structure->n_kids; i++) {
        XNode *outs = structure->kids[i];
        if (!xis(outs, "", "Outputs")) continue;
        for (size_t j = 0; j < outs->n_kids; j++) {
            XNode *unk = outs->kids[j];
            if (!xis(unk, "", "Unknown")) continue;
            const char *deps = xattr(unk, "dependencies");
            if (!deps) { u->feedthrough = 1; continue; }
            for (char *p = (char *)deps; *p;) {
                char *end;
                long idx = strtol(p, &end, 10);
                if (end == p) break;
                if (idx >= 1 && (size_t)idx <= u->n_vars && u->vars[idx - 1].causality == C_INPUT) u->feedthrough = 1;
                p = end;
            }
        }
    }
    free(path);
    free(label);
}

static void *sym(Unit *u, const char *name) {
    dlerror();
    void *f = dlsym(u->lib, name);
    if (!f) die(EXIT_INPUT, "%s: its binary has no %s (%s)", u->fmu_path, name, dlerror());
    return f;
}

/* file:// URI of an absolute folder, every byte but [A-Za-z0-9/_.~-] percent-encoded; a Windows
   path (C:\\x\\y) as file:///C:/x/y */
static char *file_uri(const char *path) {
    char *s = xmalloc(3 * strlen(path) + 9), *o = s;
    o += sprintf(o, path[0] == '/' ? "file://" : "file:///");
    for (const unsigned char *p = (const unsigned char *)path; *p; p++) {
        if (*p == '\\') *o++ = '/';
        else if (is_alpha(*p) || is_digit(*p) || strchr("/_.~-", *p) || (*p == ':' && p == (const unsigned char *)path + 1))
            *o++ = (char)*p;
        else o += sprintf(o, "%%%02X", *p);
    }
    *o = '\0';
    return s;
}

static void load(Unit *u, size_t index) {
    u->dir = xprintf("%s/fmu%zu", tmp_root, index);
    unzip_to(u->fmu_path, u->dir, "FMU");
    read_model_description(u);
    char *so = xprintf("%s/binaries/" HOST_FMI_PLATFORM "/%s" HOST_BINARY_SUFFIX, u->dir, u->model_id);
    if (!is_file(so))
        die(EXIT_INPUT, "%s: has no binary for this platform (binaries/" HOST_FMI_PLATFORM "/%s" HOST_BINARY_SUFFIX " missing)",
            u->fmu_path, u->model_id);
    u->lib = dlopen(so, RTLD_NOW | RTLD_LOCAL);
    if (!u->lib) die(EXIT_INPUT, "%s: cannot load its binary: %s", u->fmu_path, dlerror());
    free(so);
}

static void check_wiring(const char *ssd) {
    for (size_t i = 0; i < n_units; i++) {
        Unit *u = &units[i];
        for (size_t j = 0; j < u->n_conns; j++) {
            const MVar *v = var(u, u->conns[j].name);
            if (!v) die(EXIT_INPUT, "%s: connector %s.%s does not exist in %s", ssd, u->name, u->conns[j].name, u->fmu_file);
            int want = u->conns[j].kind ? C_OUTPUT : C_INPUT;
            if (v->causality != want || v->type != T_REAL)
                die(EXIT_INPUT, "%s: connector %s.%s is a Real %s, but in %s it is %s %s", ssd, u->name, u->conns[j].name,
                    want == C_OUTPUT ? "output" : "input", u->fmu_file, TYPE_NAME[v->type],
                    v->causality == C_INPUT ? "input" : v->causality == C_OUTPUT ? "output" : "not an input or output");
        }
        for (size_t j = 0; j < u->n_params; j++) {
            const Param *p = &u->params[j];
            const MVar *v = var(u, p->name);
            if (!p->origin) {               /* --set: a parameter of the FMU */
                if (!v || v->causality != C_PARAMETER)
                    die(EXIT_INPUT, "override %s.%s: %s has no parameter '%s'", u->name, p->name, u->fmu_file, p->name);
            } else if (!v) {
                die(EXIT_INPUT, "%s: a parameter binding of component '%s' (%s) sets '%s', which %s does not have",
                    ssd, u->name, p->origin, p->name, u->fmu_file);
            }
            if (v->type != T_REAL && v->type != T_INTEGER)
                die(EXIT_INPUT, "%s.%s has type %s in %s: only Real and Integer can be set", u->name, p->name, TYPE_NAME[v->type], u->fmu_file);
            if (v->type == T_INTEGER && (p->value != floor(p->value) || fabs(p->value) > INT_MAX))
                die(EXIT_INPUT, "%s.%s is an Integer in %s; got %.17g", u->name, p->name, u->fmu_file, p->value);
        }
        u->in_vr = xmalloc(u->n_in * sizeof *u->in_vr);
        u->in = xmalloc(u->n_in * sizeof *u->in);
        for (size_t j = 0; j < u->n_in; j++) u->in_vr[j] = var(u, u->in_names[j])->vr;
        u->out_vr = xmalloc(u->n_out * sizeof *u->out_vr);
        u->out = xmalloc(u->n_out * sizeof *u->out);
        for (size_t j = 0; j < u->n_out; j++) u->out_vr[j] = var(u, u->outputs[j])->vr;
        if (u->n_in == 0) u->feedthrough = 0;
    }
}

static void instantiate(Unit *u) {
    fmi2InstantiateTYPE Instantiate = (fmi2InstantiateTYPE)sym(u, "fmi2Instantiate");
    u->SetupExperiment = (fmi2SetupExperimentTYPE)sym(u, "fmi2SetupExperiment");
    u->EnterInitializationMode = (fmi2ComponentTYPE)sym(u, "fmi2EnterInitializationMode");
    u->ExitInitializationMode = (fmi2ComponentTYPE)sym(u, "fmi2ExitInitializationMode");
    u->Terminate = (fmi2ComponentTYPE)sym(u, "fmi2Terminate");
    u->FreeInstance = (fmi2FreeInstanceTYPE)sym(u, "fmi2FreeInstance");
    u->SetReal = (fmi2SetRealTYPE)sym(u, "fmi2SetReal");
    u->GetReal = (fmi2GetRealTYPE)sym(u, "fmi2GetReal");
    u->SetInteger = (fmi2SetIntegerTYPE)sym(u, "fmi2SetInteger");
    u->DoStep = (fmi2DoStepTYPE)sym(u, "fmi2DoStep");
    u->cb.logger = logger;
    u->cb.allocateMemory = alloc_memory;
    u->cb.freeMemory = free;
    u->cb.stepFinished = NULL;
    u->cb.componentEnvironment = u;
    char *res = xprintf("%s/resources", u->dir);
    char *uri = file_uri(res);
    u->c = Instantiate(u->name, fmi2CoSimulation, u->guid, uri, &u->cb, fmi2False, fmi2True);
    if (!u->c) fmi_failed(u, fmi2Error, "fmi2Instantiate", 0, 0.0);
    u->state = 1;
    free(res);
    free(uri);
    for (size_t j = 0; j < u->n_params; j++) {
        const Param *p = &u->params[j];
        const MVar *v = var(u, p->name);
        fmi2Status s;
        if (v->type == T_INTEGER) {
            fmi2Integer i = (fmi2Integer)p->value;
            s = u->SetInteger(u->c, &v->vr, 1, &i);
        } else {
            s = u->SetReal(u->c, &v->vr, 1, &p->value);
        }
        if (s > fmi2Warning) {
            char call[512];
            snprintf(call, sizeof call, "setting %.200s = %.17g", p->name, p->value);
            fmi_failed(u, s, call, 0, 0.0);
        }
    }
}

static void read_outputs(Unit *u, double t) {
    if (!u->n_out) return;
    fmi2Status s = u->GetReal(u->c, u->out_vr, u->n_out, u->out);
    if (s > fmi2Warning) fmi_failed(u, s, "fmi2GetReal of the outputs", 1, t);
    for (size_t j = 0; j < u->n_out; j++)
        if (!isfinite(u->out[j]))
            die(EXIT_FMI, "FMU '%s' (%s) produced a non-finite %s = %g at t = %.6g s", u->name, u->fmu_file,
                u->outputs[j], u->out[j], t);
}

static void set_inputs(Unit *u, double t) {
    if (!u->n_in) return;
    for (size_t j = 0; j < u->n_in; j++) u->in[j] = units[u->in_src[j]].out[u->in_src_out[j]];
    fmi2Status s = u->SetReal(u->c, u->in_vr, u->n_in, u->in);
    if (s > fmi2Warning) fmi_failed(u, s, "fmi2SetReal", 1, t);
}

static void advance(Unit *u, double t, double h, double t_out) {
    fmi2Status s = u->DoStep(u->c, t, h, fmi2True);
    if (s > fmi2Warning) fmi_failed(u, s, "fmi2DoStep", 1, t);
    read_outputs(u, t_out);
}

static void print_row(double t) {
    printf("%.17g", t);
    for (size_t i = 0; i < n_units; i++)
        for (size_t j = 0; j < units[i].n_out; j++) printf(",%.17g", units[i].out[j]);
    putchar('\n');
}

/* ---- main ---------------------------------------------------------------------------------------- */
static void usage(const char *fmt, const char *arg) {
    char msg[1024];
    snprintf(msg, sizeof msg, fmt, arg);
    die(EXIT_USAGE, "%s (usage: ssp_host [--variant LAW] [--stop T] [--step H] [--jacobi] [--set comp.name=VALUE]... "
        "[--pause] SSP_FOLDER|ARCHIVE.ssp|FILE.ssd)", msg);
}

static int cmp_str(const void *a, const void *b) { return strcmp(*(char *const *)a, *(char *const *)b); }

/* The stem of every component named "controller" in the tree, into *stems. */
static void controller_stems(const XNode *x, char ***stems, size_t *n) {
    if (xis(x, NS_SSD, "Component") && xattr(x, "name") && !strcmp(xattr(x, "name"), "controller") && xattr(x, "source")) {
        const char *src = base_name(xattr(x, "source"));
        const char *dot = strrchr(src, '.');   /* the stem, as pathlib's */
        size_t len = dot && dot != src ? (size_t)(dot - src) : strlen(src);
        char *stem = xmalloc(len + 1);
        memcpy(stem, src, len);
        stem[len] = '\0';
        PUSH(*stems, *n, stem);
    }
    for (size_t k = 0; k < x->n_kids; k++) controller_stems(x->kids[k], stems, n);
}

/* The SSD of variant LAW: the one whose component "controller" has the source <LAW>.fmu, as
   usmforce.ssp.read.SspFolder.variants finds it (every .ssd in name order; the last one wins). */
static char *find_variant(const char *root, const char *law) {
    DIR *d = opendir(root);
    if (!d) die(EXIT_INPUT, "%s: cannot list: %s", root, strerror(errno));
    char **ssds = NULL, **stems = NULL;
    size_t n = 0, n_stems = 0;
    for (struct dirent *e; (e = readdir(d));) {
        size_t len = strlen(e->d_name);
        if (len > 4 && !strcmp(e->d_name + len - 4, ".ssd")) PUSH(ssds, n, xstrdup(e->d_name));
    }
    closedir(d);
    qsort(ssds, n, sizeof *ssds, cmp_str);
    char *found = NULL;
    for (size_t i = 0; i < n; i++) {
        char *path = xprintf("%s/%s", root, ssds[i]);
        size_t before = n_stems;
        controller_stems(xml_parse(path, "system structure description (.ssd)"), &stems, &n_stems);
        for (size_t j = before; j < n_stems; j++)
            if (!strcmp(stems[j], law)) { free(found); found = xstrdup(path); }
        free(path);
    }
    if (!found) {
        qsort(stems, n_stems, sizeof *stems, cmp_str);
        char *available = xstrdup("");
        for (size_t j = 0; j < n_stems; j++) {
            if (j && !strcmp(stems[j], stems[j - 1])) continue;
            char *more = xprintf("%s%s%s", available, available[0] ? ", " : "", stems[j]);
            free(available);
            available = more;
        }
        die(EXIT_INPUT, "%s: unknown controller variant '%s'; available: %s", root, law, available[0] ? available : "none");
    }
    return found;
}

int main(int argc, char **argv) {
    const char *ssp = NULL, *variant = NULL;
    double stop = NAN, step = 1e-3;
    int jacobi = 0, pause_at_end = 0;
    char **sets = NULL;
    size_t n_sets = 0;
    host_platform_init();
    for (int i = 1; i < argc; i++) {
        const char *a = argv[i];
        if (!strcmp(a, "--help") || !strcmp(a, "-h")) {
            puts("ssp_host [--variant LAW] [--stop T] [--step H] [--jacobi] [--set comp.name=VALUE]... [--pause] SSP\n"
                 "Runs the FMI 2.0 co-simulation system of an SSP (folder, .ssp archive or .ssd file); CSV on stdout.\n"
                 "See the comment at the top of tests/native/ssp_host.c.");
            return 0;
        }
        if (!strcmp(a, "--jacobi")) { jacobi = 1; continue; }
        if (!strcmp(a, "--gauss-seidel")) { jacobi = 0; continue; }
        if (!strcmp(a, "--pause")) { pause_at_end = 1; continue; }
        if (!strcmp(a, "--variant") || !strcmp(a, "--stop") || !strcmp(a, "--step") || !strcmp(a, "--set")) {
            if (i + 1 >= argc) usage("option %s needs a value", a);
            const char *v = argv[++i];
            if (!strcmp(a, "--variant")) variant = v;
            else if (!strcmp(a, "--set")) PUSH(sets, n_sets, (char *)v);
            else if (!parse_real(v, !strcmp(a, "--stop") ? &stop : &step)) usage("not a number: %s", v);
            continue;
        }
        if (a[0] == '-' && a[1]) usage("unknown option %s", a);
        if (ssp) usage("more than one SSP given (%s)", a);
        ssp = a;
    }
    if (!ssp) usage("no SSP given%s", "");
    if (!(step > 0.0 && isfinite(step))) die(EXIT_USAGE, "--step %.17g s must be a positive finite number", step);
    atexit(cleanup);
    if (!(tmp_root = host_make_temp_dir("ssp_host_")))
        die(EXIT_INPUT, "cannot create a temporary folder: %s", strerror(errno));

    /* the SSD */
    char *root = NULL, *ssd = NULL;
    size_t len = strlen(ssp);
    if (is_dir(ssp)) root = xstrdup(ssp);
    else if (is_file(ssp) && len > 4 && !strcmp(ssp + len - 4, ".ssd")) {
        if (variant) usage("--variant with an .ssd file (%s): give the SSP folder", ssp);
        ssd = xstrdup(ssp);
    } else if (is_file(ssp)) {
        root = xprintf("%s/ssp", tmp_root);
        unzip_to(ssp, root, "SSP archive (.ssp)");
    } else die(EXIT_INPUT, "%s: no such SSD folder, .ssp archive or .ssd file", ssp);
    if (!ssd) {
        ssd = variant ? find_variant(root, variant) : xprintf("%s/SystemStructure.ssd", root);
        if (!is_file(ssd)) die(EXIT_INPUT, "%s: no such file (an SSP folder has a SystemStructure.ssd)", ssd);
    }
    read_ssd(ssd);

    /* --set comp.name=value: after the bindings, in order */
    for (size_t i = 0; i < n_sets; i++) {
        char *s = xstrdup(sets[i]), *eq = strchr(s, '='), *dot = strchr(s, '.');
        if (!eq || !dot || dot > eq || dot == s || dot + 1 == eq) usage("--set takes comp.name=VALUE, got %s", sets[i]);
        *eq = *dot = '\0';
        size_t ui = unit_index(s);
        if (ui == (size_t)-1) {
            char *names = xstrdup("");
            for (size_t j = 0; j < n_units; j++) {
                char *more = xprintf("%s%s%s", names, j ? ", " : "", units[j].name);
                free(names);
                names = more;
            }
            die(EXIT_INPUT, "--set names the unknown component '%s'; components: %s", s, names);
        }
        double v;
        if (!parse_real(eq + 1, &v)) usage("--set value is not a number: %s", sets[i]);
        add_param(&units[ui], dot + 1, v, 0, NULL);   /* origin NULL: checked as an override */
    }

    double start = de_start;
    if (isnan(stop)) stop = de_stop;
    double span = stop - start, n_real = nearbyint(span / step);   /* round half to even, as round() */
    if (!(n_real >= 0) || fabs(n_real * step - span) > 1e-9 * fmax(1.0, fabs(stop)) || n_real > 1e12)
        die(EXIT_USAGE, "stop - start = %.17g s is not a non-negative whole number of steps of %.17g s", span, step);
    long long n_steps = (long long)n_real;

    /* the FMUs: unzip, read, load, check the wiring, instantiate, set the parameters, initialise */
    for (size_t i = 0; i < n_units; i++) load(&units[i], i);
    check_wiring(ssd);
    for (size_t i = 0; i < n_units; i++) instantiate(&units[i]);
    for (size_t i = 0; i < n_units; i++) {
        Unit *u = &units[i];
        fmi2Status s = u->SetupExperiment(u->c, fmi2False, 0.0, start, fmi2True, stop);
        if (s > fmi2Warning) fmi_failed(u, s, "fmi2SetupExperiment", 1, start);
        if ((s = u->EnterInitializationMode(u->c)) > fmi2Warning) fmi_failed(u, s, "fmi2EnterInitializationMode", 1, start);
        if ((s = u->ExitInitializationMode(u->c)) > fmi2Warning) fmi_failed(u, s, "fmi2ExitInitializationMode", 1, start);
    }
    for (size_t i = 0; i < n_units; i++) read_outputs(&units[i], start);

    /* the schedule (usmforce.cosim.schedule.build_schedule) */
    size_t *first = xmalloc(n_units * sizeof *first), *rest = xmalloc(n_units * sizeof *rest);
    size_t n_first = 0, n_rest = 0;
    if (!jacobi) {
        int *pending = xmalloc(n_units * sizeof *pending);
        size_t n_pending = 0;
        for (size_t i = 0; i < n_units; i++) { pending[i] = units[i].feedthrough; n_pending += (size_t)pending[i]; }
        while (n_pending) {
            int *ready = xmalloc(n_units * sizeof *ready);
            int any = 0;
            for (size_t i = 0; i < n_units; i++) {
                ready[i] = pending[i];
                for (size_t j = 0; ready[i] && j < units[i].n_in; j++)
                    if (pending[units[i].in_src[j]] && units[i].in_src[j] != i) ready[i] = 0;
                any |= ready[i];
            }
            if (!any) {
                char names[2048] = "";
                for (size_t i = 0; i < n_units; i++)
                    if (pending[i]) { size_t n = strlen(names); snprintf(names + n, sizeof names - n, "%s%s", n ? ", " : "", units[i].name); }
                die(EXIT_INPUT, "algebraic loop between FMUs with direct feedthrough: %s", names);
            }
            for (size_t i = 0; i < n_units; i++)
                if (ready[i]) { first[n_first++] = i; pending[i] = 0; n_pending--; }
            free(ready);
        }
        free(pending);
    }
    for (size_t i = 0; i < n_units; i++) {
        int in_first = 0;
        for (size_t j = 0; j < n_first; j++) in_first |= first[j] == i;
        if (!in_first) rest[n_rest++] = i;
    }

    /* the loop (usmforce.cosim.stepping.run) */
    printf("time");
    for (size_t i = 0; i < n_units; i++)
        for (size_t j = 0; j < units[i].n_out; j++) printf(",%s.%s", units[i].name, units[i].outputs[j]);
    putchar('\n');
    for (long long k = 0; k <= n_steps; k++) {
        double t = start + (double)k * step;
        if (jacobi) {
            for (size_t i = 0; i < n_units; i++) set_inputs(&units[i], t);
            print_row(t);
            if (k == n_steps) break;
            double t_next = start + (double)(k + 1) * step;
            for (size_t i = 0; i < n_units; i++) advance(&units[i], t, step, t_next);
        } else {
            for (size_t j = 0; j < n_first; j++) { set_inputs(&units[first[j]], t); advance(&units[first[j]], t, step, t); }
            print_row(t);
            if (k == n_steps) break;
            double t_next = start + (double)(k + 1) * step;
            for (size_t j = 0; j < n_rest; j++) { set_inputs(&units[rest[j]], t); advance(&units[rest[j]], t, step, t_next); }
        }
    }
    if (fflush(stdout) || ferror(stdout)) die(EXIT_INPUT, "cannot write the results: %s", strerror(errno));
    if (pause_at_end) {
        fprintf(stderr, "ssp_host: paused (pid %ld); a line on stdin goes on\n", host_pid());
        fflush(stderr);
        int ch;
        while ((ch = getchar()) != EOF && ch != '\n') {}
    }
    cleanup();
    return 0;
}
