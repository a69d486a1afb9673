/*
 * Shared parts of the force-control laws: C99 twin of controller_fmu/common.py, bit for bit.
 * See common.h for the contents and the notation; the equations keep the paper's numbers.
 * It mirrors common.py piece by piece, with the exact ParameterError texts of its cross checks.
 *
 * Correspondence with the Python (operation order kept term by term):
 * - Python float `**` with a positive base is libm pow(); math.exp is libm exp();
 * - Python's left-to-right evaluation of a + b + c is written with the same grouping;
 * - sums are left to right from 0.0, as common.py writes them (and as sum() did up to Python 3.11).
 */
#include "common.h"

#include "usmf_pyfmt.h"   /* usmf_repr: Python's repr of a float */

#include <math.h>
#include <stdio.h>
#include <string.h>

/* ---- elementary functions -------------------------------------------------------------------- */
double usm_sig(double x, double p)
{
    if (x > 0.0) return pow(x, p);          /* (19) */
    if (x < 0.0) return -pow(-x, p);        /* (19) */
    return 0.0;
}

double usm_first_order_step(double y, double a, double w, double h)
{
    double e;
    if (a <= 0.0) return y + h * w;
    e = exp(-a * h);
    return e * y + (1.0 - e) / a * w;
}

/* ---- differentiator ------------------------------------------------------------------------ */
/*
 *   xh' = vh + 3 w   (x - xh),  vh' = ah + 3 w^2 (x - xh),  ah' = w^3 (x - xh)
 * first-order hold between samples (exact for a ramp of slope s = (x_k - x_{k-1})/h):
 *   xi(t_k) = (x_k, s, 0) + Phi(h) [xi(t_{k-1}) - (x_{k-1}, s, 0)]
 *   Phi(h) = exp(-w h) (I + M h + M^2 h^2 / 2),  M = F + w I nilpotent
 */
void usm_diff_init(usm_Differentiator *d, double omega)
{
    memset(d, 0, sizeof *d);
    d->omega = omega;
    d->have_phi = 0;
    d->initialised = 0;
    d->x_hat = d->v_hat = d->a_hat = 0.0;
    d->x_prev = 0.0;
}

void usm_diff_reset(usm_Differentiator *d, double x0, double v0)
{
    d->x_hat = x0;
    d->v_hat = v0;
    d->a_hat = 0.0;
    d->x_prev = x0;
    d->initialised = 1;
}

static void diff_transition(usm_Differentiator *d, double h)
{
    double w, M[3][3], M2[3][3], e;
    int i, j, k;
    if (d->have_phi && h == d->h) return;
    w = d->omega;
    /* M = F + w I, F = [[-3w, 1, 0], [-3w^2, 0, 1], [-w^3, 0, 0]] */
    M[0][0] = -2.0 * w;      M[0][1] = 1.0; M[0][2] = 0.0;
    M[1][0] = -3.0 * w * w;  M[1][1] = w;   M[1][2] = 1.0;
    M[2][0] = -w * w * w;    M[2][1] = 0.0; M[2][2] = w;
    for (i = 0; i < 3; i++)
        for (j = 0; j < 3; j++) {
            double s = 0.0;                  /* sum() starts at 0 */
            for (k = 0; k < 3; k++) s = s + M[i][k] * M[k][j];
            M2[i][j] = s;
        }
    e = exp(-w * h);
    for (i = 0; i < 3; i++)
        for (j = 0; j < 3; j++)
            d->phi[i][j] = e * ((i == j ? 1.0 : 0.0) + M[i][j] * h + 0.5 * M2[i][j] * h * h);
    d->h = h;
    d->have_phi = 1;
}

void usm_diff_update(usm_Differentiator *d, double x, double h)
{
    double s, d0, d1, d2;
    if (!d->initialised) {
        usm_diff_reset(d, x, 0.0);
        return;
    }
    s = (x - d->x_prev) / h;
    d0 = d->x_hat - d->x_prev;
    d1 = d->v_hat - s;
    d2 = d->a_hat;
    diff_transition(d, h);
    d->x_hat = x + d->phi[0][0] * d0 + d->phi[0][1] * d1 + d->phi[0][2] * d2;
    d->v_hat = s + d->phi[1][0] * d0 + d->phi[1][1] * d1 + d->phi[1][2] * d2;
    d->a_hat = d->phi[2][0] * d0 + d->phi[2][1] * d1 + d->phi[2][2] * d2;
    d->x_prev = x;
}

/* ---- impedance error pieces ---------------------------------------------------------------- */
void usm_imp_init(usm_Impedance *imp, double x_d, double m_i, double c_i, double k_i, double k_f)
{
    imp->x_d = x_d;
    imp->C_i = c_i / m_i;                                           /* (17) */
    imp->K_i = k_i / m_i;                                           /* (17) */
    imp->K_f = k_f / m_i;                                           /* (17) */
    imp->B_i = imp->C_i;                                            /* required by (18) */
    imp->e_l = 0.0;
}

void usm_imp_errors(const usm_Impedance *imp, double x, double f, double f_ref,
                    double *e_p, double *e_f, double *de_l)
{
    *e_p = x - imp->x_d;                                            /* (3) */
    *e_f = f - f_ref;                                               /* (3) */
    *de_l = imp->K_f * *e_f + imp->K_i * *e_p - imp->B_i * imp->e_l;  /* (42) */
}

double usm_imp_eps_bar(const usm_Impedance *imp, double e_p, double de_p, double dde_p, double e_f)
{
    return dde_p + imp->C_i * de_p + imp->K_i * e_p + imp->K_f * e_f;  /* (17) */
}

void usm_imp_advance(usm_Impedance *imp, double e_p, double e_f, double h)
{
    imp->e_l = usm_first_order_step(imp->e_l, imp->B_i, imp->K_f * e_f + imp->K_i * e_p, h);  /* (42) */
}

/* ---- LawBase ------------------------------------------------------------------------------- */
void usm_base_init(usm_Base *b, double x_d, double m_i, double c_i, double k_i, double k_f,
                   double omega_d)
{
    memset(b, 0, sizeof *b);
    usm_imp_init(&b->imp, x_d, m_i, c_i, k_i, k_f);
    usm_diff_init(&b->diff, omega_d);
    /* reset(v0 = 0.0) */
    b->v0 = 0.0;
    b->first = 1;
    b->h_prev = 0.0;
    b->diff.initialised = 0;
    b->imp.e_l = 0.0;
    b->u = b->u_unsat = 0.0;
    b->saturated = 0;
}

double usm_base_sample(usm_Base *b, double x)
{
    if (b->first)
        usm_diff_reset(&b->diff, x, b->v0);
    else
        usm_diff_update(&b->diff, x, b->h_prev);
    return b->diff.v_hat;
}

/* ---- LawBase.step ---------------------------------------------------------------------------- */
int usm_law_step(usm_Base *base, void *law, const void *params, usm_Control control, usm_Adapt adapt,
                 double u_max, double h, double x, double f, double f_ref, double *u)
{
    usm_Update up[USM_MAX_UPDATES];
    double u_un;
    int n_up = 0, rc, i;
    *u = NAN;
    if (!(h > 0.0 && isfinite(h))) return USM_BAD_STEP;             /* check_step */
    rc = control(law, params, h, x, usm_base_sample(base, x), f, f_ref, &u_un, up, &n_up);
    if (rc != USM_OK) return rc;
    base->saturated = fabs(u_un) > u_max;
    if (base->saturated) {
        for (i = 0; i < n_up; i++)                                  /* conditional integration */
            if (usm_may_integrate(u_un, up[i].du, up[i].n_du)) *up[i].state = up[i].value;
    } else {
        for (i = 0; i < n_up; i++) *up[i].state = up[i].value;
        if (adapt) adapt(law, params, h);
    }
    base->h_prev = h;
    base->u_unsat = u_un;
    base->u = usm_saturate(u_un, u_max);
    *u = base->u;
    return USM_OK;
}

/* ---- the integral terminal sliding function (19) (common.SlidingLaw) ------------------------ */
void usm_sliding_reset(usm_Sliding *sl)
{
    sl->z0 = 0.0;
    sl->I_s = 0.0;
}

double usm_sliding(usm_Sliding *sl, usm_Base *b, double v, double e_l, double k_1, double rho, double *z,
                   double *sz)
{
    *z = v + e_l;                                                   /* (18) */
    if (b->first) {
        sl->z0 = *z;
        b->first = 0;
    }
    *sz = usm_sig(*z, rho);
    return k_1 * (*z - sl->z0) + sl->I_s;                           /* (19) */
}

usm_Update usm_sliding_update(usm_Sliding *sl, double h, double z, double k_2, double sz)
{
    const double I_s = sl->I_s + h * (z + k_2 * sz);                /* (19) */
    usm_Update up = {NULL, 0.0, {0.0, 0.0}, 1};
    up.state = &sl->I_s;
    up.value = I_s;
    up.du[0] = -(I_s - sl->I_s);
    return up;
}

/* ---- cross checks ---------------------------------------------------------------------------- */
int usm_check_common(double c_i, double m_i, char *msg, size_t n)
{
    char r[USMF_NUM_LEN];
    /* c_i > 0, m_i > 0 are table ranges; B_i = C_i > 0 then keeps the filter (42) stable
     * (c_i/m_i can still underflow to 0) */
    if (c_i / m_i <= 0.0) {
        snprintf(msg, n, "c_i/m_i = %s must be positive (B_i = C_i, filter (42))", usmf_repr(c_i / m_i, r, sizeof r));
        return 1;
    }
    return 0;
}

int usm_check_adaptive_bounds(double K_s_min, double K_s_max, double K_s0, char *msg, size_t n)
{
    char a[USMF_NUM_LEN], b[USMF_NUM_LEN], c[USMF_NUM_LEN];
    usmf_repr(K_s_min, a, sizeof a);
    usmf_repr(K_s_max, b, sizeof b);
    usmf_repr(K_s0, c, sizeof c);
    if (K_s_min > K_s_max) {                                        /* (41) */
        snprintf(msg, n, "K_s_min = %s must not exceed K_s_max = %s", a, b);
        return 1;
    }
    if (!(K_s_min <= K_s0 && K_s0 <= K_s_max)) {                    /* (41) */
        snprintf(msg, n, "K_s0 = %s must lie in [K_s_min, K_s_max] = [%s, %s]", c, a, b);
        return 1;
    }
    return 0;
}

/* ---- a state from an FMU state ------------------------------------------------------------- */
#define SAME(a, b) (memcmp(&(a), &(b), sizeof(a)) == 0)

int usm_base_check_state(const usm_Base *b, const usm_Base *fresh, char *msg, size_t n)
{
    const usm_Differentiator *d = &b->diff;
    if ((b->first | b->saturated | d->have_phi | d->initialised) & ~1) {
        snprintf(msg, n, "a flag is neither 0 nor 1 (first %d, saturated %d, have_phi %d, initialised %d)",
                 b->first, b->saturated, d->have_phi, d->initialised);
        return 1;
    }
    if (!SAME(b->imp.x_d, fresh->imp.x_d) || !SAME(b->imp.C_i, fresh->imp.C_i) || !SAME(b->imp.K_i, fresh->imp.K_i)
        || !SAME(b->imp.K_f, fresh->imp.K_f) || !SAME(b->imp.B_i, fresh->imp.B_i) || !SAME(d->omega, fresh->diff.omega)) {
        snprintf(msg, n, "the impedance pieces or omega_d are not those of its parameters");
        return 1;
    }
    if (d->have_phi) {
        usm_Differentiator again = *d;
        again.have_phi = 0;
        diff_transition(&again, d->h);
        if (!SAME(again.phi, d->phi)) {
            snprintf(msg, n, "the differentiator's transition matrix is not that of its h");
            return 1;
        }
    }
    return 0;
}

int usm_base_check_command(const usm_Base *b, double u_max, char *msg, size_t n)
{
    double u = usm_saturate(b->u_unsat, u_max);
    char a[USMF_NUM_LEN], c[USMF_NUM_LEN];
    if (memcmp(&u, &b->u, sizeof u) != 0 || b->saturated != (fabs(b->u_unsat) > u_max)) {
        snprintf(msg, n, "its command u = %s V (saturated %d) is not its unsaturated command %s V limited to "
                 "+/- u_max", usmf_repr(b->u, a, sizeof a), b->saturated, usmf_repr(b->u_unsat, c, sizeof c));
        return 1;
    }
    return 0;
}

int usm_check_adaptive_gain(double K_s_hat, double K_s_min, double K_s_max, char *msg, size_t n)
{
    if (!(K_s_min <= K_s_hat && K_s_hat <= K_s_max)) {
        snprintf(msg, n, "the adaptive gain K_s_hat is outside [K_s_min, K_s_max] (41)");
        return 1;
    }
    return 0;
}
