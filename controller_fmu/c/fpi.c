/*
 * FPI: a plain PI force loop, the project's sanity baseline (not in the paper, so no equation
 * numbers); C99 twin of controller_fmu/fpi.py, bit for bit.
 *
 *   e = f_ref - f                                  force error [N]
 *   u = K_P e + K_I I,   I' = e                    |u| <= u_max
 * I: forward Euler, frozen while the output is saturated and the error would drive it further
 * (conditional anti-windup); I(0) = 0. The position x is not used.
 *
 * | symbol | code  | unit    | meaning                  |
 * |--------|-------|---------|--------------------------|
 * | K_P    | K_P   | V/N     | proportional gain        |
 * | K_I    | K_I   | V/(N s) | integral gain            |
 * | I      | I     | N s     | integral of the error    |
 */
#include "fpi.h"

#include <math.h>
#include <stdio.h>
#include <string.h>

/* FPI_check (no cross checks) is generated from the Python validator: usmforce.tools.native_sources.law_check */

void FPI_init(FPI_State *s, const FPI_Params *p)
{
    memset(s, 0, sizeof *s);   /* padding too: two saved states of equal runs are equal bytes */
    (void)p;
    s->I = 0.0;
    s->u = 0.0;
}

int FPI_step(FPI_State *s, const FPI_Params *p, double h, double x, double f, double f_ref, double *u)
{
    double e, u_un;
    (void)x;
    *u = NAN;
    if (!(h > 0.0 && isfinite(h))) return USM_BAD_STEP;         /* check_step */
    e = f_ref - f;                                              /* force error */
    u_un = p->K_P * e + p->K_I * s->I;                          /* PI */
    if (fabs(u_un) <= p->u_max || e * u_un < 0.0)               /* conditional anti-windup */
        s->I += h * e;
    s->u = usm_saturate(u_un, p->u_max);
    *u = s->u;
    return USM_OK;
}

/* ---- a state from an FMU state ------------------------------------------------------------- */
int FPI_check_state(const FPI_State *s, const FPI_Params *p, char *msg, size_t n)
{
    if (fabs(s->u) > p->u_max) {   /* u is saturated (a NaN u: a failed step) */
        snprintf(msg, n, "its command |u| is above u_max");
        return 1;
    }
    return 0;
}

double FPI_output(const FPI_State *s)
{
    return s->u;
}
