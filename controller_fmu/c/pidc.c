/*
 * PIDC: position-based impedance control, the paper's baseline (44); C99 twin of
 * controller_fmu/pidc.py, bit for bit.
 *
 *   m_i x_r'' + c_i x_r' + k_i (x_r - x_d) = -k_f e_f,       e_f = f - f_ref              (3)
 *   u = -K_P e - K_I int e dt - K_D e',   e = x - x_r,  e' = v - x_r'                   (44)
 * The reference model: trapezoidal rule with e_f held over the step; the PID integral: forward
 * Euler. Initial conditions (bumpless): x_r(0) = x(0), x_r'(0) = 0,
 * int e(0) = -(k_n x(0) + f(0)) / (b_n K_I) (0 when K_I = 0). Anti-windup: conditional
 * integration of the integral and of each reference-model state.
 *
 * Notation
 * | symbol   | code      | unit      | meaning                               |
 * |----------|-----------|-----------|---------------------------------------|
 * | x_r, v_r | x_r, v_r  | m, m/s    | impedance position reference (3)      |
 * | e        | e         | m         | x - x_r                               |
 * | K_P      | K_P       | V/m       | proportional gain (44)                |
 * | K_I      | K_I       | V/(m s)   | integral gain (44)                    |
 * | K_D      | K_D       | V s/m     | derivative gain (44)                  |
 */
#include "pidc.h"

#include <math.h>
#include <string.h>

void PIDC_init(PIDC_State *s, const PIDC_Params *p)
{
    USM_LAW_INIT(s, p);
    s->x_r = s->v_r = s->I_e = 0.0;
    s->e = s->e_f = 0.0;
}

/* Trapezoidal step of x_r' = v_r, v_r' = -K_i (x_r - x_d) - C_i v_r - K_f e_f. */
static void reference_step(const usm_Impedance *imp, double x_r, double v_r, double e_f, double h,
                           double *x_r1, double *v_r1)
{
    const double K_i = imp->K_i, C_i = imp->C_i;
    double y = x_r - imp->x_d;
    double w = -imp->K_f * e_f;
    double r0 = y + 0.5 * h * v_r;
    double r1 = -0.5 * h * K_i * y + (1.0 - 0.5 * h * C_i) * v_r + h * w;
    double det = 1.0 + 0.5 * h * C_i + 0.25 * h * h * K_i;
    double y1 = ((1.0 + 0.5 * h * C_i) * r0 + 0.5 * h * r1) / det;
    double v1 = (r1 - 0.5 * h * K_i * r0) / det;
    *x_r1 = y1 + imp->x_d;                                      /* (3) */
    *v_r1 = v1;                                                 /* (3) */
}

static int control(void *law, const void *params, double h, double x, double v, double f, double f_ref,
                   double *u_un, usm_Update *up, int *n_up)
{
    PIDC_State *s = law;
    const PIDC_Params *p = params;
    double e_f, e, I_e, x_r, v_r;
    const double K_P = p->K_P, K_I = p->K_I, K_D = p->K_D;

    if (s->base.first) {
        if (p->K_I > 0.0 && p->b_n * p->K_I == 0.0) return USM_ZERO_DIVISION;   /* b_n K_I underflows to 0 */
        s->x_r = x;
        s->v_r = 0.0;
        s->I_e = p->K_I > 0.0 ? -(p->k_n * x + f) / (p->b_n * p->K_I) : 0.0;
        s->base.first = 0;
    }
    e_f = f - f_ref;                                            /* (3) */
    e = x - s->x_r;
    *u_un = -K_P * e - K_I * s->I_e - K_D * (v - s->v_r);       /* (44) */

    /* the updates and their effects on u: du/dI_e = -K_I, du/dx_r = K_P, du/dv_r = K_D */
    I_e = s->I_e + h * e;
    reference_step(&s->base.imp, s->x_r, s->v_r, e_f, h, &x_r, &v_r);
    up[0] = (usm_Update){&s->I_e, I_e, {-K_I * (I_e - s->I_e), 0.0}, 1};
    up[1] = (usm_Update){&s->x_r, x_r, {K_P * (x_r - s->x_r), 0.0}, 1};
    up[2] = (usm_Update){&s->v_r, v_r, {K_D * (v_r - s->v_r), 0.0}, 1};
    *n_up = 3;
    s->e = e;
    s->e_f = e_f;
    return USM_OK;
}

USM_LAW_DEFINE(PIDC, control, NULL, NULL)   /* PIDC_step, PIDC_check_state (common.h) */
