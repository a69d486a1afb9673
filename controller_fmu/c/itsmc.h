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
    double z0;        /* z(0), subtracted in (19) */
    double I_s;       /* int (z + k_2 sig(z)^rho) dt, part of (19) */
    double K_s_hat;   /* adaptive switching gain (41) */
    /* the internal signals of the last step */
    double z, sigma, eps_bar, e_l, e_f;
} ITSMC_State;

int ITSMC_check(const ITSMC_Params *p, char *msg, size_t n);
void ITSMC_init(ITSMC_State *s, const ITSMC_Params *p);
/* u(t_k) into *u; USM_OK, or the Python exception of the step (common.h) */
int ITSMC_step(ITSMC_State *s, const ITSMC_Params *p, double h, double x, double f, double f_ref, double *u);

/* A state from an FMU state (p: its checked parameters), before it is used: what ITSMC_init derives
   from p, the flags, the bounded estimates. 0 if valid, else 1 and the reason. */
int ITSMC_check_state(const ITSMC_State *s, const ITSMC_Params *p, char *msg, size_t n);

#endif
