/*
 * ITSMC: integral terminal sliding mode impedance control, the paper's baseline (46) with the
 * adaptive law (41); C99 twin of controller_fmu/itsmc.py, bit for bit. Notation: itsmc.c and the
 * Python module docstring.
 */
#ifndef USMFORCE_ITSMC_H
#define USMFORCE_ITSMC_H

#include <stddef.h>

#include "ITSMC_params.h"   /* generated from the Python VARIABLES table */
#include "common.h"

typedef struct {
    usm_Base base;
    usm_Sliding sl;   /* z(0) and int (z + k_2 sig(z)^rho) dt of (19) */
    double K_s_hat;   /* adaptive switching gain (41) */
    /* the internal signals of the last step */
    double z, sigma, eps_bar, e_l, e_f;
} ITSMC_State;

USM_LAW_API(ITSMC)   /* ITSMC_check, _init, _step, _check_state (common.h) */

#endif
