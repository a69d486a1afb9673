/*
 * ITSMC: integral terminal sliding mode impedance control, the paper's baseline (46) with the
 * adaptive law (41); C99 twin of controller_fmu/itsmc.py, bit for bit.
 *
 *   de_l = K_f e_f + K_i e_p - B_i e_l,  B_i = C_i = c_i/m_i,  z = de_p + e_l            (18), (42)
 *   sigma = k_1 (z - z(0)) + int (z + k_2 sig(z)^rho) dt                                   (19)
 *   u = (1/b)[c_n v + k_n x + f - K_s^ sign(sigma)] + (m_n/b)(-Lambda de_p - de_l)
 *       - m_n/(b k_1) [z + k_2 sig(z)^rho]                                                (46)
 *   K_s^' = Proj_[K_s_min, K_s_max]( gamma k_1/m_n |sigma| )                               (41)
 *
 * Notation
 * | symbol    | code     | unit            | meaning                                   |
 * |-----------|----------|-----------------|-------------------------------------------|
 * | z         | z        | m/s             | auxiliary variable (18)                   |
 * | sigma     | sigma    | m               | integral terminal sliding function (19)   |
 * | k_1       | k_1      | s               | (19)                                      |
 * | k_2       | k_2      | (m/s)^(1-rho)   | (19)                                      |
 * | rho       | rho      | 1               | (19), in (0, 1)                           |
 * | Lambda    | Lambda   | 1/s             | velocity term of (46)                     |
 * | K_s^      | K_s_hat  | N               | adaptive switching gain (41)              |
 * | gamma     | gamma    | N kg/(m s^2)    | adaptation gain (41)                      |
 *
 * Anti-windup: conditional integration of the sigma integral; K_s^ frozen while saturated.
 */
#include "itsmc.h"

#include <math.h>
#include <string.h>

void ITSMC_init(ITSMC_State *s, const ITSMC_Params *p)
{
    USM_LAW_INIT(s, p);
    usm_sliding_reset(&s->sl);
    s->K_s_hat = p->K_s0;
    s->z = s->sigma = s->eps_bar = s->e_l = s->e_f = 0.0;
}

static int control(void *law, const void *params, double h, double x, double v, double f, double f_ref,
                   double *u_un, usm_Update *up, int *n_up)
{
    ITSMC_State *s = law;
    const ITSMC_Params *p = params;
    usm_Impedance *imp = &s->base.imp;
    double e_p, e_f, de_l, e_l, z, sz, sigma, s_sw, u_rest;
    const double k_1 = p->k_1, k_2 = p->k_2, rho = p->rho;
    const double m_n = p->m_n, b = p->b_n;

    usm_imp_errors(imp, x, f, f_ref, &e_p, &e_f, &de_l);        /* (3), (42) */
    e_l = imp->e_l;
    sigma = usm_sliding(&s->sl, &s->base, v, e_l, k_1, rho, &z, &sz);     /* (18), (19) */
    s_sw = usm_sign(sigma);
    if (b * k_1 == 0.0) return USM_ZERO_DIVISION;               /* b_n k_1 underflows to 0 */
    u_rest = ((p->c_n * v + p->k_n * x + f) / b + m_n / b * (-p->Lambda * v - de_l)
              - m_n / (b * k_1) * (z + k_2 * sz));              /* (46) without the switching term */
    *u_un = u_rest - s->K_s_hat * s_sw / b;                     /* (46) */

    /* an increase of sigma pushes u down through -K_s^ sign(sigma)/b */
    up[0] = usm_sliding_update(&s->sl, h, z, k_2, sz);          /* (19) */
    *n_up = 1;
    usm_imp_advance(imp, e_p, e_f, h);                          /* (42) */

    s->z = z;
    s->sigma = sigma;
    s->e_l = e_l;
    s->e_f = e_f;
    s->eps_bar = usm_imp_eps_bar(imp, e_p, v, s->base.diff.a_hat, e_f);  /* (17) */
    return USM_OK;
}

USM_ADAPTIVE_GAIN(ITSMC, sigma)   /* adapt: K_s^' = Proj(gamma k_1/m_n |sigma|) (41); check_gain */

USM_LAW_DEFINE(ITSMC, control, adapt, check_gain)   /* ITSMC_step, ITSMC_check_state (common.h) */
