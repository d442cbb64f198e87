/*
 * faulty: the paper plant (same dynamics and variable names as four_state,
 * so the paper controller can drive it) with a fault injected into doStep,
 * for testing how a co-simulation master copes. Co-simulation only: the
 * faults are defined on doStep.
 *
 * fault_mode, from the first doStep whose start time t >= fault_time:
 *   0  none
 *   1  doStep returns Discard without integrating; fmi2GetBooleanStatus
 *      (fmi2Terminated) is then true and fmi2GetRealStatus
 *      (fmi2LastSuccessfulTime) returns t
 *   2  doStep returns Error (instance goes to the error state)
 *   3  doStep returns Fatal
 *   4  the state x (hence outputs x and f) becomes NaN; doStep returns OK
 *   5  the process dies: abort(), i.e. SIGABRT. abort() rather than
 *      raise(SIGSEGV) because it terminates even if a signal handler
 *      (e.g. Python's faulthandler) returns.
 */
#include <math.h>
#include <stdlib.h>

#include "../common/model.h"
#include "../four_state/paper_drift.h"

Status model_before_step(ModelInstance *m, double t, double h)
{
    const int mode = m->s.ip[IP_fault_mode];
    const double fault_time = m->s.rp[RP_fault_time];
    int i;
    (void)h;
    if (mode == 0 || t < fault_time) return STATUS_OK;
    switch (mode) {
    case 1:
        core_log(m, STATUS_DISCARD, "logStatusDiscard",
                 "fault_mode 1: discarding doStep at t = %.17g (fault_time = %g); the FMU cannot proceed.", t,
                 fault_time);
        return STATUS_DISCARD;
    case 2:
        core_log(m, STATUS_ERROR, "logStatusError", "fault_mode 2: injected error in doStep at t = %.17g.", t);
        return STATUS_ERROR;
    case 3:
        core_log(m, STATUS_FATAL, "logStatusFatal", "fault_mode 3: injected fatal error in doStep at t = %.17g.",
                 t);
        return STATUS_FATAL;
    case 4:
        if (!isnan(m->s.x[0]))   /* report the transition once, not every step */
            core_log(m, STATUS_OK, "logEvents", "fault_mode 4: state set to NaN at t = %.17g.", t);
        for (i = 0; i < N_STATES; i++) m->s.x[i] = NAN;
        return STATUS_OK;
    default:
        core_log(m, STATUS_FATAL, "logStatusFatal", "fault_mode 5: aborting the process at t = %.17g.", t);
        abort();
    }
}
