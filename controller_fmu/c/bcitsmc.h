/*
 * BCITSMC: integral backstepping impedance control with an integral terminal sliding function
 * (paper section IV, (16)-(43)); C99 twin of controller_fmu/bcitsmc.py, bit for bit.
 * Notation, derivations and initial conditions: the Python module docstring and
 * docs/controllers.md; bcitsmc.c repeats the equations.
 */
#ifndef USMFORCE_BCITSMC_H
#define USMFORCE_BCITSMC_H

#include <stddef.h>

#include "BCITSMC_params.h"   /* generated from the Python VARIABLES table */
#include "common.h"

typedef struct {
    usm_Base base;
    usm_Sliding sl;   /* z(0) and int (z + k_2 sig(z)^rho) dt of (19) */
    double chi_1;     /* (23) */
    double J;         /* int (xi_1 sigma_1 + lambda_1 chi_1) dt, gives chi_2 */
    double X_2;       /* int chi_2 dt */
    double I_K;       /* int K_s^ sign(eps) dt, (43) */
    double K_s_hat;   /* adaptive gain (33) */
    /* the internal signals of the last step (the Python attributes) */
    double z, sigma_1, sigma_2, phi, eps, chi_2, eps_bar, e_l, e_f;
} BCITSMC_State;

USM_LAW_API(BCITSMC)   /* BCITSMC_check, _init, _step, _check_state (common.h) */

#endif
