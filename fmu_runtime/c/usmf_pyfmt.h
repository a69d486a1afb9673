/* usmf_pyfmt: numbers formatted as Python formats them, for messages equal to the Python FMUs'.
 *
 * - usmf_repr(x): repr(float) (Python >= 3.1): the shortest digit string that reads back as x
 *   (correctly rounded, ties to the closest), in fixed notation when its decimal exponent is
 *   in [-4, 16), else d.ddde+XX; "inf", "-inf", "nan", "-0.0"; a trailing ".0" on integers.
 * - usmf_fmt_g(x, p): format(x, ".<p>g"), C's %.<p>g except that every NaN is "nan".
 * Both write at most n bytes (NUL included) and return buf.
 */
#ifndef USMF_PYFMT_H
#define USMF_PYFMT_H

#include <stddef.h>

#include "usmf_ns.h"   /* the external names are the model's: <MODEL>_usmf_repr */
#define usmf_repr USMF_NS(usmf_repr)
#define usmf_fmt_g USMF_NS(usmf_fmt_g)

#define USMF_NUM_LEN 32   /* enough for every repr() and %.6g of a double */

char *usmf_repr(double x, char *buf, size_t n);
char *usmf_fmt_g(double x, int precision, char *buf, size_t n);

#endif
