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
 *   first-sample start).
 * - Parameter messages: usm_repr (Python's repr of a float), the range check of a parameter table
 *   entry (interface.Var.check), check_common, check_adaptive_bounds, check_step.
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
#define usm_repr USMF_NS(usm_repr)
#define usm_check_ranges USMF_NS(usm_check_ranges)
#define usm_check_common USMF_NS(usm_check_common)
#define usm_check_adaptive_bounds USMF_NS(usm_check_adaptive_bounds)
#define usm_check_omega USMF_NS(usm_check_omega)
#define usm_check_step USMF_NS(usm_check_step)
#define usm_base_check_state USMF_NS(usm_base_check_state)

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

/* ---- parameter checks and their messages (the ParameterError texts of the Python) --------- */

/* repr(x) of a Python float: shortest round-trip digits, e.g. 0.1, 1e-05, 5.0, inf, -0.0. */
void usm_repr(double x, char *out, size_t n);

/* One row of a parameter table: interface.Var's name, unit and admissible range. */
typedef struct {
    const char *name;
    size_t offset;       /* offsetof(<L>_Params, name) */
    int is_int;          /* Integer parameter (an int field) */
    const char *unit;
    int has_lo, lo_open;
    double lo;
    int has_hi, hi_open;
    double hi;
} usm_Range;

/* The rows of each law come from its generated <L>_params.h (<L>_RANGE_ROWS): the variable table's
 * bounds, never kept twice. */

/* interface.check_values for a full parameter struct: the first row (table order) whose value is
 * not admissible writes Var.check's message; returns 0 if all are admissible. */
int usm_check_ranges(const usm_Range *rows, size_t count, const void *params, char *msg, size_t n);
/* check_common: c_i/m_i > 0 (B_i = C_i, filter (42)). */
int usm_check_common(double c_i, double m_i, char *msg, size_t n);
/* check_adaptive_bounds: K_s_min <= K_s0 <= K_s_max, (41). */
int usm_check_adaptive_bounds(double K_s_min, double K_s_max, double K_s0, char *msg, size_t n);
/* Differentiator's own check of omega_d (unreachable after the range (0, inf); kept as in Python). */
int usm_check_omega(double omega, char *msg, size_t n);
/* check_step: the sample time h must be positive and finite (a ValueError in Python, raised by
 * step() before any state changes). Every <L>_step returns NaN and leaves the state unchanged
 * for such an h; the caller reports this message.
 * <L>_step returns NaN in one more case, where the Python step raises ZeroDivisionError for
 * admissible parameters whose product underflows to 0 (BCITSMC, ITSMC: b_n k_1; PIDC at its
 * first step: b_n K_I, e.g. both 1e-200): the caller treats a NaN u as a failed step. */
int usm_check_step(double h, char *msg, size_t n);

/* ---- a state from an FMU state (each law's <L>_check_state) ------------------------------- */
/* The LawBase part of a state against `fresh` (the base <L>_init builds from the same parameters):
 * the flags 0 or 1, the impedance pieces and omega_d equal, a cached transition matrix that of
 * its h. 0 if valid, else 1 and the reason. */
int usm_base_check_state(const usm_Base *b, const usm_Base *fresh, char *msg, size_t n);

#endif
