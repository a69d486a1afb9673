/*
 * FPI: a plain PI force loop, the project's sanity baseline (not in the paper); C99 twin of
 * controller_fmu/fpi.py, bit for bit. Notation: fpi.c.
 */
#ifndef USMFORCE_FPI_H
#define USMFORCE_FPI_H

#include <stddef.h>

#include "FPI_params.h"   /* generated from the Python VARIABLES table */
#include "common.h"

typedef struct {
    double I;         /* integral of the force error [N s] */
    double u;         /* the last output [V] */
} FPI_State;

int FPI_check(const FPI_Params *p, char *msg, size_t n);
void FPI_init(FPI_State *s, const FPI_Params *p);
/* u(t_k) into *u; USM_OK, or the Python exception of the step (common.h) */
int FPI_step(FPI_State *s, const FPI_Params *p, double h, double x, double f, double f_ref, double *u);

/* A state from an FMU state: FPI's state (the integral, the last u) has no index, count or derived
   value; every value a run can reach is valid. Kept for the one interface of every law. */
int FPI_check_state(const FPI_State *s, const FPI_Params *p, char *msg, size_t n);

#endif
