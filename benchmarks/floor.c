/* The floor of the benchmark (usmforce bench, issue 15 item 6): the Table II loop as a plain C
 * loop in one process, no FMI.
 *
 * The three model cores (reference, controller law, plant) are linked in through their generated
 * bindings (<MODEL>_usmf_model of usmforce.tools.native_build's <MODEL>_model.c, this file compiled
 * with -DFLOOR_PLANT=USMPlant_usmf_model and so on; no FMI call is made): init, publish and
 * step on each model's value array, in the Gauss-Seidel order of usmforce.cosim.master (at t_k
 * the controller reads x(t_k), f(t_k), f_ref(t_k) and steps; row k is recorded; then the
 * reference and the plant step, the plant with u_k). Rows: time, f_ref, u, x, f, x_true, v_true,
 * f_true (usmforce.cosim.cores.COLUMNS), so the benchmark checks them against the master's.
 */
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "usmf_model.h"

extern const usmf_Model FLOOR_REFERENCE, FLOOR_CONTROLLER, FLOOR_PLANT;

static const usmf_Model *floor_model(int m)
{
    return m == 0 ? &FLOOR_REFERENCE : m == 1 ? &FLOOR_CONTROLLER : &FLOOR_PLANT;
}

/* Number of variables of model m (0 reference, 1 controller, 2 plant). */
int64_t floor_n_vars(int m) { return (int64_t)floor_model(m)->n_vars; }

/* The start values of model m's table; the value reference of `name` is returned by floor_vr. */
void floor_start_values(int m, double *v)
{
    const usmf_Model *M = floor_model(m);
    for (size_t i = 0; i < M->n_vars; i++)
        v[i] = M->vars[i].start;
}

int floor_vr(int m, const char *name)
{
    const usmf_Model *M = floor_model(m);
    for (size_t i = 0; i < M->n_vars; i++)
        if (strcmp(M->vars[i].name, name) == 0)
            return (int)i;
    return -1;
}

/* n steps of h from start; rows: (n + 1) x 8. 0, or 1 and the message. */
int floor_run(double *vr, double *vc, double *vp, int64_t n, double start, double h, double *rows,
              char *msg, size_t nmsg)
{
    const usmf_Model *R = &FLOOR_REFERENCE, *C = &FLOOR_CONTROLLER, *P = &FLOOR_PLANT;
    int r_f_ref = floor_vr(0, "f_ref"), c_x = floor_vr(1, "x"), c_f = floor_vr(1, "f"), c_f_ref = floor_vr(1, "f_ref"),
        c_u = floor_vr(1, "u"), p_u = floor_vr(2, "u"), p_x = floor_vr(2, "x"), p_f = floor_vr(2, "f"),
        p_xt = floor_vr(2, "x_true"), p_vt = floor_vr(2, "v_true"), p_ft = floor_vr(2, "f_true");
    void *cr = calloc(1, R->core_size), *cc = calloc(1, C->core_size), *cp = calloc(1, P->core_size);
    int rc = 1;
    if (!cr || !cc || !cp) {
        snprintf(msg, nmsg, "out of memory");
        goto done;
    }
    if (R->init(cr, vr, start, msg, nmsg) || R->publish(cr, vr, msg, nmsg)
        || C->init(cc, vc, start, msg, nmsg) || C->publish(cc, vc, msg, nmsg)
        || P->init(cp, vp, start, msg, nmsg) || P->publish(cp, vp, msg, nmsg))
        goto done;
    for (int64_t k = 0; k <= n; k++) {
        double t = start + (double)k * h;
        vc[c_x] = vp[p_x];
        vc[c_f] = vp[p_f];
        vc[c_f_ref] = vr[r_f_ref];
        if (C->step(cc, vc, t, h, msg, nmsg))
            goto done;
        double *row = rows + 8 * k;
        row[0] = t;
        row[1] = vr[r_f_ref];
        row[2] = vc[c_u];
        row[3] = vp[p_x];
        row[4] = vp[p_f];
        row[5] = vp[p_xt];
        row[6] = vp[p_vt];
        row[7] = vp[p_ft];
        if (k == n)
            break;
        if (R->step(cr, vr, t, h, msg, nmsg))
            goto done;
        vp[p_u] = vc[c_u];
        if (P->step(cp, vp, t, h, msg, nmsg))
            goto done;
    }
    rc = 0;
done:
    free(cr);
    free(cc);
    free(cp);
    return rc;
}
