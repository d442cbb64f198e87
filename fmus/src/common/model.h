/*
 * The plant half of the component interface (fmu_core.h): what one plant
 * model (<model>/model.c) supplies and what model_core.c shares between them.
 *
 * The first-order plants here are control-affine and fully actuated,
 *     xdot = F(t, x) = f(x) + u + d(t),   d_i(t) = d_amp * cos(d_freq * t),
 * so a model only supplies the drift f(x); the integrators, variable access
 * and continuous states are written once in model_core.c, the FMI state
 * machine and snapshots once in fmu_core.c.  A second-order (mechanical)
 * plant (MODEL_SECOND_ORDER: x = [q; qdot], N_INPUTS = N_STATES / 2 torques)
 * supplies its whole right-hand side, model_rhs, and its drift
 * f = [qdot; qddot(tau = 0)].
 *
 * model_config.h is generated per FMU by fmus/build_fmus.py from the Python table
 * in fmus/models.py (the same table that produces modelDescription.xml), so
 * value references, start values and sizes cannot drift apart.
 */
#ifndef LBKAN_MODEL_H
#define LBKAN_MODEL_H

#include "fmu_types.h"
#include "model_config.h"   /* generated: N_STATES, RP_*, IP_*, MODEL_VARIABLES, ... */

typedef enum {
    VAR_TIME, VAR_STATE, VAR_DERIVATIVE, VAR_INPUT, VAR_OUTPUT, VAR_REAL_PARAM, VAR_INT_PARAM
} VarKind;

typedef struct {
    unsigned vr;
    VarKind kind;
    int index;          /* into x/u/f (states, inputs, outputs) or rp/ip (parameters) */
    double start;
    int min, max;       /* checked on integer parameters only */
    const char *name;
} VarInfo;

/* Everything an FMU state snapshot must capture (fmu_core.h: plain data). */
typedef struct {
    Mode mode;
    double time;
    int terminated;                 /* fmi2Terminated: a step was discarded for good */
    double last_successful_time;    /* fmi2LastSuccessfulTime */
    double x[N_STATES];
    double u[N_INPUTS];
    double rp[N_REAL_PARAMS];
    int ip[N_INT_PARAMS];
} ModelState;

#include "fmu_core.h"

/* ---- implemented by each model (<model>/model.c) ---- */

/* The true drift f(x), without input and disturbance. */
void model_drift(const ModelState *s, const double *x, double *f);

#if MODEL_SECOND_ORDER
/* The state derivative dx = [qdot; qddot(u) + d] with the inputs s->u held and the disturbance d
 * (the same on every acceleration). */
void model_rhs(const ModelState *s, const double *x, double d, double *dx);
#endif

/* Parameter sanity checks at the end of initialisation; log and return
 * STATUS_ERROR to refuse. */
Status model_validate(ModelInstance *m);

/* Called at the start of every doStep before integrating; a healthy plant
 * returns STATUS_OK. Fault injection lives here. */
Status model_before_step(ModelInstance *m, double t, double h);

/* ---- model_core.c ---- */

void core_rhs(const ModelState *s, double t, const double *x, double *dx);

#endif
