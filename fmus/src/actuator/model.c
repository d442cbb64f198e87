/*
 * actuator: an algebraic gain tau_i = K u_i, i = 1..4 (co-simulation only).
 *
 * The output of this FMU is the plant's input: placed ahead of the
 * four-state FMU in an SSP system it splits the project's plant in two
 * (tests/test_ssp_system.py). It reuses the shared plant core: the outputs
 * are read through model_drift, which sees the held inputs s->u; the core's
 * internal states are not exposed in modelDescription.xml (the FMU has no
 * states), so doStep's integration of them changes nothing observable.
 * tau = K*u is one IEEE product, so it rounds exactly as input_scale = K.
 */
#include "../common/model.h"

void model_drift(const ModelState *s, const double *x, double *f)
{
    int i;
    (void)x;
    for (i = 0; i < N_STATES; i++) f[i] = s->rp[RP_K] * s->u[i];
}

Status model_validate(ModelInstance *m)
{
    (void)m;
    return STATUS_OK;
}

Status model_before_step(ModelInstance *m, double t, double h)
{
    (void)m; (void)t; (void)h;
    return STATUS_OK;
}
