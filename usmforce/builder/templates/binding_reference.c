/* t: the time the output belongs to (setupExperiment's start time, then t + h after a step) */
typedef struct { ForceReference_Params p; ForceReference_State s; double t; } Core;

static int init(void *core, const double *v, double t0, char *msg, size_t n) {
    Core *c = core;
    if (table_checks(v, msg, n)) return 1;
    load_params(&c->p, v);
    ForceReference_init(&c->s, &c->p);
    c->t = t0;
    return 0;
}

static int publish(void *core, double *v, char *msg, size_t n) {
    const Core *c = core;
    usmf_PyError e = {NULL, NULL};
    double f_ref = ForceReference_value(&c->s, c->t, &e);
    if (e.type) { snprintf(msg, n, "initialisation: %s: %s", e.type, e.text); return 1; }
    v[VR_f_ref] = f_ref;
    return 0;
}

static int step(void *core, double *v, double t, double h, char *msg, size_t n) {
    Core *c = core;
    usmf_PyError e = {NULL, NULL};
    char g[USMF_NUM_LEN];
    c->t = t + h;
    double f_ref = ForceReference_value(&c->s, c->t, &e);
    if (e.type) {
        snprintf(msg, n, "step at t = %s s: %s: %s", usmf_fmt_g(t, 6, g, sizeof g), e.type, e.text);
        return 1;
    }
    static const unsigned int vr[] = {VR_f_ref};
    return usmf_put_outputs(v, vr, &f_ref, 1, t, msg, n);
}

/* f_ref is publish's value at the core's time (compared by the FMI layer), which must be the state's
   communication point `t` (init: the start time; a step: t + h, as the FMI layer computes it) */
static int check_core(const void *core, const double *v, double t, int stepping, char *msg, size_t n) {
    const Core *c = core;
    char a[USMF_NUM_LEN], b[USMF_NUM_LEN];
    if (!same_params(&c->p, v)) { snprintf(msg, n, "its parameters are not the parameter values"); return 1; }
    if (stepping && memcmp(&c->t, &t, sizeof t) != 0) {
        snprintf(msg, n, "its time %s s is not the communication point %s s", usmf_repr(c->t, a, sizeof a),
                 usmf_repr(t, b, sizeof b));
        return 1;
    }
    return ForceReference_check_state(&c->s, &c->p, msg, n);
}
