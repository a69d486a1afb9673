/* usmf_core.h: what the FMI 2.0 and FMI 3.0 layers (usmf_fmi2.c, usmf_fmi3.c) share.
 *
 * One instance = one contiguous block of plain old data: a head (mode, flags, times), the value
 * array (values[vr], Integer values as exact doubles) and the model core (usmf_model.h). The
 * core part (usmf_core.c) is everything that does not depend on the FMI version: the block, the
 * value checks and setters, the preview of outputs in Initialization Mode, the checked publish
 * and step, the FMU state (copy, check, serialisation) and the messages. A layer maps its
 * functions onto these, checks the calls allowed in each state (its own table: the state
 * machines differ) and logs through its own callback.
 *
 * Every usmf_* function that can fail logs the reason through the instance's `log_error` and
 * returns 1; 0 is success.
 */
#ifndef USMF_CORE_H
#define USMF_CORE_H

#include <stddef.h>

#include "usmf_model.h"
#include "usmf_ns.h"   /* the external names are the model's: <MODEL>_usmf_fail */
#define usmf_head USMF_NS(usmf_head)
#define usmf_fail USMF_NS(usmf_fail)
#define usmf_new_block USMF_NS(usmf_new_block)
#define usmf_free_block USMF_NS(usmf_free_block)
#define usmf_allowed USMF_NS(usmf_allowed)
#define usmf_setup USMF_NS(usmf_setup)
#define usmf_enter_init USMF_NS(usmf_enter_init)
#define usmf_exit_init USMF_NS(usmf_exit_init)
#define usmf_terminate USMF_NS(usmf_terminate)
#define usmf_reset USMF_NS(usmf_reset)
#define usmf_read USMF_NS(usmf_read)
#define usmf_value_of USMF_NS(usmf_value_of)
#define usmf_set USMF_NS(usmf_set)
#define usmf_do_step USMF_NS(usmf_do_step)
#define usmf_get_state USMF_NS(usmf_get_state)
#define usmf_set_state USMF_NS(usmf_set_state)
#define usmf_free_state USMF_NS(usmf_free_state)
#define usmf_serialized_size USMF_NS(usmf_serialized_size)
#define usmf_serialize USMF_NS(usmf_serialize)
#define usmf_deserialize USMF_NS(usmf_deserialize)

/* the states both versions' co-simulation state machines have (FMI 2.0's Step Mode is
   stepComplete; FMI 3.0 without event mode: Step Mode) */
typedef enum { USMF_INSTANTIATED = 0, USMF_INIT = 1, USMF_STEP = 2, USMF_TERMINATED = 3 } usmf_Mode;
enum { USMF_IN_INSTANTIATED = 1 << USMF_INSTANTIATED, USMF_IN_INIT = 1 << USMF_INIT, USMF_IN_STEP = 1 << USMF_STEP,
       USMF_IN_TERMINATED = 1 << USMF_TERMINATED };

typedef struct {
    int mode;        /* usmf_Mode */
    int previewed;   /* the outputs hold the preview of the current parameters (Initialization Mode) */
    int built;       /* the core was built (exit from Initialization Mode succeeded) */
    int failed;      /* the last doStep failed: no further step before a state restore or reset */
    double start_time;
    double time;     /* the communication point the outputs belong to */
} usmf_Head;

/* what differs between the versions in the messages and the variables */
typedef struct {
    const char *type_name[2];   /* [USMF_REAL], [USMF_INTEGER]: "a Real" / "a Float64" ... */
    const char *set_state;      /* the name of the set-FMU-state function, for the messages */
    int time_vr;                /* 1: value reference n_vars is the time (FMI 3.0's independent variable) */
} usmf_Api;

typedef struct usmf_Instance usmf_Instance;
struct usmf_Instance {
    const usmf_Api *api;
    void (*log_error)(usmf_Instance *c, const char *text);   /* the layer's logger, status error */
    char *name;
    size_t values_offset, core_offset, block_size;
    unsigned char *block;   /* usmf_Head, values, core */
};

usmf_Head *usmf_head(const usmf_Instance *c);

/* "<instance>: <text>" through log_error; returns 1 */
int usmf_fail(usmf_Instance *c, const char *fmt, ...);

/* Allocate the block of `c` (api and log_error already set) and give it the start values;
   1 if out of memory. usmf_free_block releases what usmf_new_block allocated. */
int usmf_new_block(usmf_Instance *c, const char *name);
void usmf_free_block(usmf_Instance *c);

/* 1 if a call allowed in the states of `mask` (USMF_IN_*) may be made now; else logs
   "<fn> is not allowed in state <state>" and returns 0 */
int usmf_allowed(usmf_Instance *c, int mask, const char *fn);

int usmf_setup(usmf_Instance *c, const char *fn, int tolerance_defined, double tolerance, double start_time,
               int stop_time_defined, double stop_time);
void usmf_enter_init(usmf_Instance *c);
int usmf_exit_init(usmf_Instance *c);
void usmf_terminate(usmf_Instance *c);
void usmf_reset(usmf_Instance *c);

/* The value array after checking `vr` (each names a variable of `type`; the time if the api has
   it) and, in Initialization Mode, computing the preview; NULL if refused. Read the time with
   usmf_value_of. */
const double *usmf_read(usmf_Instance *c, const char *fn, const unsigned int vr[], size_t nvr, int type);
double usmf_value_of(const usmf_Instance *c, const double *v, unsigned int vr);
/* all or nothing: every value checked as the pythonfmu setters check it, then all stored;
   `value` (doubles) or `ivalue` (integers) */
int usmf_set(usmf_Instance *c, const char *fn, const unsigned int vr[], size_t nvr, int type, const double *value,
             const int *ivalue);

/* one communication step in Step Mode: h > 0, not after a failed step, at the last communication point */
int usmf_do_step(usmf_Instance *c, double t, double h);

/* FMU state: a copy of the block, checked before it is used (`fn`: the calling function's name) */
int usmf_get_state(usmf_Instance *c, const char *fn, void **state);
int usmf_set_state(usmf_Instance *c, const char *fn, void *state);
void usmf_free_state(void **state);
int usmf_serialized_size(usmf_Instance *c, const char *fn, void *state, size_t *size);
int usmf_serialize(usmf_Instance *c, const char *fn, void *state, unsigned char *out, size_t size);
int usmf_deserialize(usmf_Instance *c, const char *fn, const unsigned char *in, size_t size, void **state);

#endif
