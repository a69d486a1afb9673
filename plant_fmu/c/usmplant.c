/* USMPlant core: plant_fmu/stage.py's USMStage in C99, operation for operation (see usmplant.h).
 *
 * Python float semantics where they differ from C: x ** y, math.exp/sin, round() and math.ceil
 * go through usmf_pymath.h (the same libm calls, Python's special cases and exceptions);
 * repr() and format(".6g") of the messages through usmf_pyfmt.h.
 */
#include "usmplant.h"

#include <math.h>
#include <stdio.h>
#include <string.h>

#include "usmf_pyfmt.h"
#include "usmf_pymath.h"

static const double PI = 3.141592653589793;   /* math.pi */
static const double BUTTERWORTH_ZETA = 0.7071067811865476;   /* stage.BUTTERWORTH_ZETA */
static const double FILTER_OMEGA_H_MAX = 0.5;                /* stage.FILTER_OMEGA_H_MAX */

static int report(const usmf_PyError *e, char *msg, size_t n) {
    snprintf(msg, n, "%s: %s", e->type, e->text);
    return 1;
}

int USMPlant_check(const USMPlant_Params *p, char *msg, size_t n) {
    char a[USMF_NUM_LEN], b[USMF_NUM_LEN], c[USMF_NUM_LEN], d[USMF_NUM_LEN];
    int friction = p->F_c > 0.0 || p->F_s > 0.0;
    if (friction && p->F_c <= 0.0) {
        snprintf(msg, n, "F_c = %s N: with static friction F_s > 0 the Coulomb level F_c must be > 0",
                 usmf_repr(p->F_c, a, sizeof a));
        return 1;
    }
    if (friction && p->F_s < p->F_c) {
        snprintf(msg, n, "F_s = %s N must be >= F_c = %s N (static friction at least Coulomb)",
                 usmf_repr(p->F_s, a, sizeof a), usmf_repr(p->F_c, b, sizeof b));
        return 1;
    }
    if (!(p->x_min < p->x_max)) {
        snprintf(msg, n, "stage travel: x_min = %s m must be < x_max = %s m",
                 usmf_repr(p->x_min, a, sizeof a), usmf_repr(p->x_max, b, sizeof b));
        return 1;
    }
    if (2.0 * PI * p->f_filter * p->h_max > FILTER_OMEGA_H_MAX) {
        snprintf(msg, n, "f_filter = %s Hz needs h_max <= %s / (2 pi f_filter) = %s s (h_max = %s s)",
                 usmf_repr(p->f_filter, a, sizeof a), usmf_repr(FILTER_OMEGA_H_MAX, b, sizeof b),
                 usmf_repr(FILTER_OMEGA_H_MAX / (2.0 * PI * p->f_filter), c, sizeof c),
                 usmf_repr(p->h_max, d, sizeof d));
        return 1;
    }
    if (!(p->x_min <= p->x0 && p->x0 <= p->x_max)) {
        snprintf(msg, n, "x0 = %s m is outside the stage travel [%s, %s] m", usmf_repr(p->x0, a, sizeof a),
                 usmf_repr(p->x_min, b, sizeof b), usmf_repr(p->x_max, c, sizeof c));
        return 1;
    }
    return 0;
}

/* Hunt-Crossley force (4), zero out of contact and never pulling (USMStage.contact_force) */
static double contact_force(const USMPlant_Params *p, double x, double v, usmf_PyError *e) {
    double d = x - p->x_e;
    if (d <= 0.0) return 0.0;
    double dn = usmf_py_pow(d, p->n, e);
    double f = p->k_e * dn + p->c_e * dn * v;  /* (4) */
    return f > 0.0 ? f : 0.0;
}

/* sensor models at a communication point (USMStage.sample) */
static void sample(USMPlant_State *s, const USMPlant_Params *p, usmf_PyError *e) {
    double x = s->x;
    s->x_true = x;
    s->v_true = s->v;
    s->f_true = contact_force(p, x, s->v, e);
    double res = p->x_resolution;
    s->x_meas = res > 0.0 ? usmf_py_round(x / res, e) * res : x;
    double f = s->filter ? s->y : s->f_true;
    if (p->f_noise > 0.0) f += usmf_pyrandom_gauss(&s->noise, 0.0, p->f_noise);
    double lsb = s->lsb;
    if (lsb > 0.0) f = usmf_py_round(f / lsb, e) * lsb;
    double rng = p->f_range;
    s->f_meas = f > rng ? rng : (f < -rng ? -rng : f);
}

int USMPlant_init(USMPlant_State *s, const USMPlant_Params *p, char *msg, size_t n) {
    usmf_PyError e = {NULL, NULL};
    char seed[64];
    memset(s, 0, sizeof *s);
    s->m = p->m;
    s->c = p->c + p->sigma_2;
    s->k = p->k;
    s->b = p->b;
    s->friction = p->F_c > 0.0 || p->F_s > 0.0;
    s->hysteresis = p->f_h_max > 0.0;
    s->x = p->x0;
    s->v = p->v0;
    s->z = 0.0;
    s->w = 0.0;
    s->u_a = 0.0;   /* the drive is idle before the first command */
    s->f_dist = 0.0;
    s->filter = p->f_filter > 0.0;
    double om = 2.0 * PI * p->f_filter;
    s->w2_f = om * om;                       /* (s1) */
    s->bw_f = 2.0 * BUTTERWORTH_ZETA * om;   /* (s1) */
    s->y = contact_force(p, s->x, s->v, &e);   /* the sensor chain has settled on the initial force */
    s->yd = 0.0;
    snprintf(seed, sizeof seed, "usmforce-noise-%d", p->seed);
    usmf_pyrandom_seed_str(&s->noise, seed);
    /* disturbance terms (USMStage._disturbance_terms): weights, frequencies, phases from the seed */
    s->n_dist = 0;
    if (p->f_d_max > 0.0) {
        usmf_PyRandom rng;
        double ra[USMPLANT_N_DIST], rnu[USMPLANT_N_DIST], rphi[USMPLANT_N_DIST];
        snprintf(seed, sizeof seed, "usmforce-disturbance-%d", p->seed);
        usmf_pyrandom_seed_str(&rng, seed);
        for (int i = 0; i < USMPLANT_N_DIST; i++) {
            ra[i] = usmf_pyrandom_uniform(&rng, 0.2, 1.0);
            rnu[i] = usmf_pyrandom_uniform(&rng, 0.05, 1.0) * p->f_d_fmax;
            rphi[i] = usmf_pyrandom_uniform(&rng, 0.0, 2.0 * PI);
        }
        double total = 0.0;  /* sum(): 0 + a_0 + a_1 + ... left to right */
        for (int i = 0; i < USMPLANT_N_DIST; i++) total += ra[i];
        for (int i = 0; i < USMPLANT_N_DIST; i++) {
            s->dist_a[i] = p->f_d_max * ra[i] / total;
            s->dist_om[i] = 2.0 * PI * rnu[i];
            s->dist_phi[i] = rphi[i];
        }
        s->n_dist = USMPLANT_N_DIST;
    }
    s->lsb = p->adc_bits > 0 ? 2.0 * p->f_range / ldexp(1.0, p->adc_bits) : 0.0;
    sample(s, p, &e);
    if (e.type) return report(&e, msg, n);
    return 0;
}

/* the right-hand side of (1) at one RK4 stage, with the contact force (4) and the LuGre force
   at that stage's (xs, vs), z and w held (written out as in stage.py) */
static double stage_force(const USMPlant_Params *p, const USMPlant_State *s, double bu, double xs, double vs,
                          double z, double f_dist, double fhw, double sz, double F_c, double dF,
                          double *fe_out, usmf_PyError *e) {
    double d = xs - p->x_e;
    double fe = 0.0;
    if (d > 0.0) {
        double dn = usmf_py_pow(d, p->n, e);
        fe = p->k_e * dn + p->c_e * dn * vs;  /* (4) */
        if (fe < 0.0) fe = 0.0;
    }
    double f = bu - s->c * vs - s->k * xs - fe - f_dist - fhw;
    if (s->friction) {
        double q = usmf_py_pow(vs / p->v_s, 2.0, e);
        double g = q < 40.0 ? F_c + dF * usmf_py_exp(-q, e) : F_c;
        f -= sz + p->sigma_1 * (vs - p->sigma_0 * (vs >= 0.0 ? vs : -vs) * z / g);
    }
    *fe_out = fe;
    return f;
}

/* half a step of the exact flow of z (bristles) and w (hysteresis) with v frozen */
static void half_flow(const USMPlant_Params *p, const USMPlant_State *s, double v, double half, double F_c,
                      double dF, double *z, double *w, usmf_PyError *e) {
    if (s->friction) {
        double q = usmf_py_pow(v / p->v_s, 2.0, e);
        double a = p->sigma_0 * (v >= 0.0 ? v : -v) / (q < 40.0 ? F_c + dF * usmf_py_exp(-q, e) : F_c);
        if (a * half > 1e-12) {
            double zss = v / a;
            *z = zss + (*z - zss) * usmf_py_exp(-a * half, e);
        } else {
            *z = *z + v * half;
        }
    }
    if (s->hysteresis && v != 0.0) {
        double sv = v > 0.0 ? 1.0 : -1.0;
        *w = sv + (*w - sv) * usmf_py_exp(-(v >= 0.0 ? v : -v) * half / p->x_h, e);
    }
}

int USMPlant_step(USMPlant_State *s, const USMPlant_Params *p, double t, double H, double u, char *msg, size_t n) {
    usmf_PyError e = {NULL, NULL};
    char a[USMF_NUM_LEN], b[USMF_NUM_LEN], c[USMF_NUM_LEN], g6[USMF_NUM_LEN];
    double n_sub = usmf_py_ceil(H / p->h_max - 1e-9, &e);   /* max(1, math.ceil(H / h_max - 1e-9)) */
    if (e.type) return report(&e, msg, n);
    if (n_sub < 1.0) n_sub = 1.0;
    if (n_sub > USMPLANT_MAX_SUBSTEPS) {
        snprintf(msg, n, "ValueError: communication step H = %s s needs %.0f inner steps of h_max = %s s, more than "
                 "the %d one step may take (raise h_max or shorten the step)", usmf_repr(H, a, sizeof a), n_sub,
                 usmf_repr(p->h_max, b, sizeof b), USMPLANT_MAX_SUBSTEPS);
        return 1;
    }
    double h = H / n_sub;
    double half = 0.5 * h;
    double m = s->m;
    double x = s->x, v = s->v, z = s->z, w = s->w, ua = s->u_a, y = s->y, yd = s->yd;
    double F_c = p->F_c, dF = p->F_s - p->F_c;
    double f_h_max = p->f_h_max, u_db = p->u_db;
    int lag = p->tau_u > 0.0;
    double e_u = lag ? usmf_py_exp(-half / p->tau_u, &e) : 0.0;   /* drive lag (d1): exact flow over half a step */
    if (!lag) ua = u;
    double w2 = s->w2_f, bw = s->bw_f;
    double f_dist = 0.0;
    for (double i = 0.0; i < n_sub; i += 1.0) {
        /* Strang splitting: half flows of (z, w, u_a), RK4 of (x, v) and the sensor filter (y, y'), half flows */
        half_flow(p, s, v, half, F_c, dF, &z, &w, &e);
        if (lag) ua = u + (ua - u) * e_u;   /* (d1) */
        if (s->n_dist) {
            f_dist = 0.0;
            double tm = t + (i + 0.5) * h;
            for (int j = 0; j < s->n_dist; j++)
                f_dist += s->dist_a[j] * usmf_py_sin(s->dist_om[j] * tm + s->dist_phi[j], &e);
        }
        /* drive force b u_d, u_d = the lagged command through the dead band (d2) */
        double ud = ua > u_db ? ua - u_db : (ua < -u_db ? ua + u_db : 0.0);
        double bu = s->b * ud;
        double fhw = f_h_max * w;
        double sz = p->sigma_0 * z;
        double fe1, fe2, fe3, fe4;
        double a1 = stage_force(p, s, bu, x, v, z, f_dist, fhw, sz, F_c, dF, &fe1, &e) / m;  /* (1) */
        double v2 = v + half * a1;
        double a2 = stage_force(p, s, bu, x + half * v, v2, z, f_dist, fhw, sz, F_c, dF, &fe2, &e) / m;  /* (1) */
        double v3 = v + half * a2;
        double a3 = stage_force(p, s, bu, x + half * v2, v3, z, f_dist, fhw, sz, F_c, dF, &fe3, &e) / m;  /* (1) */
        double v4 = v + h * a3;
        double a4 = stage_force(p, s, bu, x + h * v3, v4, z, f_dist, fhw, sz, F_c, dF, &fe4, &e) / m;  /* (1) */
        x += h * (v + 2.0 * v2 + 2.0 * v3 + v4) / 6.0;
        v += h * (a1 + 2.0 * a2 + 2.0 * a3 + a4) / 6.0;
        if (s->filter) {
            /* the sensor chain's 2nd-order Butterworth low-pass (s1) driven by the stage's contact forces */
            double g1 = w2 * (fe1 - y) - bw * yd;   /* (s1) */
            double yb = y + half * yd, ydb = yd + half * g1;
            double g2 = w2 * (fe2 - yb) - bw * ydb;   /* (s1) */
            double yc = y + half * ydb, ydc = yd + half * g2;
            double g3 = w2 * (fe3 - yc) - bw * ydc;   /* (s1) */
            double ye = y + h * ydc, yde = yd + h * g3;
            double g4 = w2 * (fe4 - ye) - bw * yde;   /* (s1) */
            y += h * (yd + 2.0 * ydb + 2.0 * ydc + yde) / 6.0;
            yd += h * (g1 + 2.0 * g2 + 2.0 * g3 + g4) / 6.0;
        }
        half_flow(p, s, v, half, F_c, dF, &z, &w, &e);
        if (lag) ua = u + (ua - u) * e_u;   /* (d1) */
        if (e.type) return report(&e, msg, n);   /* Python raised here: the state is not updated */
    }
    s->x = x; s->v = v; s->z = z; s->w = w; s->u_a = ua; s->y = y; s->yd = yd;
    s->f_dist = f_dist;
    sample(s, p, &e);
    if (e.type) return report(&e, msg, n);
    if (!(p->x_min <= x && x <= p->x_max)) {
        snprintf(msg, n, "DivergenceError: diverged: position x = %s m at t = %s s beyond the stage travel [%s, %s] m",
                 usmf_repr(x, a, sizeof a), usmf_fmt_g(t + H, 6, g6, sizeof g6), usmf_repr(p->x_min, b, sizeof b),
                 usmf_repr(p->x_max, c, sizeof c));
        return 1;
    }
    if (!(s->f_true <= p->f_range)) {
        snprintf(msg, n, "DivergenceError: diverged: contact force f = %s N at t = %s s beyond the sensor range "
                 "+/- %s N", usmf_repr(s->f_true, a, sizeof a), usmf_fmt_g(t + H, 6, g6, sizeof g6),
                 usmf_repr(p->f_range, b, sizeof b));
        return 1;
    }
    return 0;
}

/* ---- a state from an FMU state (fmi2SetFMUstate, fmi2DeSerializeFMUstate) ---------------------- */
#define SAME(field) (memcmp(&s->field, &fresh.field, sizeof s->field) == 0)

static int same_bits(double a, double b) { return memcmp(&a, &b, sizeof a) == 0; }

/* The sensor values of a state that may be stepped (issue 33): those sample() gave at its last
   communication point. The true values and the encoder's x are functions of x and v, computed again;
   the measured force f_meas is the converter's value of the sensor chain's force (the filter's y, or
   f_true) plus a noise sample, which cannot be drawn again: without noise it is computed again, with
   noise it must be a value the converter gives (within +/- f_range and, with adc_bits > 0, on its grid:
   a multiple of lsb, never -0.0), which is as far as the model defines it. */
static int check_sensors(const USMPlant_State *s, const USMPlant_Params *p, char *msg, size_t n) {
    usmf_PyError e = {NULL, NULL};
    char a[USMF_NUM_LEN], b[USMF_NUM_LEN];
    double f_true = contact_force(p, s->x, s->v, &e);
    double res = p->x_resolution;
    double x_meas = res > 0.0 ? usmf_py_round(s->x / res, &e) * res : s->x;
    if (e.type || !same_bits(s->x_true, s->x) || !same_bits(s->v_true, s->v) || !same_bits(s->f_true, f_true)
        || !same_bits(s->x_meas, x_meas)) {
        snprintf(msg, n, "its sensor values (x_true %s m, v_true, f_true, x) are not those of its position x = %s m "
                 "and velocity", usmf_repr(s->x_true, a, sizeof a), usmf_repr(s->x, b, sizeof b));
        return 1;
    }
    double f = p->f_noise > 0.0 ? s->f_meas : (s->filter ? s->y : s->f_true);   /* as sample() */
    double lsb = s->lsb, rng = p->f_range;
    if (lsb > 0.0) f = usmf_py_round(f / lsb, &e) * lsb;
    f = f > rng ? rng : (f < -rng ? -rng : f);
    if (e.type || !same_bits(s->f_meas, f)) {
        snprintf(msg, n, "its measured force f = %s N is not %s (%s N)", usmf_repr(s->f_meas, a, sizeof a),
                 p->f_noise > 0.0 ? "a value of the force converter" : "the converter's value of its force",
                 usmf_repr(f, b, sizeof b));
        return 1;
    }
    return 0;
}

int USMPlant_check_state(const USMPlant_State *s, const USMPlant_Params *p, int stepping, char *msg, size_t n) {
    USMPlant_State fresh;
    char m[512];
    if (USMPlant_init(&fresh, p, m, sizeof m)) {
        snprintf(msg, n, "its parameters give no initial state (%s)", m);
        return 1;
    }
    /* the indices and counts first: they decide what a step reads */
    if (!SAME(n_dist) || !SAME(friction) || !SAME(hysteresis) || !SAME(filter)) {
        snprintf(msg, n, "n_dist %d, friction %d, hysteresis %d, filter %d are not those of its parameters "
                 "(%d, %d, %d, %d)", s->n_dist, s->friction, s->hysteresis, s->filter, fresh.n_dist, fresh.friction,
                 fresh.hysteresis, fresh.filter);
        return 1;
    }
    if (usmf_pyrandom_check(&s->noise, msg, n)) return 1;
    if (!SAME(m) || !SAME(c) || !SAME(k) || !SAME(b) || !SAME(lsb) || !SAME(dist_a) || !SAME(dist_om)
        || !SAME(dist_phi) || !SAME(w2_f) || !SAME(bw_f)) {
        snprintf(msg, n, "the values derived from its parameters (m, c, k, b, lsb, the disturbance terms, the "
                 "sensor filter's coefficients) differ");
        return 1;
    }
    const double dynamic[] = {s->x, s->v, s->z, s->w, s->u_a, s->y, s->yd, s->f_dist, s->x_true, s->v_true,
                              s->f_true, s->x_meas, s->f_meas};
    for (size_t i = 0; stepping && i < sizeof dynamic / sizeof dynamic[0]; i++)
        if (!isfinite(dynamic[i])) {
            snprintf(msg, n, "a dynamic value (x, v, z, w, u_a, y, y', f_dist or a sensor value) is not finite");
            return 1;
        }
    return stepping ? check_sensors(s, p, msg, n) : 0;
}
