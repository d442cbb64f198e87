/*
 * The reference component: xd(t), xd_dot(t) of one [reference] at the
 * FMU's current time (the communication point after the last doStep, the
 * start time before the first), a C port of cosim/loop/reference.py
 * (sinusoid_into) and cosim/loop/signals.py (the test signals) with the
 * same operations in the same order, so its outputs are the master's
 * reference values (up to the libm's sin/cos for the sinusoid, multisine).
 * No inputs, no parameters, no continuous states: co-simulation only.
 */
#include <math.h>
#include <string.h>

#include "reference.h"

static const double A[N_OUT] = { REF_A }, B[N_OUT] = { REF_B }, C[N_OUT] = { REF_C };
static const double TT[] = { REF_TT }, VV[] = { REF_VV }, WW[] = { REF_WW };

#define AT(T, r, c) T[(r) * T##_COLS + (c)]
#define TT_COLS REF_TT_COLS
#define VV_COLS REF_VV_COLS
#define WW_COLS REF_WW_COLS

/* The reference at t into xd, xd_dot (N_OUT each). */
static void reference_at(double t, double *xd, double *xd_dot)
{
    int i, j;
#if REF_KIND == REF_SINUSOID
    for (i = 0; i < N_OUT; i++) {
        const double arg = B[i] * t + C[i];
        xd[i] = A[i] * sin(arg) + REF_OFFSET;
        xd_dot[i] = A[i] * B[i] * cos(arg);
    }
    (void)j;
#elif REF_KIND == REF_STEP
    for (i = 0; i < N_OUT; i++) {
        double level = REF_OFFSET;
        for (j = 0; j < REF_TT_COLS; j++) {
            if (!(AT(TT, i, j) <= t)) break;
            level = REF_OFFSET + AT(VV, i, j);
        }
        xd[i] = level;
        xd_dot[i] = 0.0;
    }
#elif REF_KIND == REF_RAMP
    const int on = t >= REF_START;
    for (i = 0; i < N_OUT; i++) {
        xd[i] = on ? REF_OFFSET + A[i] * (t - REF_START) : REF_OFFSET;
        xd_dot[i] = on ? A[i] : 0.0;
    }
    (void)j;
#elif REF_KIND == REF_SQUARE
    double sign = 0.0;
    if (t >= REF_START) {
        const double s = t - REF_START;
        const double ph = s - REF_PERIOD * floor(s / REF_PERIOD);
        sign = ph < REF_DUTY * REF_PERIOD ? 1.0 : -1.0;
    }
    for (i = 0; i < N_OUT; i++) {
        xd[i] = REF_OFFSET + sign * A[i];
        xd_dot[i] = 0.0;
    }
    (void)j;
#elif REF_KIND == REF_MULTISINE
    double s = 0.0, sd = 0.0;
    for (j = 0; j < REF_TT_COLS; j++) {
        const double arg = AT(TT, 0, j) * t + AT(WW, 0, j);
        s += AT(VV, 0, j) * sin(arg);
        sd += AT(VV, 0, j) * AT(TT, 0, j) * cos(arg);
    }
    for (i = 0; i < N_OUT; i++) {
        xd[i] = REF_OFFSET + s;
        xd_dot[i] = sd;
    }
#else   /* REF_FILE: linear interpolation, held beyond the ends */
    const int m = REF_TT_COLS;
    if (m < 2 || t < TT[0] || t >= TT[m - 1]) {
        const int last = (m < 2 || t < TT[0]) ? 0 : m - 1;
        for (i = 0; i < N_OUT; i++) {
            xd[i] = REF_OFFSET + AT(VV, i, last);
            xd_dot[i] = 0.0;
        }
        return;
    }
    j = 0;                              /* searchsorted(ts, t, side="right") - 1 */
    while (j + 1 < m && TT[j + 1] <= t) j++;
    const double dt = TT[j + 1] - TT[j];
    const double w = (t - TT[j]) / dt;
    for (i = 0; i < N_OUT; i++) {
        const double dv = AT(VV, i, j + 1) - AT(VV, i, j);
        xd[i] = REF_OFFSET + (AT(VV, i, j) + dv * w);
        xd_dot[i] = REF_WW_COLS > 0 ? AT(WW, i, j) + (AT(WW, i, j + 1) - AT(WW, i, j)) * w : dv / dt;
    }
#endif
}

void core_reset(ModelInstance *m)
{
    memset(&m->s, 0, sizeof(m->s));
    m->s.mode = MODE_INSTANTIATED;
}

Status core_validate(ModelInstance *m)
{
    (void)m;
    return STATUS_OK;
}

Status core_do_step(ModelInstance *m, double t, double h)
{
    if (!core_check_mode(m, MODE_STEP, "doStep")) return STATUS_ERROR;
    m->s.time = t + h;
    m->s.last_successful_time = m->s.time;
    return STATUS_OK;
}

size_t core_real_count(ModelInstance *m, unsigned vr)
{
    (void)m;
    return (vr > VR_XD && vr <= VR_XD + N_OUT) || (vr > VR_XD_DOT && vr <= VR_XD_DOT + N_OUT);
}

static Status get_real(ModelInstance *m, unsigned vr, double *value)
{
    double xd[N_OUT], xd_dot[N_OUT];
    if (!core_real_count(m, vr)) return core_unknown_vr(m, vr, "get Real");
    reference_at(m->s.time, xd, xd_dot);
    *value = vr > VR_XD_DOT ? xd_dot[vr - VR_XD_DOT - 1] : xd[vr - VR_XD - 1];
    return STATUS_OK;
}

Status core_get_reals(ModelInstance *m, unsigned vr, double *values, size_t *count)
{ *count = 1; return get_real(m, vr, values); }

static Status set_real(ModelInstance *m, unsigned vr, double value)
{
    (void)value;
    if (!core_real_count(m, vr)) return core_unknown_vr(m, vr, "set Real");
    core_log(m, STATUS_ERROR, "logStatusError", "Variable vr %u is an output of the reference and cannot be set.",
             vr);
    return STATUS_ERROR;
}

Status core_set_reals(ModelInstance *m, unsigned vr, const double *values, size_t *count)
{ *count = 1; return set_real(m, vr, *values); }

/* no continuous states: cs_stubs.c */
