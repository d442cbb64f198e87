/*
 * The model-exchange half of fmu_core.h for a generated co-simulation-only
 * FMU (the exported controller, a loop's reference): no continuous states,
 * no time events.  The component's header is model_config.h's COMPONENT_HEADER.
 */
#include <stddef.h>

#include "../common/model_config.h"
#include COMPONENT_HEADER

size_t core_n_states(void) { return 0; }

int core_next_time_event(const ModelInstance *m, double *next)
{
    (void)m;
    *next = 0.0;
    return 0;
}

Status core_get_states(ModelInstance *m, double *x, size_t nx)
{
    (void)x;
    return core_check_nx(m, nx, "getContinuousStates");
}

Status core_set_states(ModelInstance *m, const double *x, size_t nx)
{
    (void)x;
    return core_check_nx(m, nx, "setContinuousStates");
}

Status core_get_nominals(ModelInstance *m, double *nominals, size_t nx)
{
    (void)nominals;
    return core_check_nx(m, nx, "getNominalsOfContinuousStates");
}

Status core_get_derivatives(ModelInstance *m, double *dx, size_t nx)
{
    (void)dx;
    return core_check_nx(m, nx, "getDerivatives");
}
