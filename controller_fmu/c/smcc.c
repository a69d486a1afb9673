/*
 * SMCC: sliding-mode impedance control after Liaw & Shirinzadeh [25], the paper's baseline (45);
 * C99 twin of controller_fmu/smcc.py, bit for bit.
 *
 *   u = (1/b)[c_n v + k_n x + f - k_s sigma - d sign(sigma)] + (m_n/b)(x_d'' - xi')       (45)
 *   sigma = de_p + xi,   xi' = -alpha xi + k_p e_p + k_v de_p + K_f e_f                  (45)
 * with the impedance fixing k_p = K_i = k_i/m_i, k_v = C_i - alpha (derived, not free gains),
 * x_d'' = 0. xi: exact ZOH update; conditional update while saturated.
 *
 * Notation
 * | symbol | code   | unit         | meaning                                         |
 * |--------|--------|--------------|-------------------------------------------------|
 * | sigma  | sigma  | m/s          | sliding variable (45)                           |
 * | xi     | xi     | m/s          | impedance filter state (45)                     |
 * | alpha  | alpha  | 1/s          | filter pole (45)                                |
 * | k_p    | k_p    | 1/s^2        | = k_i/m_i (derived)                             |
 * | k_v    | k_v    | 1/s          | = c_i/m_i - alpha (derived)                     |
 * | k_s    | k_s    | N s/m        | linear sliding gain (45)                        |
 * | d      | d      | N            | switching gain (45), bound of |f_t|             |
 */
#include "smcc.h"

#include <math.h>
#include <stdio.h>
#include <string.h>

void SMCC_init(SMCC_State *s, const SMCC_Params *p)
{
    USM_LAW_INIT(s, p);
    s->k_p = s->base.imp.K_i;                                   /* derived */
    s->k_v = s->base.imp.C_i - p->alpha;                        /* derived */
    s->xi = 0.0;
    s->sigma = s->e_f = 0.0;
}

static int control(void *law, const void *params, double h, double x, double v, double f, double f_ref,
                   double *u_un, usm_Update *up, int *n_up)
{
    SMCC_State *s = law;
    const SMCC_Params *p = params;
    double e_p, e_f, sigma, w, dxi, xi, dxi_;
    const double m_n = p->m_n, b = p->b_n, alpha = p->alpha;

    s->base.first = 0;
    e_p = x - p->x_d;                                           /* (3) */
    e_f = f - f_ref;                                            /* (3) */
    sigma = v + s->xi;                                          /* (45) */
    w = s->k_p * e_p + s->k_v * v + s->base.imp.K_f * e_f;      /* (45) */
    dxi = -alpha * s->xi + w;                                   /* (45) */
    *u_un = ((p->c_n * v + p->k_n * x + f - p->k_s * sigma - p->d * usm_sign(sigma)) / b
             - m_n / b * dxi);                                  /* (45) */
    xi = usm_first_order_step(s->xi, alpha, w, h);
    /* the change of xi moves u through (-k_s + m_n alpha) dxi / b and, in direction, through
     * -d sign(sigma): xi is updated only if neither deepens the saturation */
    dxi_ = xi - s->xi;
    up[0] = (usm_Update){&s->xi, xi, {(-p->k_s + m_n * alpha) * dxi_ / b, -p->d * dxi_}, 2};
    *n_up = 1;
    s->sigma = sigma;
    s->e_f = e_f;
    return USM_OK;
}

/* ---- a state from an FMU state: the derived k_p, k_v (the usm_Base part: USM_LAW_DEFINE) ---- */
static int check_derived(const void *law, const void *fresh_law, const void *params, char *msg, size_t n)
{
    const SMCC_State *s = law, *fresh = fresh_law;
    (void)params;
    if (memcmp(&s->k_p, &fresh->k_p, sizeof s->k_p) || memcmp(&s->k_v, &fresh->k_v, sizeof s->k_v)) {
        snprintf(msg, n, "k_p and k_v are not those of its parameters");
        return 1;
    }
    return 0;
}

USM_LAW_DEFINE(SMCC, control, NULL, check_derived)   /* SMCC_step, SMCC_check_state (common.h) */
