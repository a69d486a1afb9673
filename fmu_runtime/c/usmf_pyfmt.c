/* usmf_pyfmt: Python's repr(float) and format(x, ".pg") in C (see usmf_pyfmt.h). */
#include "usmf_pyfmt.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

/* The shortest round-tripping significant digits of x > 0 (finite): digits[] without a point,
 * and the decimal exponent decpt such that x = 0.d1d2d3... * 10^decpt (David Gay's mode 0,
 * as CPython's float_repr_style 'short' uses). glibc's printf is correctly rounded, so the
 * %.*e string with the fewest digits that reads back as x is the nearest such string; at a
 * power of two the gap below x is half the gap above, so the neighbour above is tried too. */
static int shortest_digits(double x, char *digits, int *decpt) {
    char tmp[40];
    for (int prec = 0; prec < 17; prec++) {
        snprintf(tmp, sizeof tmp, "%.*e", prec, x);
        if (strtod(tmp, NULL) != x) {
            /* the decimal one unit above in the last digit may still read back as x */
            char up[40];
            char *e = strchr(tmp, 'e');
            int exp10 = atoi(e + 1);
            char mant[24];
            size_t m = 0;
            for (char *p = tmp; p < e; p++)
                if (*p != '.') mant[m++] = *p;
            mant[m] = '\0';
            int carry = 1;
            for (size_t i = m; i-- > 0 && carry;) {
                if (mant[i] == '9') mant[i] = '0';
                else { mant[i]++; carry = 0; }
            }
            if (carry) { memmove(mant + 1, mant, m + 1); mant[0] = '1'; mant[m] = '\0'; exp10++; }
            snprintf(up, sizeof up, "%c.%se%d", mant[0], mant + 1, exp10);
            if (strtod(up, NULL) == x) {
                strcpy(digits, mant);
                *decpt = exp10 + 1;
                goto strip;
            }
            continue;
        }
        {
            char *e = strchr(tmp, 'e');
            size_t m = 0;
            for (char *p = tmp; p < e; p++)
                if (*p != '.') digits[m++] = *p;
            digits[m] = '\0';
            *decpt = atoi(e + 1) + 1;
        }
        goto strip;
    }
    snprintf(tmp, sizeof tmp, "%.16e", x);
    {
        char *e = strchr(tmp, 'e');
        size_t m = 0;
        for (char *p = tmp; p < e; p++)
            if (*p != '.') digits[m++] = *p;
        digits[m] = '\0';
        *decpt = atoi(e + 1) + 1;
    }
strip:
    {
        size_t m = strlen(digits);
        while (m > 1 && digits[m - 1] == '0') digits[--m] = '\0';
    }
    return 0;
}

char *usmf_repr(double x, char *buf, size_t n) {
    char out[64];
    if (isnan(x)) { snprintf(buf, n, "nan"); return buf; }
    if (isinf(x)) { snprintf(buf, n, x > 0 ? "inf" : "-inf"); return buf; }
    if (x == 0.0) { snprintf(buf, n, signbit(x) ? "-0.0" : "0.0"); return buf; }
    char digits[24];
    int decpt;
    shortest_digits(fabs(x), digits, &decpt);
    int nd = (int)strlen(digits);
    char *o = out;
    if (x < 0) *o++ = '-';
    if (decpt <= -4 || decpt > 16) {
        /* d.ddd e[+-]XX, at least two exponent digits (no ".0" in this form) */
        *o++ = digits[0];
        if (nd > 1) {
            *o++ = '.';
            memcpy(o, digits + 1, (size_t)(nd - 1));
            o += nd - 1;
        }
        int e = decpt - 1;
        sprintf(o, "e%c%02d", e < 0 ? '-' : '+', e < 0 ? -e : e);
    } else if (decpt <= 0) {
        *o++ = '0';
        *o++ = '.';
        for (int i = 0; i < -decpt; i++) *o++ = '0';
        memcpy(o, digits, (size_t)nd);
        o += nd;
        *o = '\0';
    } else if (decpt >= nd) {
        memcpy(o, digits, (size_t)nd);
        o += nd;
        for (int i = nd; i < decpt; i++) *o++ = '0';
        *o++ = '.';
        *o++ = '0';
        *o = '\0';
    } else {
        memcpy(o, digits, (size_t)decpt);
        o += decpt;
        *o++ = '.';
        memcpy(o, digits + decpt, (size_t)(nd - decpt));
        o += nd - decpt;
        *o = '\0';
    }
    snprintf(buf, n, "%s", out);
    return buf;
}

char *usmf_fmt_g(double x, int precision, char *buf, size_t n) {
    if (isnan(x)) snprintf(buf, n, "nan");
    else snprintf(buf, n, "%.*g", precision, x);
    return buf;
}
