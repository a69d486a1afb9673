/* usmf_pymath: Python's float operations where they differ from plain C, for cores equal to the
 * Python cores bit for bit, including the exceptions Python raises.
 *
 * Each function returns Python's value; where Python raises, it records the exception in *e
 * (the first one only: Python stops there) and returns what C computes, so that the caller can
 * finish its arithmetic and report e. The exception text is Python's: "<Type>: <str(exc)>".
 *   usmf_py_pow   x ** y  (Objects/floatobject.c float_pow: its special cases, then libm pow,
 *                          errno ERANGE on a non-zero result -> OverflowError)
 *   usmf_py_exp   math.exp  (Modules/mathmodule.c math_1, can_overflow)
 *   usmf_py_sin   math.sin  (math_1: sin(+-inf) -> ValueError)
 *   usmf_py_fmod  math.fmod (fmod(x, +-inf) = x; NaN from non-NaN -> ValueError)
 *   usmf_py_round round(x) as a float: round half to even; through an int, so -0.0 becomes 0.0;
 *                 inf -> OverflowError, NaN -> ValueError (PyLong_FromDouble)
 *   usmf_py_ceil  math.ceil(x) as a float (an int in Python; inf, NaN raise as above)
 * Header only (static inline); needs libm.
 */
#ifndef USMF_PYMATH_H
#define USMF_PYMATH_H

#include <errno.h>
#include <math.h>
#include <stddef.h>

typedef struct {
    const char *type;   /* NULL: no exception */
    const char *text;
} usmf_PyError;

static inline void usmf_py_raise(usmf_PyError *e, const char *type, const char *text) {
    if (e && !e->type) { e->type = type; e->text = text; }
}

static const char USMF_ERANGE_TEXT[] = "(34, 'Numerical result out of range')";

static inline int usmf_is_odd_integer(double y) {
    /* Python's DOUBLE_IS_ODD_INTEGER: fmod(fabs(y), 2.0) == 1.0 */
    return fmod(fabs(y), 2.0) == 1.0;
}

static inline double usmf_py_pow(double iv, double iw, usmf_PyError *e) {
    int negate_result = 0;
    if (iw == 0.0) return 1.0;
    if (isnan(iv)) return iv;
    if (isnan(iw)) return iv == 1.0 ? 1.0 : iw;
    if (isinf(iw)) {
        iv = fabs(iv);
        if (iv == 1.0) return 1.0;
        if ((iw > 0.0) == (iv > 1.0)) return fabs(iw);
        return 0.0;
    }
    if (isinf(iv)) {
        int odd = usmf_is_odd_integer(iw);
        if (iw > 0.0) return odd ? iv : fabs(iv);
        return odd ? copysign(0.0, iv) : 0.0;
    }
    if (iv == 0.0) {
        int odd = usmf_is_odd_integer(iw);
        if (iw < 0.0) {
            usmf_py_raise(e, "ZeroDivisionError", "0.0 cannot be raised to a negative power");
            return INFINITY;
        }
        return odd ? iv : 0.0;
    }
    if (iv < 0.0) {
        if (iw != floor(iw)) {
            /* Python returns a complex number here; no core of this project takes this branch */
            usmf_py_raise(e, "TypeError", "negative number to a fractional power (complex result)");
            return NAN;
        }
        iv = -iv;
        negate_result = usmf_is_odd_integer(iw);
    }
    if (iv == 1.0) return negate_result ? -1.0 : 1.0;
    errno = 0;
    double ix = pow(iv, iw);
    /* _Py_ADJUST_ERANGE1 */
    if (errno == 0) {
        if (ix == HUGE_VAL || ix == -HUGE_VAL) errno = ERANGE;
    } else if (errno == ERANGE && ix == 0.0) {
        errno = 0;
    }
    if (negate_result) ix = -ix;
    if (errno != 0) {
        if (errno == ERANGE) usmf_py_raise(e, "OverflowError", USMF_ERANGE_TEXT);
        else usmf_py_raise(e, "ValueError", "(33, 'Numerical argument out of domain')");
    }
    return ix;
}

/* math_1's checks after r = f(x) */
static inline double usmf_py_math1(double x, double r, int can_overflow, usmf_PyError *e) {
    if (isnan(r) && !isnan(x)) usmf_py_raise(e, "ValueError", "math domain error");
    else if (isinf(r) && isfinite(x)) {
        if (can_overflow) usmf_py_raise(e, "OverflowError", "math range error");
        else usmf_py_raise(e, "ValueError", "math domain error");
    }
    return r;
}

static inline double usmf_py_exp(double x, usmf_PyError *e) { return usmf_py_math1(x, exp(x), 1, e); }
static inline double usmf_py_sin(double x, usmf_PyError *e) { return usmf_py_math1(x, sin(x), 0, e); }

static inline double usmf_py_fmod(double x, double y, usmf_PyError *e) {
    if (isinf(y) && isfinite(x)) return x;
    double r = fmod(x, y);
    if (isnan(r) && !isnan(x) && !isnan(y)) usmf_py_raise(e, "ValueError", "math domain error");
    return r;
}

/* the float an int made by PyLong_FromDouble(v) converts back to (v integral) */
static inline double usmf_py_int_float(double v, usmf_PyError *e) {
    if (isinf(v)) { usmf_py_raise(e, "OverflowError", "cannot convert float infinity to integer"); return v; }
    if (isnan(v)) { usmf_py_raise(e, "ValueError", "cannot convert float NaN to integer"); return v; }
    return v == 0.0 ? 0.0 : v;   /* an int has no sign of zero */
}

static inline double usmf_py_round(double x, usmf_PyError *e) {
    /* float.__round__(None): round(), and 2 round(x / 2) on a half-way case */
    double rounded = round(x);
    if (fabs(x - rounded) == 0.5) rounded = 2.0 * round(x / 2.0);
    return usmf_py_int_float(rounded, e);
}

static inline double usmf_py_ceil(double x, usmf_PyError *e) {
    return usmf_py_int_float(ceil(x), e);
}

#endif
