/*
 * The plant half of the component interface (fmu_core.h), shared by every
 * plant model: variable access by value reference, the fixed-step
 * co-simulation integrators and the continuous states of model exchange.
 */
#include <math.h>
#include <string.h>

#include "model.h"

static const VarInfo VARIABLES[] = { MODEL_VARIABLES };
static const size_t N_VARIABLES = sizeof(VARIABLES) / sizeof(VARIABLES[0]);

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

static const VarInfo *find_variable(unsigned vr)
{
    size_t k;
    for (k = 0; k < N_VARIABLES; k++)
        if (VARIABLES[k].vr == vr) return &VARIABLES[k];
    return NULL;
}

/* F(t, x) = f(x) + u + d(t), summed left to right: (f + u) + d. The Python /
 * numba reference implementations must use the same order to agree bitwise.
 * A second-order plant: its own model_rhs with d on the accelerations. */
void core_rhs(const ModelState *s, double t, const double *x, double *dx)
{
    const double d = s->rp[RP_d_amp] * cos(s->rp[RP_d_freq] * t);
#if MODEL_SECOND_ORDER
    model_rhs(s, x, d, dx);
#else
    double f[N_STATES];
    int i;
    model_drift(s, x, f);
    for (i = 0; i < N_STATES; i++) dx[i] = f[i] + s->u[i] + d;
#endif
}

int core_next_time_event(const ModelInstance *m, double *next)
{
#ifdef RP_event_period
    const double period = m->s.rp[RP_event_period];
    if (period > 0.0) {
        /* The event at the current time is the one being handled: the next multiple after it. */
        *next = (floor(m->s.time / period + 1e-9) + 1.0) * period;
        return 1;
    }
#endif
    (void)m;
    *next = 0.0;
    return 0;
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

static Status get_real(ModelInstance *m, unsigned vr, double *value)
{
    const VarInfo *v = find_variable(vr);
    double buf[N_STATES];
    if (!v || v->kind == VAR_INT_PARAM) return core_unknown_vr(m, vr, "get Real/Float64");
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
    default: return core_unknown_vr(m, vr, "get Real/Float64");
    }
    return STATUS_OK;
}

static Status set_real(ModelInstance *m, unsigned vr, double value)
{
    const VarInfo *v = find_variable(vr);
    if (!v || v->kind == VAR_INT_PARAM) return core_unknown_vr(m, vr, "set Real/Float64");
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

/* Every plant variable is a scalar. */
size_t core_real_count(ModelInstance *m, unsigned vr)
{
    const VarInfo *v = find_variable(vr);
    (void)m;
    return v && v->kind != VAR_INT_PARAM ? 1 : 0;
}

Status core_get_reals(ModelInstance *m, unsigned vr, double *values, size_t *count)
{ *count = 1; return get_real(m, vr, values); }

Status core_set_reals(ModelInstance *m, unsigned vr, const double *values, size_t *count)
{ *count = 1; return set_real(m, vr, *values); }

Status core_get_int(ModelInstance *m, unsigned vr, int *value)
{
    const VarInfo *v = find_variable(vr);
    if (!v || v->kind != VAR_INT_PARAM) return core_unknown_vr(m, vr, "get Integer/Int32");
    *value = m->s.ip[v->index];
    return STATUS_OK;
}

Status core_set_int(ModelInstance *m, unsigned vr, int value)
{
    const VarInfo *v = find_variable(vr);
    if (!v || v->kind != VAR_INT_PARAM) return core_unknown_vr(m, vr, "set Integer/Int32");
    if (!core_check_mode(m, MODES_SETUP, v->name)) return STATUS_ERROR;
    if (value < v->min || value > v->max) {
        core_log(m, STATUS_ERROR, "logStatusError", "%s = %d is outside [%d, %d].", v->name, value, v->min,
                 v->max);
        return STATUS_ERROR;
    }
    m->s.ip[v->index] = value;
    return STATUS_OK;
}

Status core_set_states(ModelInstance *m, const double *x, size_t nx)
{
    int i;
    if (core_check_nx(m, nx, "setContinuousStates") != STATUS_OK) return STATUS_ERROR;
    for (i = 0; i < N_STATES; i++) m->s.x[i] = x[i];
    return STATUS_OK;
}


Status core_validate(ModelInstance *m) { return model_validate(m); }

/* ---- continuous states (model exchange) ---- */

size_t core_n_states(void) { return N_STATES; }

Status core_get_states(ModelInstance *m, double *x, size_t nx)
{
    int i;
    if (core_check_nx(m, nx, "getContinuousStates") != STATUS_OK) return STATUS_ERROR;
    for (i = 0; i < N_STATES; i++) x[i] = m->s.x[i];
    return STATUS_OK;
}

Status core_get_nominals(ModelInstance *m, double *nominals, size_t nx)
{
    int i;
    if (core_check_nx(m, nx, "getNominalsOfContinuousStates") != STATUS_OK) return STATUS_ERROR;
    for (i = 0; i < N_STATES; i++) nominals[i] = 1.0;
    return STATUS_OK;
}

Status core_get_derivatives(ModelInstance *m, double *dx, size_t nx)
{
    if (core_check_nx(m, nx, "getDerivatives") != STATUS_OK) return STATUS_ERROR;
    core_rhs(&m->s, m->s.time, m->s.x, dx);
    return STATUS_OK;
}
