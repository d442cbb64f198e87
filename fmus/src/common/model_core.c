/*
 * FMI-agnostic core shared by the FMI 2.0 and 3.0 wrappers: instance life
 * cycle, variable access by value reference, the fixed-step co-simulation
 * integrators and FMU-state snapshots.
 */
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <string.h>

#include "model.h"

static const VarInfo VARIABLES[] = { MODEL_VARIABLES };
static const size_t N_VARIABLES = sizeof(VARIABLES) / sizeof(VARIABLES[0]);

/* Serialized snapshots start with this tag so a buffer from another model
 * (or another build with a different layout) is refused, not misread. */
#define SNAPSHOT_MAGIC 0x4c424b53u  /* "LBKS" */

typedef struct {
    unsigned magic;
    unsigned size;
} SnapshotHeader;

ModelInstance *core_instantiate(size_t instance_size, const char *name, int is_cosim, int logging_on,
                                void *(*alloc)(size_t, size_t), void (*dealloc)(void *), LogSink sink)
{
    ModelInstance *m;
    if (!name) name = "";
    m = (ModelInstance *)alloc(1, instance_size);   /* alloc is calloc-like: zeroed */
    if (!m) return NULL;
    m->name = (char *)alloc(strlen(name) + 1, 1);
    if (!m->name) {
        dealloc(m);
        return NULL;
    }
    strcpy(m->name, name);
    m->is_cosim = is_cosim;
    m->logging_on = logging_on;
    m->alloc = alloc;
    m->dealloc = dealloc;
    m->sink = sink;
    core_reset(m);
    return m;
}

void core_free(ModelInstance *m)
{
    if (!m) return;
    m->dealloc(m->name);
    m->dealloc(m);
}

void core_reset(ModelInstance *m)
{
    size_t k;
    memset(&m->s, 0, sizeof(m->s));
    for (k = 0; k < N_VARIABLES; k++) {
        const VarInfo *v = &VARIABLES[k];
        switch (v->kind) {
        case VAR_STATE: m->s.x[v->index] = v->start; break;
        case VAR_INPUT: m->s.u[v->index] = v->start; break;
        case VAR_REAL_PARAM: m->s.rp[v->index] = v->start; break;
        case VAR_INT_PARAM: m->s.ip[v->index] = (int)v->start; break;
        default: break;
        }
    }
    m->s.mode = MODE_INSTANTIATED;
}

/*
 * Error and Fatal are always reported so a master learns why a run ended even
 * with logging off; everything else (Discard reasons, Warnings, events) only
 * when the master switched logging on.
 */
void core_log(ModelInstance *m, Status status, const char *category, const char *fmt, ...)
{
    char message[512];
    va_list args;
    if (!m || !m->sink) return;
    if (status < STATUS_ERROR && !m->logging_on) return;
    va_start(args, fmt);
    vsnprintf(message, sizeof(message), fmt, args);
    va_end(args);
    m->sink(m, status, category, message);
}

static const char *mode_name(Mode mode)
{
    switch (mode) {
    case MODE_INSTANTIATED: return "Instantiated";
    case MODE_INITIALIZATION: return "Initialization Mode";
    case MODE_EVENT: return "Event Mode";
    case MODE_CONTINUOUS_TIME: return "Continuous-Time Mode";
    case MODE_STEP: return "Step Mode";
    case MODE_TERMINATED: return "Terminated";
    default: return "Error";
    }
}

/* Returns 1 if the call is legal now; otherwise logs why and returns 0. */
int core_check_mode(ModelInstance *m, int allowed, const char *function)
{
    if (!m) return 0;
    if (m->s.mode & allowed) return 1;
    core_log(m, STATUS_ERROR, "logStatusError", "%s must not be called in %s.", function,
             mode_name(m->s.mode));
    return 0;
}

static const VarInfo *find_variable(unsigned vr)
{
    size_t k;
    for (k = 0; k < N_VARIABLES; k++)
        if (VARIABLES[k].vr == vr) return &VARIABLES[k];
    return NULL;
}

/* F(t, x) = f(x) + u + d(t), summed left to right: (f + u) + d. The Python /
 * numba reference implementations must use the same order to agree bitwise. */
void core_rhs(const ModelState *s, double t, const double *x, double *dx)
{
    double f[N_STATES];
    const double d = s->rp[RP_d_amp] * cos(s->rp[RP_d_freq] * t);
    int i;
    model_drift(s, x, f);
    for (i = 0; i < N_STATES; i++) dx[i] = f[i] + s->u[i] + d;
}

static void euler_substep(ModelState *s, double ts, double hs)
{
    double k1[N_STATES];
    int i;
    core_rhs(s, ts, s->x, k1);
    for (i = 0; i < N_STATES; i++) s->x[i] += hs * k1[i];
}

/* Classical RK4; the expressions are spelled exactly as in fmus/README.md. */
static void rk4_substep(ModelState *s, double ts, double hs)
{
    double k1[N_STATES], k2[N_STATES], k3[N_STATES], k4[N_STATES], xs[N_STATES];
    int i;
    core_rhs(s, ts, s->x, k1);
    for (i = 0; i < N_STATES; i++) xs[i] = s->x[i] + hs / 2 * k1[i];
    core_rhs(s, ts + hs / 2, xs, k2);
    for (i = 0; i < N_STATES; i++) xs[i] = s->x[i] + hs / 2 * k2[i];
    core_rhs(s, ts + hs / 2, xs, k3);
    for (i = 0; i < N_STATES; i++) xs[i] = s->x[i] + hs * k3[i];
    core_rhs(s, ts + hs, xs, k4);
    for (i = 0; i < N_STATES; i++) s->x[i] += hs / 6 * (k1[i] + 2 * k2[i] + 2 * k3[i] + k4[i]);
}

Status core_do_step(ModelInstance *m, double t, double h)
{
    Status status;
    int n, k;
    double hs;
    if (!core_check_mode(m, MODE_STEP, "doStep")) return STATUS_ERROR;
    if (!(h > 0)) {
        core_log(m, STATUS_ERROR, "logStatusError", "doStep: communication step size %g must be > 0.", h);
        return STATUS_ERROR;
    }
    status = model_before_step(m, t, h);
    if (status == STATUS_DISCARD) {
        /* Nothing was integrated: the FMU stays at t and cannot go further. */
        m->s.terminated = 1;
        m->s.last_successful_time = t;
        return status;
    }
    if (status >= STATUS_ERROR) {
        m->s.mode = MODE_ERROR;
        return status;
    }
    n = m->s.ip[IP_n_substeps];
    hs = h / n;
    for (k = 0; k < n; k++) {
        /* substep start from the index, never accumulated */
        const double ts = t + k * hs;
        if (m->s.ip[IP_integrator] == 0) euler_substep(&m->s, ts, hs);
        else rk4_substep(&m->s, ts, hs);
    }
    m->s.time = t + h;
    m->s.last_successful_time = m->s.time;
    return status;
}

Status core_exit_initialization(ModelInstance *m)
{
    Status status;
    if (!core_check_mode(m, MODE_INITIALIZATION, "exitInitializationMode")) return STATUS_ERROR;
    status = model_validate(m);
    if (status >= STATUS_ERROR) return status;
    m->s.mode = m->is_cosim ? MODE_STEP : MODE_EVENT;
    return status;
}

static Status unknown_vr(ModelInstance *m, unsigned vr, const char *what)
{
    core_log(m, STATUS_ERROR, "logStatusError", "%s: unknown value reference %u.", what, vr);
    return STATUS_ERROR;
}

Status core_get_real(ModelInstance *m, unsigned vr, double *value)
{
    const VarInfo *v = find_variable(vr);
    double buf[N_STATES];
    if (!v || v->kind == VAR_INT_PARAM) return unknown_vr(m, vr, "get Real/Float64");
    switch (v->kind) {
    case VAR_TIME: *value = m->s.time; break;
    case VAR_STATE: *value = m->s.x[v->index]; break;
    case VAR_INPUT: *value = m->s.u[v->index]; break;
    case VAR_REAL_PARAM: *value = m->s.rp[v->index]; break;
    case VAR_OUTPUT:
        model_drift(&m->s, m->s.x, buf);
        *value = buf[v->index];
        break;
    case VAR_DERIVATIVE:
        core_rhs(&m->s, m->s.time, m->s.x, buf);
        *value = buf[v->index];
        break;
    default: return unknown_vr(m, vr, "get Real/Float64");
    }
    return STATUS_OK;
}

Status core_set_real(ModelInstance *m, unsigned vr, double value)
{
    const VarInfo *v = find_variable(vr);
    if (!v || v->kind == VAR_INT_PARAM) return unknown_vr(m, vr, "set Real/Float64");
    switch (v->kind) {
    case VAR_INPUT:
        if (!core_check_mode(m, MODES_SETUP | MODES_RUNNING, "set input")) return STATUS_ERROR;
        m->s.u[v->index] = value;
        return STATUS_OK;
    case VAR_STATE:
    case VAR_REAL_PARAM:
        /* start values of states and fixed parameters: only before the run */
        if (!core_check_mode(m, MODES_SETUP, v->name)) return STATUS_ERROR;
        if (v->kind == VAR_STATE) m->s.x[v->index] = value;
        else m->s.rp[v->index] = value;
        return STATUS_OK;
    default:
        core_log(m, STATUS_ERROR, "logStatusError", "Variable %s (vr %u) is calculated and cannot be set.",
                 v->name, vr);
        return STATUS_ERROR;
    }
}

Status core_get_int(ModelInstance *m, unsigned vr, int *value)
{
    const VarInfo *v = find_variable(vr);
    if (!v || v->kind != VAR_INT_PARAM) return unknown_vr(m, vr, "get Integer/Int32");
    *value = m->s.ip[v->index];
    return STATUS_OK;
}

Status core_set_int(ModelInstance *m, unsigned vr, int value)
{
    const VarInfo *v = find_variable(vr);
    if (!v || v->kind != VAR_INT_PARAM) return unknown_vr(m, vr, "set Integer/Int32");
    if (!core_check_mode(m, MODES_SETUP, v->name)) return STATUS_ERROR;
    if (value < v->min || value > v->max) {
        core_log(m, STATUS_ERROR, "logStatusError", "%s = %d is outside [%d, %d].", v->name, value, v->min,
                 v->max);
        return STATUS_ERROR;
    }
    m->s.ip[v->index] = value;
    return STATUS_OK;
}

Status core_check_nx(ModelInstance *m, size_t nx, const char *function)
{
    if (nx == N_STATES) return STATUS_OK;
    core_log(m, STATUS_ERROR, "logStatusError", "%s: expected %d continuous states, got %u.", function,
             N_STATES, (unsigned)nx);
    return STATUS_ERROR;
}

Status core_set_states(ModelInstance *m, const double *x, size_t nx)
{
    int i;
    if (core_check_nx(m, nx, "setContinuousStates") != STATUS_OK) return STATUS_ERROR;
    for (i = 0; i < N_STATES; i++) m->s.x[i] = x[i];
    return STATUS_OK;
}

/* ---- FMU state snapshots: the whole ModelState, nothing else ---- */

Status core_get_snapshot(ModelInstance *m, void **snapshot)
{
    if (!*snapshot) *snapshot = m->alloc(1, sizeof(ModelState));
    if (!*snapshot) {
        core_log(m, STATUS_ERROR, "logStatusError", "getFMUState: out of memory.");
        return STATUS_ERROR;
    }
    memcpy(*snapshot, &m->s, sizeof(ModelState));
    return STATUS_OK;
}

Status core_set_snapshot(ModelInstance *m, const void *snapshot)
{
    if (!snapshot) {
        core_log(m, STATUS_ERROR, "logStatusError", "setFMUState: NULL state.");
        return STATUS_ERROR;
    }
    memcpy(&m->s, snapshot, sizeof(ModelState));
    return STATUS_OK;
}

void core_free_snapshot(ModelInstance *m, void **snapshot)
{
    if (*snapshot) m->dealloc(*snapshot);
    *snapshot = NULL;
}

size_t core_serialized_size(void)
{
    return sizeof(SnapshotHeader) + sizeof(ModelState);
}

Status core_serialize(ModelInstance *m, const void *snapshot, unsigned char *buffer, size_t size)
{
    SnapshotHeader header;
    if (!snapshot || size < core_serialized_size()) {
        core_log(m, STATUS_ERROR, "logStatusError", "serializeFMUState: bad state or buffer too small.");
        return STATUS_ERROR;
    }
    header.magic = SNAPSHOT_MAGIC;
    header.size = (unsigned)sizeof(ModelState);
    memcpy(buffer, &header, sizeof(header));
    memcpy(buffer + sizeof(header), snapshot, sizeof(ModelState));
    return STATUS_OK;
}

Status core_deserialize(ModelInstance *m, const unsigned char *buffer, size_t size, void **snapshot)
{
    SnapshotHeader header;
    if (size != core_serialized_size()) goto bad;
    memcpy(&header, buffer, sizeof(header));
    if (header.magic != SNAPSHOT_MAGIC || header.size != sizeof(ModelState)) goto bad;
    if (!*snapshot) *snapshot = m->alloc(1, sizeof(ModelState));
    if (!*snapshot) {
        core_log(m, STATUS_ERROR, "logStatusError", "deserializeFMUState: out of memory.");
        return STATUS_ERROR;
    }
    memcpy(*snapshot, buffer + sizeof(header), sizeof(ModelState));
    return STATUS_OK;
bad:
    core_log(m, STATUS_ERROR, "logStatusError", "deserializeFMUState: not a state of %s.", MODEL_IDENTIFIER);
    return STATUS_ERROR;
}
