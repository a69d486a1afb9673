/* usmf_model.h: what the shared FMI 2.0 layer (usmf_fmi2.c) needs of a model.
 *
 * Reference-FMUs style: the FMI glue knows nothing of the physics or the control law; each
 * model's generated <MODEL>_model.c (usmforce.tools.native_sources) defines `usmf_model`: the
 * variable table (value reference = index, the same as the pythonfmu FMU), the size of the
 * model's core (plain old data: no pointers, so an FMU state is a memcpy of it) and the
 * functions that bind the core to the value array, and check a core that comes from an FMU state.
 *
 * Every value lives in `values[vr]` (Integer values as exact doubles). The messages a function
 * writes are the text the pythonfmu FMU logs after "<instance>: ".
 */
#ifndef USMF_MODEL_H
#define USMF_MODEL_H

#include <stddef.h>

#include "usmf_ns.h"   /* the external names are the model's: <MODEL>_usmf_model */
#define usmf_model USMF_NS(usmf_model)
#define usmf_check_var USMF_NS(usmf_check_var)
#define usmf_put_outputs USMF_NS(usmf_put_outputs)

enum { USMF_REAL = 0, USMF_INTEGER = 1 };
enum { USMF_PARAMETER = 0, USMF_INPUT = 1, USMF_OUTPUT = 2 };

#define USMF_MSG_LEN 1024

typedef struct {
    const char *name;
    int type;                 /* USMF_REAL / USMF_INTEGER */
    int causality;            /* USMF_PARAMETER / USMF_INPUT / USMF_OUTPUT */
    double start;
    int has_lo, has_hi, lo_open, hi_open;
    double lo, hi;
    const char *unit_suffix;  /* " <unit>" as Var.check writes it after the value, or "" */
    const char *admissible;   /* Var.admissible(), e.g. "(0, inf)" */
} usmf_Var;

typedef struct {
    const char *identifier;   /* modelIdentifier */
    const char *guid;
    size_t n_vars;
    const usmf_Var *vars;
    size_t core_size;         /* bytes of the model core */
    /* Check the parameters (the table checks, then the model's cross checks) and build the core
       at the start time t0: the core the pythonfmu FMU builds in exitInitializationMode. */
    int (*init)(void *core, const double *values, double t0, char *msg, size_t n);
    /* Write the outputs after initialisation (pythonfmu's publish); may fail like the Python one. */
    int (*publish)(void *core, double *values, char *msg, size_t n);
    /* One communication step [t, t + h): read the inputs (finite: checked as they were set), advance, write the
       outputs through usmf_put_outputs, which writes them only if every one is finite (the FMI layer neither
       copies nor scans the values per step); a failed step writes no value. */
    int (*step)(void *core, double *values, double t, double h, char *msg, size_t n);
    /* A core from an FMU state (fmi2SetFMUstate, fmi2DeSerializeFMUstate), before it is used; the
       value array has passed the table checks. The core's parameters must be those of `values`
       (what init loaded), the model's cross checks must hold and the model's <Model>_check_state
       must accept the rest (indices, counts, flags, the values init derives); `stepping`: the state
       may be stepped (its last step did not fail), so what a step reads must be finite, and the
       outputs of `values` are those of the core at `time` (the communication point): the FMI layer
       compares those publish writes with publish's; check_core checks the others (an output a step
       writes, such as a controller's u) and the core's own output values against its state.
       0 if valid, else 1 and the reason. */
    int (*check_core)(const void *core, const double *values, double time, int stepping, char *msg, size_t n);
} usmf_Model;

extern const usmf_Model usmf_model;

/* Var.check(value) of usmforce.runtime.interface: 0 if admissible, else 1 and the message. */
int usmf_check_var(const usmf_Var *var, double value, char *msg, size_t n);

/* A step's outputs out[0..k) into v[vr[i]], only if every one is finite: 0; else nothing is written and
   1 with "step at t = <t, .6g> s: output <name> = <repr> is not finite" for the first non-finite one in
   value-reference order (TableSlave's check after a step, where the value is produced). */
int usmf_put_outputs(double *v, const unsigned int vr[], const double out[], size_t k, double t, char *msg, size_t n);

#endif
