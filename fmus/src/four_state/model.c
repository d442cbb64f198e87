/*
 * four_state: the paper plant as an FMU (FMI 2.0 and 3.0, CS + ME).
 *
 *   xdot = f(x) + u + d(t),  d_i(t) = d_amp cos(d_freq t),  n = 4
 *
 * with f from paper_drift.h (which defines the model_drift and model_validate
 * hooks). Variables and value references: fmus/README.md.
 */
#include "../common/model.h"
#include "paper_drift.h"

Status model_before_step(ModelInstance *m, double t, double h)
{
    (void)m; (void)t; (void)h;
    return STATUS_OK;
}
