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

USM_LAW_API(FPI)   /* FPI_check, _init, _step, _check_state (common.h) */

#endif
