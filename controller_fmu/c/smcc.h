/*
 * SMCC: sliding-mode impedance control after Liaw & Shirinzadeh [25], the paper's baseline (45);
 * C99 twin of controller_fmu/smcc.py, bit for bit. Notation: smcc.c and the Python docstring.
 */
#ifndef USMFORCE_SMCC_H
#define USMFORCE_SMCC_H

#include <stddef.h>

#include "SMCC_params.h"   /* generated from the Python VARIABLES table */
#include "common.h"

typedef struct {
    usm_Base base;
    double k_p;       /* = K_i = k_i/m_i (derived) */
    double k_v;       /* = C_i - alpha (derived) */
    double xi;        /* impedance filter state (45) */
    /* the internal signals of the last step */
    double sigma, e_f;
} SMCC_State;

USM_LAW_API(SMCC)   /* SMCC_check, _init, _step, _check_state (common.h) */

#endif
