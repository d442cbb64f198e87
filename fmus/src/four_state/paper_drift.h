/*
 * The paper plant's drift (SPEC section 2) and its (empty) validation, the
 * model hooks shared by four_state/model.c and faulty/model.c so the faulty
 * plant is the same plant, only broken. It defines the hooks rather than
 * declaring them: include it in exactly one .c file of an FMU.
 *
 *   f1 = 4 tanh(x1 + sin(pi x2))
 *   f2 = 5 exp(-(x2^2 + x3^2)) - 2
 *   f3 = 3 sin(pi (x1 + x4)) + 2 cos(pi (x3 + x2))
 *   f4 = 4 / (1 + exp(-(x1 - x2))) + sin(2 x4) - 2
 *
 * Spelled operation for operation like the numba plant (plants/four_state.py)
 * so both agree to the last bit: squares as x*x, pi as the double nearest it.
 */
#ifndef LBKAN_PAPER_DRIFT_H
#define LBKAN_PAPER_DRIFT_H

#include <math.h>

#include "../common/model.h"

void model_drift(const ModelState *s, const double *x, double *f)
{
    const double pi = 3.141592653589793;
    (void)s;
    f[0] = 4.0 * tanh(x[0] + sin(pi * x[1]));
    f[1] = 5.0 * exp(-(x[1] * x[1] + x[2] * x[2])) - 2.0;
    f[2] = 3.0 * sin(pi * (x[0] + x[3])) + 2.0 * cos(pi * (x[2] + x[1]));
    f[3] = 4.0 / (1.0 + exp(-(x[0] - x[1]))) + sin(2.0 * x[3]) - 2.0;
}

Status model_validate(ModelInstance *m)
{
#ifdef RP_event_period
    if (!(m->s.rp[RP_event_period] >= 0.0)) {
        core_log(m, STATUS_ERROR, "logStatusError", "event_period must be >= 0 (0: no time events), got %g",
                 m->s.rp[RP_event_period]);
        return STATUS_ERROR;
    }
#endif
    (void)m;
    return STATUS_OK;
}

#endif
