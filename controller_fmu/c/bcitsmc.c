/*
 * BCITSMC: integral backstepping impedance control with an integral terminal sliding function
 * (paper section IV, equations (16)-(43)); C99 twin of controller_fmu/bcitsmc.py, bit for bit.
 *
 *   e_p = x - x_d,  e_f = f - f_ref                                                      (3)
 *   eps_bar = dde_p + C_i de_p + K_i e_p + K_f e_f                                      (17)
 *   de_l = K_f e_f + K_i e_p - B_i e_l,  B_i = C_i = c_i/m_i,  z = de_p + e_l            (18), (42)
 *   sigma_1 = k_1 (z - z(0)) + int (z + k_2 sig(z)^rho) dt                              (19)
 *   sigma_2 = k_1 z' + z + k_2 sig(z)^rho,  z' = dde_p + de_l                           (21), (22)
 *   chi_1 = int sigma_1 dt                                                              (23)
 *   phi = -xi_1 sigma_1 - lambda_1 chi_1                                                (26)
 *   eps = sigma_2 - phi,  chi_2 = int eps dt = sigma_1 + int (xi_1 sigma_1 + lambda_1 chi_1) dt   (27)
 *   u = (1/b)[c_n v + k_n x + f - int K_s^ sign(eps) dt] + (m_n/b)(-de_l)
 *       - m_n/(b k_1) [z + k_2 sig(z)^rho - phi + chi_1 + xi_2 chi_2 + lambda_2 int chi_2 dt]   (43)
 *   K_s^' = Proj_[K_s_min, K_s_max]( gamma k_1/m_n |eps| )                              (33), (41)
 *
 * Notation
 * | symbol        | code         | unit           | meaning                                   |
 * |---------------|--------------|----------------|-------------------------------------------|
 * | x, v, a       | x, v, a      | m, m/s, m/s^2  | measured position, estimated vel./accel.  |
 * | z             | z            | m/s            | auxiliary variable (18)                   |
 * | k_1, k_2, rho | k_1, k_2, rho| s, (m/s)^(1-rho), 1 | sliding function (19), rho in (0, 1) |
 * | sigma_1       | sigma_1      | m              | integral terminal sliding function (19)   |
 * | sigma_2       | sigma_2      | m/s            | its derivative (22)                       |
 * | chi_1, chi_2  | chi_1, chi_2 | m s, m         | integral errors (23), (27)                |
 * | xi_1, xi_2    | xi_1, xi_2   | 1/s            | backstepping gains (26), (43)             |
 * | lambda_1, lambda_2 | lambda_1, lambda_2 | 1/s^2 | integral gains (24), (30)             |
 * | phi, eps      | phi, eps     | m/s            | virtual control (26), backstepping error (27) |
 * | K_s^, gamma   | K_s_hat, gamma | N/s, N kg/(m s^2) | adaptive bound (33) and its gain       |
 *
 * Anti-windup: conditional integration per integrator (sigma, chi_1, chi_2, int chi_2,
 * int K_s^ sign(eps)); K_s^ frozen while the unsaturated u exceeds u_max.
 */
#include "bcitsmc.h"

#include <math.h>
#include <string.h>

void BCITSMC_init(BCITSMC_State *s, const BCITSMC_Params *p)
{
    USM_LAW_INIT(s, p);
    usm_sliding_reset(&s->sl);
    s->chi_1 = 0.0;
    s->J = 0.0;
    s->X_2 = 0.0;
    s->I_K = 0.0;
    s->K_s_hat = p->K_s0;
    s->z = s->sigma_1 = s->sigma_2 = s->phi = s->eps = s->chi_2 = 0.0;
    s->eps_bar = s->e_l = 0.0;
    s->e_f = 0.0;
}

static int control(void *law, const void *params, double h, double x, double v, double f, double f_ref,
                   double *u_un, usm_Update *up, int *n_up)
{
    BCITSMC_State *s = law;
    const BCITSMC_Params *p = params;
    usm_Impedance *imp = &s->base.imp;
    const double a = s->base.diff.a_hat;
    double e_p, e_f, de_l, e_l, z, sz, sigma_1, sigma_2, phi, eps, chi_2, u_ff, g;
    double chi_1, J, X_2, I_K;
    const double k_1 = p->k_1, k_2 = p->k_2, rho = p->rho;
    const double xi_1 = p->xi_1, xi_2 = p->xi_2, lambda_1 = p->lambda_1, lambda_2 = p->lambda_2;
    const double m_n = p->m_n, b = p->b_n;

    usm_imp_errors(imp, x, f, f_ref, &e_p, &e_f, &de_l);        /* (3), (42) */
    e_l = imp->e_l;
    sigma_1 = usm_sliding(&s->sl, &s->base, v, e_l, k_1, rho, &z, &sz);   /* (18), (19) */
    sigma_2 = k_1 * (a + de_l) + z + k_2 * sz;                  /* (21), (22) */
    phi = -xi_1 * sigma_1 - lambda_1 * s->chi_1;                /* (26) */
    eps = sigma_2 - phi;                                        /* (27) */
    chi_2 = sigma_1 + s->J;                                     /* chi_2 = int eps dt */
    u_ff = (p->c_n * v + p->k_n * x + f) / b - m_n / b * de_l;  /* (43), first terms */
    if (b * k_1 == 0.0) return USM_ZERO_DIVISION;               /* b_n k_1 underflows to 0 */
    g = m_n / (b * k_1);
    *u_un = u_ff - s->I_K / b - g * (z + k_2 * sz - phi + s->chi_1 + xi_2 * chi_2
                                     + lambda_2 * s->X_2);     /* (43) */

    /* tentative integrator updates over [t_k, t_k + h); du/d(state) < 0 for every one, so an
     * update's effect on u has the sign of -(new - old) */
    up[0] = usm_sliding_update(&s->sl, h, z, k_2, sz);          /* (19) */
    chi_1 = s->chi_1 + h * sigma_1;
    J = s->J + h * (xi_1 * sigma_1 + lambda_1 * s->chi_1);
    X_2 = s->X_2 + h * chi_2;
    I_K = s->I_K + h * s->K_s_hat * usm_sign(eps);
    up[1] = (usm_Update){&s->chi_1, chi_1, {-(chi_1 - s->chi_1), 0.0}, 1};
    up[2] = (usm_Update){&s->J, J, {-(J - s->J), 0.0}, 1};
    up[3] = (usm_Update){&s->X_2, X_2, {-(X_2 - s->X_2), 0.0}, 1};
    up[4] = (usm_Update){&s->I_K, I_K, {-(I_K - s->I_K), 0.0}, 1};
    *n_up = 5;
    usm_imp_advance(imp, e_p, e_f, h);                          /* (42) */

    s->z = z;
    s->sigma_1 = sigma_1;
    s->sigma_2 = sigma_2;
    s->phi = phi;
    s->eps = eps;
    s->chi_2 = chi_2;
    s->eps_bar = usm_imp_eps_bar(imp, e_p, v, a, e_f);          /* (17) */
    s->e_l = e_l;
    s->e_f = e_f;
    return USM_OK;
}

USM_ADAPTIVE_GAIN(BCITSMC, eps)   /* adapt: K_s^' = Proj(gamma k_1/m_n |eps|) (33), (41); check_gain */

USM_LAW_DEFINE(BCITSMC, control, adapt, check_gain)   /* BCITSMC_step, BCITSMC_check_state (common.h) */
