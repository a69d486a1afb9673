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

int SMCC_check(const SMCC_Params *p, char *msg, size_t n);
void SMCC_init(SMCC_State *s, const SMCC_Params *p);
/* u(t_k) into *u; USM_OK, or the Python exception of the step (common.h) */
int SMCC_step(SMCC_State *s, const SMCC_Params *p, double h, double x, double f, double f_ref, double *u);

/* A state from an FMU state (p: its checked parameters), before it is used: what SMCC_init derives
   from p, the flags, the bounded estimates. 0 if valid, else 1 and the reason. */
int SMCC_check_state(const SMCC_State *s, const SMCC_Params *p, char *msg, size_t n);

#endif
