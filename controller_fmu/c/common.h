/*
 * Shared parts of the force-control laws, C99 twin of controller_fmu/common.py (bit for bit:
 * the same operation order, libm where Python calls math.*, compile with -ffp-contract=off and
 * never -ffast-math).
 *
 * Contents
 * - usm_sign(x), usm_sig(x, p) = |x|^p sign(x) as in (19), usm_saturate(u, u_max),
 *   usm_project(K, lo, hi) (the discrete projection (41)), usm_first_order_step (exact ZOH update
 *   of y' = -a y + w, used by (42) and the SMCC filter (45)).
 * - usm_Differentiator: third-order linear observer (triple pole at -omega_d) estimating position,
 *   velocity and acceleration from the sampled position, exact for a first-order hold.
 * - usm_Impedance: the impedance error pieces (3), (16)-(18), (42) for a constant x_d.
 * - usm_Base: what LawBase sets up for every impedance law (impedance pieces, differentiator, the
 *   first-sample start); usm_law_step: LawBase.step, the step every impedance law shares (check_step,
 *   the sample, the law's own equations, saturation, conditional integration usm_may_integrate).
 * - Parameter messages: check_common, check_adaptive_bounds (the single-parameter ranges are the
 *   FMI layer's table checks, usmf_check_var; repr of a float is usmf_repr of fmu_runtime/c).
 *
 * Notation (docs/controllers.md)
 * | symbol            | code           | unit        | meaning                                      |
 * |-------------------|----------------|-------------|----------------------------------------------|
 * | e_p = x - x_d     | e_p            | m           | position error (3)                           |
 * | e_f = f - f_ref   | e_f            | N           | force error, measured force (3)              |
 * | C_i = c_i/m_i     | C_i            | 1/s         | normalised impedance damping (17)            |
 * | K_i = k_i/m_i     | K_i            | 1/s^2       | normalised impedance stiffness (17)          |
 * | K_f = k_f/m_i     | K_f            | m/(N s^2)   | normalised force weight (17)                 |
 * | B_i = C_i         | B_i            | 1/s         | pole of the filtered force error (42), (18)  |
 * | e_l               | e_l            | m/s         | filtered force error (42)                    |
 * | eps_bar           | eps_bar        | m/s^2       | augmented impedance error (17)               |
 * | w = omega_d       | omega          | rad/s       | differentiator bandwidth (triple pole)       |
 * | xh, vh, ah        | x_hat, v_hat, a_hat | m, m/s, m/s^2 | differentiator estimates               |
 *
 * Every state struct is plain old data (no pointers): an FMU state save is a memcpy.
 */
#ifndef USMFORCE_LAWS_COMMON_H
#define USMFORCE_LAWS_COMMON_H

#include <stddef.h>

#include "usmf_ns.h"   /* the external names are the model's: <LAW>_usm_sig (fmu_runtime/c) */
#define usm_sig USMF_NS(usm_sig)
#define usm_first_order_step USMF_NS(usm_first_order_step)
#define usm_diff_init USMF_NS(usm_diff_init)
#define usm_diff_reset USMF_NS(usm_diff_reset)
#define usm_diff_update USMF_NS(usm_diff_update)
#define usm_imp_init USMF_NS(usm_imp_init)
#define usm_imp_errors USMF_NS(usm_imp_errors)
#define usm_imp_eps_bar USMF_NS(usm_imp_eps_bar)
#define usm_imp_advance USMF_NS(usm_imp_advance)
#define usm_base_init USMF_NS(usm_base_init)
#define usm_base_sample USMF_NS(usm_base_sample)
#define usm_law_step USMF_NS(usm_law_step)
#define usm_check_common USMF_NS(usm_check_common)
#define usm_check_adaptive_bounds USMF_NS(usm_check_adaptive_bounds)
#define usm_base_check_state USMF_NS(usm_base_check_state)
#define usm_check_adaptive_gain USMF_NS(usm_check_adaptive_gain)

/* No fused multiply-add: every product is rounded as in Python. GCC ignores the C99 pragma and
 * needs -ffp-contract=off (the build passes it); clang honours the pragma (and fuses otherwise). */
#if defined(__clang__)
#pragma STDC FP_CONTRACT OFF
#endif

/* ---- elementary functions (inline: the same arithmetic wherever they are expanded) ---------- */

/* sign(x) with sign(0) = 0 (and sign(NaN) = 0, as the Python comparisons give). */
static inline double usm_sign(double x)
{
    if (x > 0.0) return 1.0;
    if (x < 0.0) return -1.0;
    return 0.0;
}

/* sig(x)^p = |x|^p sign(x), defined below (19); Python's x ** p is libm pow for x > 0. */
double usm_sig(double x, double p);

/* Clip u to [-u_max, u_max]. */
static inline double usm_saturate(double u, double u_max)
{
    if (u > u_max) return u_max;
    if (u < -u_max) return -u_max;
    return u;
}

/* Discrete projection operator (41): keep the estimate inside [lo, hi]. */
static inline double usm_project(double k_hat, double lo, double hi)
{
    if (k_hat > hi) return hi;
    if (k_hat < lo) return lo;
    return k_hat;
}

/* Exact update over h of y' = -a y + w with w held (zero-order hold), for a >= 0. */
double usm_first_order_step(double y, double a, double w, double h);

/* ---- differentiator ----------------------------------------------------------------------- */
typedef struct {
    double omega;        /* w [rad/s] */
    double h;            /* the h of the cached transition matrix (valid if have_phi) */
    double phi[3][3];    /* Phi(h) = exp(-w h) (I + M h + M^2 h^2 / 2) */
    int have_phi;
    int initialised;
    double x_hat, v_hat, a_hat;
    double x_prev;
} usm_Differentiator;

void usm_diff_init(usm_Differentiator *d, double omega);
void usm_diff_reset(usm_Differentiator *d, double x0, double v0);
void usm_diff_update(usm_Differentiator *d, double x, double h);

/* ---- impedance error pieces --------------------------------------------------------------- */
typedef struct {
    double x_d, C_i, K_i, K_f, B_i;
    double e_l;          /* filter state of (42), e_l(0) = 0 */
} usm_Impedance;

void usm_imp_init(usm_Impedance *imp, double x_d, double m_i, double c_i, double k_i, double k_f);
/* (e_p, e_f, de_l) at the current sample with the current e_l: (3), (42) */
void usm_imp_errors(const usm_Impedance *imp, double x, double f, double f_ref,
                    double *e_p, double *e_f, double *de_l);
double usm_imp_eps_bar(const usm_Impedance *imp, double e_p, double de_p, double dde_p, double e_f);
void usm_imp_advance(usm_Impedance *imp, double e_p, double e_f, double h);

/* ---- LawBase ------------------------------------------------------------------------------ */
typedef struct {
    usm_Impedance imp;
    usm_Differentiator diff;
    double v0;           /* velocity estimate of the first sample */
    int first;           /* the next step is the first (initialises from its sample) */
    double h_prev;       /* the h of the previous step (the differentiator's interval) */
    double u, u_unsat;
    int saturated;
} usm_Base;

/* LawBase.__init__ after validation: impedance pieces, differentiator, reset() with v0 = 0. */
void usm_base_init(usm_Base *b, double x_d, double m_i, double c_i, double k_i, double k_f,
                   double omega_d);
/* LawBase.sample: feed x(t_k) to the differentiator; returns the velocity estimate. */
double usm_base_sample(usm_Base *b, double x);

/* ---- the step every impedance law shares (LawBase.step) -------------------------------------- */
/* How a law's step ends: u computed (it may still be NaN or infinite for extreme admissible values:
 * the FMI layer then refuses the output, as the Python slave does), or the Python exception of the
 * step: ValueError of check_step (h not positive and finite; no state changed), ZeroDivisionError
 * (admissible parameters whose product underflows to 0: BCITSMC, ITSMC b_n k_1; PIDC at its first
 * step b_n K_I, e.g. both 1e-200). */
enum { USM_OK = 0, USM_BAD_STEP = 1, USM_ZERO_DIVISION = 2 };

/* A tentative integrator update over [t_k, t_k + h): the state, its new value and its effects du on
 * u (du/d(state) times the increment; one or two). */
typedef struct {
    double *state;
    double value;
    double du[2];
    int n_du;
} usm_Update;

#define USM_MAX_UPDATES 5

/* Conditional integration: while the unsaturated u_un exceeds u_max an update is kept only if none
 * of its effects points further into saturation, du u_un <= 0 (common.may_integrate). */
static inline int usm_may_integrate(double u_un, const double *du, int n_du)
{
    int i;
    for (i = 0; i < n_du; i++)
        if (!(du[i] * u_un <= 0.0)) return 0;
    return 1;
}

/* A law's own equations (LawBase.control): from the sample at t_k and the velocity estimate v, the
 * unsaturated u and the tentative updates (at most USM_MAX_UPDATES); its filters run here.
 * Returns USM_OK or USM_ZERO_DIVISION. */
typedef int (*usm_Control)(void *law, const void *params, double h, double x, double v, double f,
                           double f_ref, double *u_un, usm_Update *updates, int *n_updates);
/* The law's adaptive gains over the step, while not saturated (NULL: none). */
typedef void (*usm_Adapt)(void *law, const void *params, double h);

/* LawBase.step: `base` is the usm_Base of the state `law`. Sets *u (NaN unless USM_OK). */
int usm_law_step(usm_Base *base, void *law, const void *params, usm_Control control, usm_Adapt adapt,
                 double u_max, double h, double x, double f, double f_ref, double *u);

/* ---- cross checks of the parameters and their messages (the ParameterError texts) ----------- */
/* check_common: c_i/m_i > 0 (B_i = C_i, filter (42)). */
int usm_check_common(double c_i, double m_i, char *msg, size_t n);
/* check_adaptive_bounds: K_s_min <= K_s0 <= K_s_max, (41). */
int usm_check_adaptive_bounds(double K_s_min, double K_s_max, double K_s0, char *msg, size_t n);

/* ---- a state from an FMU state (each law's <L>_check_state) ------------------------------- */
/* The LawBase part of a state against `fresh` (the base <L>_init builds from the same parameters):
 * the flags 0 or 1, the impedance pieces and omega_d equal, a cached transition matrix that of
 * its h. 0 if valid, else 1 and the reason. */
int usm_base_check_state(const usm_Base *b, const usm_Base *fresh, char *msg, size_t n);
/* An adaptive gain K_s_hat of a state inside its projection bounds [K_s_min, K_s_max] (41). */
int usm_check_adaptive_gain(double K_s_hat, double K_s_min, double K_s_max, char *msg, size_t n);

/* ---- the API of every law, declared once -------------------------------------------------- */
/* <L>_check: validate()'s cross checks (the single-parameter ranges are the FMI layer's table
 *   checks); 0 if admissible, else 1 and the ParameterError text.
 * <L>_init: the state of the parameters p (checked), as the Python law's constructor.
 * <L>_step: u(t_k) into *u; USM_OK, or the Python exception of the step (above).
 * <L>_check_state: a state from an FMU state (p: its checked parameters), before it is used: what
 *   <L>_init derives from p, the flags, the bounded estimates; 0 if valid, else 1 and the reason. */
#define USM_LAW_API(L) \
    int L##_check(const L##_Params *p, char *msg, size_t n); \
    void L##_init(L##_State *s, const L##_Params *p); \
    int L##_step(L##_State *s, const L##_Params *p, double h, double x, double f, double f_ref, double *u); \
    int L##_check_state(const L##_State *s, const L##_Params *p, char *msg, size_t n);

#endif
