typedef struct { USMPlant_Params p; USMPlant_State s; } Core;

static int init(void *core, const double *v, double t0, char *msg, size_t n) {
    Core *c = core;
    char m[USMF_MSG_LEN];
    (void)t0;
    if (table_checks(v, msg, n)) return 1;
    load_params(&c->p, v);
    if (USMPlant_check(&c->p, m, sizeof m)) { snprintf(msg, n, "invalid parameters: %s", m); return 1; }
    if (USMPlant_init(&c->s, &c->p, m, sizeof m)) { snprintf(msg, n, "initialisation: %s", m); return 1; }
    return 0;
}

/* the outputs at the last communication point, in the order of OUTPUT_VRS */
static const unsigned int OUTPUT_VRS[] = {VR_x, VR_f, VR_x_true, VR_v_true, VR_f_true};
static void outputs(const Core *c, double out[5]) {
    out[0] = c->s.x_meas;
    out[1] = c->s.f_meas;
    out[2] = c->s.x_true;
    out[3] = c->s.v_true;
    out[4] = c->s.f_true;
}

static int publish(void *core, double *v, char *msg, size_t n) {
    double out[5];
    (void)msg; (void)n;
    outputs(core, out);
    for (size_t i = 0; i < 5; i++) v[OUTPUT_VRS[i]] = out[i];
    return 0;
}

static int step(void *core, double *v, double t, double h, char *msg, size_t n) {
    Core *c = core;
    char m[USMF_MSG_LEN], g[USMF_NUM_LEN];
    double out[5];
    if (USMPlant_step(&c->s, &c->p, t, h, v[VR_u], m, sizeof m)) {
        snprintf(msg, n, "step at t = %s s: %s", usmf_fmt_g(t, 6, g, sizeof g), m);
        return 1;
    }
    outputs(c, out);
    return usmf_put_outputs(v, OUTPUT_VRS, out, 5, t, msg, n);
}

/* the outputs themselves are publish's copies of the core's (compared by the FMI layer); the core's
   output values against its state: USMPlant_check_state */
static int check_core(const void *core, const double *v, double t, int stepping, char *msg, size_t n) {
    const Core *c = core;
    char m[USMF_MSG_LEN];
    (void)t;
    if (!same_params(&c->p, v)) { snprintf(msg, n, "its parameters are not the parameter values"); return 1; }
    if (USMPlant_check(&c->p, m, sizeof m)) { snprintf(msg, n, "invalid parameters: %s", m); return 1; }
    return USMPlant_check_state(&c->s, &c->p, stepping, msg, n);
}
