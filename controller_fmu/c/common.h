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
 * - usm_Sliding: the integral terminal sliding function (19) of BCITSMC and ITSMC (common.SlidingLaw),
 *   USM_ADAPTIVE_GAIN: their adaptive gain K_s^ (33)/(41), its update and its state check.
 * - Parameter messages: check_common, check_adaptive_bounds (the single-parameter ranges are the
 *   FMI layer's table checks, usmf_check_var; repr of a float is usmf_repr of fmu_runtime/c); each
 *   law's <L>_check calling them is generated from its Python validator (usmforce.tools.native_sources).
 * - USM_LAW_API, USM_LAW_DEFINE: the API of every law, declared once and (<L>_step, <L>_check_state)
 *   defined once.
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
#include <string.h>   /* memset of USM_LAW_INIT */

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
#define usm_base_check_command USMF_NS(usm_base_check_command)
#define usm_check_adaptive_gain USMF_NS(usm_check_adaptive_gain)
#define usm_sliding USMF_NS(usm_sliding)
#define usm_sliding_reset USMF_NS(usm_sliding_reset)
#define usm_sliding_update USMF_NS(usm_sliding_update)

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
/* The start of every impedance law's <L>_init: the state s (whose first member is its usm_Base `base`)
 * zeroed, padding too (two saved states of equal runs are equal bytes), then usm_base_init from the
 * parameters p. */
#define USM_LAW_INIT(s, p) \
    do { \
        memset((s), 0, sizeof *(s)); \
        usm_base_init(&(s)->base, (p)->x_d, (p)->m_i, (p)->c_i, (p)->k_i, (p)->k_f, (p)->omega_d); \
    } while (0)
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
/* The last command of a state against its own pieces: u the unsaturated u_unsat limited to +/- u_max,
   `saturated` whether it was (LawBase.step); 0 if so, else 1 and the reason. */
int usm_base_check_command(const usm_Base *b, double u_max, char *msg, size_t n);
/* An adaptive gain K_s_hat of a state inside its projection bounds [K_s_min, K_s_max] (41). */
int usm_check_adaptive_gain(double K_s_hat, double K_s_min, double K_s_max, char *msg, size_t n);

/* A law's own part of a state check (what <L>_init derives from p beyond the usm_Base, its bounded
 * estimates): `law` the state, `fresh` <L>_init's state of the same checked parameters `params`;
 * 0 if valid, else 1 and the reason (NULL: nothing of its own). */
typedef int (*usm_StateCheck)(const void *law, const void *fresh, const void *params, char *msg, size_t n);

/* ---- the integral terminal sliding function (19) of BCITSMC and ITSMC (common.SlidingLaw) ---- */
typedef struct {
    double z0;        /* z(0), subtracted in (19) */
    double I_s;       /* int (z + k_2 sig(z)^rho) dt, part of (19) */
} usm_Sliding;

/* SlidingLaw.reset_states: z(0) = 0, I_s = 0. */
void usm_sliding_reset(usm_Sliding *sl);
/* SlidingLaw.sliding: z = v + e_l (18), z(0) at the first step (it clears b->first), *sz = sig(z)^rho;
 * returns sigma = k_1 (z - z(0)) + I_s (19). */
double usm_sliding(usm_Sliding *sl, usm_Base *b, double v, double e_l, double k_1, double rho, double *z,
                   double *sz);
/* SlidingLaw.sliding_update: the tentative update of I_s over [t_k, t_k + h); du/dI_s < 0 in both laws,
 * so its effect on u has the sign of -(new - old). */
usm_Update usm_sliding_update(usm_Sliding *sl, double h, double z, double k_2, double sz);

/* The adaptive gain K_s_hat of a sliding law L (state and parameters K_s_hat, gamma, k_1, m_n, K_s_min,
 * K_s_max), adapted by |s->SIGNAL| (SlidingLaw.ADAPTED_BY): the static `adapt` (33)/(41) and
 * `check_gain` (its state check) of the law's file. */
#define USM_ADAPTIVE_GAIN(L, SIGNAL) \
    static void adapt(void *law, const void *params, double h) \
    { \
        L##_State *s = law; \
        const L##_Params *p = params; \
        s->K_s_hat = usm_project(s->K_s_hat + h * p->gamma * p->k_1 / p->m_n * fabs(s->SIGNAL), \
                                 p->K_s_min, p->K_s_max);                 /* (33), (41) */ \
    } \
    static int check_gain(const void *law, const void *fresh, const void *params, char *msg, size_t n) \
    { \
        const L##_State *s = law; \
        const L##_Params *p = params; \
        (void)fresh; \
        return usm_check_adaptive_gain(s->K_s_hat, p->K_s_min, p->K_s_max, msg, n); \
    }

/* ---- the API of every law, declared once -------------------------------------------------- */
/* <L>_check: validate()'s cross checks (the single-parameter ranges are the FMI layer's table
 *   checks); 0 if admissible, else 1 and the ParameterError text. Generated from the law's Python
 *   validator (usmforce.tools.native_sources.law_check: each cross check names its C twin above).
 * <L>_init: the state of the parameters p (checked), as the Python law's constructor.
 * <L>_step: u(t_k) into *u; USM_OK, or the Python exception of the step (above).
 * <L>_check_state: a state from an FMU state (p: its checked parameters), before it is used: what
 *   <L>_init derives from p, the flags, the bounded estimates; 0 if valid, else 1 and the reason. */
#define USM_LAW_API(L) \
    int L##_check(const L##_Params *p, char *msg, size_t n); \
    void L##_init(L##_State *s, const L##_Params *p); \
    int L##_step(L##_State *s, const L##_Params *p, double h, double x, double f, double f_ref, double *u); \
    int L##_check_state(const L##_State *s, const L##_Params *p, char *msg, size_t n); \
    double L##_output(const L##_State *s);   /* the last command u (0 before the first step) */

/* <L>_step and <L>_check_state of an impedance law L (its state starts with the usm_Base `base`) from
 * its own pieces: `control` (usm_Control), `adapt` (usm_Adapt or NULL) and `check_own` (usm_StateCheck
 * or NULL). <L>_step is usm_law_step; <L>_check_state checks the usm_Base against a fresh <L>_init of
 * the same parameters (usm_base_check_state), then the law's own part. */
#define USM_LAW_DEFINE(L, control, adapt, check_own) \
    int L##_step(L##_State *s, const L##_Params *p, double h, double x, double f, double f_ref, double *u) \
    { \
        return usm_law_step(&s->base, s, p, control, adapt, p->u_max, h, x, f, f_ref, u); \
    } \
    int L##_check_state(const L##_State *s, const L##_Params *p, char *msg, size_t n) \
    { \
        const usm_StateCheck own = check_own; \
        L##_State fresh; \
        L##_init(&fresh, p); \
        if (usm_base_check_state(&s->base, &fresh.base, msg, n)) return 1; \
        if (usm_base_check_command(&s->base, p->u_max, msg, n)) return 1; \
        return own ? own(s, &fresh, p, msg, n) : 0; \
    } \
    double L##_output(const L##_State *s) { return s->base.u; }

#endif
