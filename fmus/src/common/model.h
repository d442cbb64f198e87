/*
 * The small interface between the generic FMI wrappers (fmi2_wrapper.c,
 * fmi3_wrapper.c) and one plant model (<model>/model.c).
 *
 * All plants here are control-affine and fully actuated,
 *     xdot = F(t, x) = f(x) + u + d(t),   d_i(t) = d_amp * cos(d_freq * t),
 * so a model only supplies the drift f(x); the integrators, variable access,
 * FMU-state snapshots and the FMI state machine are written once in
 * model_core.c.
 *
 * model_config.h is generated per FMU by fmus/build.py from the Python table
 * in fmus/models.py (the same table that produces modelDescription.xml), so
 * value references, start values and sizes cannot drift apart.
 */
#ifndef LBKAN_MODEL_H
#define LBKAN_MODEL_H

#include <stddef.h>

/* Numerically identical to fmi2Status and fmi3Status (OK .. Fatal). */
typedef enum {
    STATUS_OK = 0, STATUS_WARNING, STATUS_DISCARD, STATUS_ERROR, STATUS_FATAL
} Status;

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

#include "model_config.h"   /* generated: N_STATES, RP_*, IP_*, MODEL_VARIABLES, ... */

/* Modes of the FMI state machines, merged for 2.0 / 3.0 and CS / ME. */
typedef enum {
    MODE_INSTANTIATED = 1 << 0,
    MODE_INITIALIZATION = 1 << 1,
    MODE_EVENT = 1 << 2,
    MODE_CONTINUOUS_TIME = 1 << 3,
    MODE_STEP = 1 << 4,
    MODE_TERMINATED = 1 << 5,
    MODE_ERROR = 1 << 6
} Mode;

#define MODES_RUNNING (MODE_EVENT | MODE_CONTINUOUS_TIME | MODE_STEP)
#define MODES_SETUP (MODE_INSTANTIATED | MODE_INITIALIZATION)
#define MODES_ANY 0x7f

/*
 * Everything an FMU state snapshot must capture. Plain data on purpose: a
 * snapshot (get/set/serialize FMU state) is a struct copy, so it can never
 * forget a field that is added later.
 */
typedef struct {
    Mode mode;
    double time;
    double x[N_STATES];
    double u[N_STATES];
    double rp[N_REAL_PARAMS];
    int ip[N_INT_PARAMS];
    int terminated;                 /* fmi2Terminated: a step was discarded for good */
    double last_successful_time;    /* fmi2LastSuccessfulTime */
} ModelState;

typedef struct ModelInstance ModelInstance;

/* Wrapper-specific adapter from a formatted message to the FMI logger. */
typedef void (*LogSink)(ModelInstance *m, Status status, const char *category, const char *message);

struct ModelInstance {
    ModelState s;
    int is_cosim;
    int logging_on;
    char *name;
    LogSink sink;
    void *(*alloc)(size_t nobj, size_t size);   /* FMI 2.0 wants the master's allocator */
    void (*dealloc)(void *p);
};

/* ---- implemented by each model (<model>/model.c) ---- */

/* The true drift f(x), without input and disturbance. */
void model_drift(const ModelState *s, const double *x, double *f);

/* Parameter sanity checks at the end of initialisation; log and return
 * STATUS_ERROR to refuse. */
Status model_validate(ModelInstance *m);

/* Called at the start of every doStep before integrating; a healthy plant
 * returns STATUS_OK. Fault injection lives here. */
Status model_before_step(ModelInstance *m, double t, double h);

/* ---- provided by model_core.c ---- */

ModelInstance *core_instantiate(size_t instance_size, const char *name, int is_cosim, int logging_on,
                                void *(*alloc)(size_t, size_t), void (*dealloc)(void *), LogSink sink);
void core_free(ModelInstance *m);
void core_reset(ModelInstance *m);
void core_log(ModelInstance *m, Status status, const char *category, const char *fmt, ...);
int core_check_mode(ModelInstance *m, int allowed, const char *function);

void core_rhs(const ModelState *s, double t, const double *x, double *dx);
Status core_do_step(ModelInstance *m, double t, double h);
Status core_exit_initialization(ModelInstance *m);

Status core_get_real(ModelInstance *m, unsigned vr, double *value);
Status core_set_real(ModelInstance *m, unsigned vr, double value);
Status core_get_int(ModelInstance *m, unsigned vr, int *value);
Status core_set_int(ModelInstance *m, unsigned vr, int value);

Status core_set_states(ModelInstance *m, const double *x, size_t nx);
Status core_check_nx(ModelInstance *m, size_t nx, const char *function);

Status core_get_snapshot(ModelInstance *m, void **snapshot);
Status core_set_snapshot(ModelInstance *m, const void *snapshot);
void core_free_snapshot(ModelInstance *m, void **snapshot);
size_t core_serialized_size(void);
Status core_serialize(ModelInstance *m, const void *snapshot, unsigned char *buffer, size_t size);
Status core_deserialize(ModelInstance *m, const unsigned char *buffer, size_t size, void **snapshot);

#endif
