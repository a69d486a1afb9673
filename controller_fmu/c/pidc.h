/*
 * PIDC: position-based impedance control, the paper's baseline (44); C99 twin of
 * controller_fmu/pidc.py, bit for bit. Notation: pidc.c and the Python module docstring.
 */
#ifndef USMFORCE_PIDC_H
#define USMFORCE_PIDC_H

#include <stddef.h>

#include "PIDC_params.h"   /* generated from the Python VARIABLES table */
#include "common.h"

typedef struct {
    usm_Base base;
    double x_r, v_r;  /* impedance position reference (3) and its velocity */
    double I_e;       /* int e dt (44) */
    /* the internal signals of the last step */
    double e, e_f;
} PIDC_State;

USM_LAW_API(PIDC)   /* PIDC_check, _init, _step, _check_state (common.h) */

#endif
