/* validate()'s cross checks, generated from the law's validator (native_sources.law_check) */
@CHECK@

typedef struct { @L@_Params p; @L@_State s; } Core;

static int init(void *core, const double *v, double t0, char *msg, size_t n) {
    Core *c = core;
    char m[USMF_MSG_LEN];
    (void)t0;
    if (table_checks(v, msg, n)) return 1;
    load_params(&c->p, v);
    if (@L@_check(&c->p, m, sizeof m)) { snprintf(msg, n, "invalid parameters: %s", m); return 1; }
    @L@_init(&c->s, &c->p);
    return 0;
}

/* u is written by step; before the first step it holds its start value 0 V */
static int publish(void *core, double *v, char *msg, size_t n) {
    (void)core; (void)v; (void)msg; (void)n;
    return 0;
}

static int step(void *core, double *v, double t, double h, char *msg, size_t n) {
    Core *c = core;
    char g[USMF_NUM_LEN], b[USMF_NUM_LEN];
    if (!(h > 0.0 && isfinite(h))) {   /* common.check_step */
        snprintf(msg, n, "step at t = %s s: ValueError: sample time h = %s s must be positive and finite",
                 usmf_fmt_g(t, 6, g, sizeof g), usmf_repr(h, b, sizeof b));
        return 1;
    }
    double u;
    if (@L@_step(&c->s, &c->p, h, v[VR_x], v[VR_f], v[VR_f_ref], &u) == USM_ZERO_DIVISION) {   /* common.h */
        snprintf(msg, n, "step at t = %s s: ZeroDivisionError: float division by zero", usmf_fmt_g(t, 6, g, sizeof g));
        return 1;
    }
    static const unsigned int vr[] = {VR_u};
    return usmf_put_outputs(v, vr, &u, 1, t, msg, n);   /* a u that is not finite (extreme admissible values) fails */
}

/* u is not published but written by each step: while the last step did not fail it is the law's last
   command (<L>_output; its start value 0 V, which init gives it too, before the first step); after a failed
   step it is the last finite one (the FMI layer checks it is finite) */
static int check_core(const void *core, const double *v, double t, int stepping, char *msg, size_t n) {
    const Core *c = core;
    char m[USMF_MSG_LEN], a[USMF_NUM_LEN], b[USMF_NUM_LEN];
    (void)t;   /* a law's dynamic values need not be finite: a NaN u is a failed step */
    if (!same_params(&c->p, v)) { snprintf(msg, n, "its parameters are not the parameter values"); return 1; }
    if (@L@_check(&c->p, m, sizeof m)) { snprintf(msg, n, "invalid parameters: %s", m); return 1; }
    if (@L@_check_state(&c->s, &c->p, msg, n)) return 1;
    double u = @L@_output(&c->s);
    if (stepping && memcmp(&v[VR_u], &u, sizeof u) != 0) {
        snprintf(msg, n, "output u = %s V is not the law's last command u = %s V", usmf_repr(v[VR_u], a, sizeof a),
                 usmf_repr(u, b, sizeof b));
        return 1;
    }
    return 0;
}
