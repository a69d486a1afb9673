/* Test helper for tests/native/test_native_laws.py: the sizes of the C law structs (the test
 * allocates the states and checks that its ctypes Params structs have the C layout). */
#include <stddef.h>

#include "bcitsmc.h"
#include "fpi.h"
#include "itsmc.h"
#include "pidc.h"
#include "smcc.h"

#define SIZES(L) \
    size_t laws_state_size_##L(void) { return sizeof(L##_State); } \
    size_t laws_params_size_##L(void) { return sizeof(L##_Params); }

SIZES(BCITSMC)
SIZES(ITSMC)
SIZES(SMCC)
SIZES(PIDC)
SIZES(FPI)

/* The internal signals of a state, in the order the test names them (laws_signal_names in
 * test_native_laws.py), for a comparison with the Python law's attributes at every step. */
#define BASE(s) (s)->base.u, (s)->base.u_unsat, (double)(s)->base.saturated, (s)->base.diff.x_hat, \
    (s)->base.diff.v_hat, (s)->base.diff.a_hat, (s)->base.imp.e_l

#define SIGNALS(L, ...) \
    size_t laws_signals_##L(const L##_State *s, double *out) \
    { \
        const double v[] = {__VA_ARGS__}; \
        size_t i; \
        for (i = 0; i < sizeof v / sizeof v[0]; i++) out[i] = v[i]; \
        return sizeof v / sizeof v[0]; \
    }

SIGNALS(BCITSMC, BASE(s), s->sl.z0, s->sl.I_s, s->chi_1, s->J, s->X_2, s->I_K, s->K_s_hat, s->z, s->sigma_1,
        s->sigma_2, s->phi, s->eps, s->chi_2, s->eps_bar, s->e_l, s->e_f)
SIGNALS(ITSMC, BASE(s), s->sl.z0, s->sl.I_s, s->K_s_hat, s->z, s->sigma, s->eps_bar, s->e_l, s->e_f)
SIGNALS(SMCC, BASE(s), s->k_p, s->k_v, s->xi, s->sigma, s->e_f)
SIGNALS(PIDC, BASE(s), s->x_r, s->v_r, s->I_e, s->e, s->e_f)
SIGNALS(FPI, s->I, s->u)
