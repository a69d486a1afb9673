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

int PIDC_check(const PIDC_Params *p, char *msg, size_t n);
void PIDC_init(PIDC_State *s, const PIDC_Params *p);
/* u(t_k) into *u; USM_OK, or the Python exception of the step (common.h) */
int PIDC_step(PIDC_State *s, const PIDC_Params *p, double h, double x, double f, double f_ref, double *u);

/* A state from an FMU state (p: its checked parameters), before it is used: what PIDC_init derives
   from p, the flags, the bounded estimates. 0 if valid, else 1 and the reason. */
int PIDC_check_state(const PIDC_State *s, const PIDC_Params *p, char *msg, size_t n);

#endif
