/*
 * Generic FMI 2.0 wrapper (co-simulation and model exchange) over the
 * component interface in fmu_core.h (a plant model or the exported controller). Every function of fmi2Functions.h is exported, since
 * importers such as fmpy bind the full API when they load the library.
 */
#include <string.h>

#include "fmi2Functions.h"
#include "fmu_core.h"

typedef struct {
    ModelInstance m;                /* first member: a ModelInstance* is an Fmi2Instance* */
    fmi2CallbackFunctions cb;       /* copied: the master need not keep its struct alive */
} Fmi2Instance;

#define M ((ModelInstance *)c)
#define CHECK(modes, fn) \
    do { if (core_in_mode(M, (modes), fn) != STATUS_OK) return fmi2Error; } while (0)

static void sink(ModelInstance *m, Status status, const char *category, const char *message)
{
    Fmi2Instance *inst = (Fmi2Instance *)m;
    if (inst->cb.logger)   /* message is pre-formatted, no varargs follow */
        inst->cb.logger(inst->cb.componentEnvironment, m->name, (fmi2Status)status, category, message);
}

/* ---- common functions ---- */

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[])
{
    (void)nCategories; (void)categories;   /* categories are informative only */
    return (fmi2Status)core_set_logging(M, loggingOn);
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation, const fmi2CallbackFunctions *functions,
                              fmi2Boolean visible, fmi2Boolean loggingOn)
{
    Fmi2Instance *inst;
    const char *problem;
    (void)fmuResourceLocation; (void)visible;
    if (!functions || !functions->allocateMemory || !functions->freeMemory) return NULL;
    problem = core_instantiation_problem(fmuGUID, fmuType == fmi2CoSimulation,
                                         "GUID does not match modelDescription.xml");
    if (problem) {
        if (functions->logger)
            functions->logger(functions->componentEnvironment, instanceName ? instanceName : "", fmi2Error,
                              "logStatusError", problem);
        return NULL;
    }
    inst = (Fmi2Instance *)core_instantiate(sizeof(Fmi2Instance), instanceName, fmuType == fmi2CoSimulation,
                                            loggingOn, functions->allocateMemory, functions->freeMemory, sink);
    if (!inst) return NULL;
    inst->cb = *functions;
    return inst;
}

void fmi2FreeInstance(fmi2Component c) { core_free(M); }

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime)
{
    (void)toleranceDefined; (void)tolerance; (void)stopTimeDefined; (void)stopTime;
    return (fmi2Status)core_set_time(M, MODE_INSTANTIATED, startTime, "fmi2SetupExperiment");
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c)
{
    return (fmi2Status)core_enter_mode(M, MODE_INSTANTIATED, MODE_INITIALIZATION, "fmi2EnterInitializationMode");
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c)
{
    if (!c) return fmi2Error;
    return (fmi2Status)core_exit_initialization(M);
}

fmi2Status fmi2Terminate(fmi2Component c) { return (fmi2Status)core_terminate(M, "fmi2Terminate"); }

fmi2Status fmi2Reset(fmi2Component c) { return (fmi2Status)core_reset_instance(M); }

/* ---- getting and setting variables (Integer and Boolean are both int in FMI 2.0) ---- */

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[])
{ return (fmi2Status)core_get_real_values(M, vr, nvr, value); }
fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Real value[])
{ return (fmi2Status)core_set_real_values(M, vr, nvr, value); }
fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Integer value[])
{ return (fmi2Status)core_get_int_values(M, vr, nvr, value, core_get_int); }
fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Integer value[])
{ return (fmi2Status)core_set_int_values(M, vr, nvr, value, core_set_int); }
fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Boolean value[])
{ return (fmi2Status)core_get_int_values(M, vr, nvr, value, core_get_bool); }
fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Boolean value[])
{ return (fmi2Status)core_set_int_values(M, vr, nvr, value, core_set_bool); }

/* No component has String variables. */
fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2String value[])
{ (void)vr; (void)value; return (fmi2Status)core_no_such_type(M, nvr, "fmi2GetString"); }
fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2String value[])
{ (void)vr; (void)value; return (fmi2Status)core_no_such_type(M, nvr, "fmi2SetString"); }

/* ---- FMU state ---- */

FMU_STATE_FUNCTIONS(fmi2Status, fmi2Component, fmi2FMUstate, fmi2Byte, fmi2OK, fmi2Error, fmi2GetFMUstate,
                    fmi2SetFMUstate, fmi2FreeFMUstate, fmi2SerializedFMUstateSize, fmi2SerializeFMUstate,
                    fmi2DeSerializeFMUstate)

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown_ref[],
                                        size_t nUnknown, const fmi2ValueReference vKnown_ref[],
                                        size_t nKnown, const fmi2Real dvKnown[], fmi2Real dvUnknown[])
{
    (void)vUnknown_ref; (void)nUnknown; (void)vKnown_ref; (void)nKnown; (void)dvKnown; (void)dvUnknown;
    return (fmi2Status)core_unsupported(M, "fmi2GetDirectionalDerivative");
}

/* ---- model exchange ---- */

fmi2Status fmi2NewDiscreteStates(fmi2Component c, fmi2EventInfo *eventInfo)
{
    CHECK(MODE_EVENT, "fmi2NewDiscreteStates");
    memset(eventInfo, 0, sizeof(*eventInfo));   /* no discrete states; time events with event_period */
    eventInfo->nextEventTimeDefined = core_next_time_event(M, &eventInfo->nextEventTime) ? fmi2True : fmi2False;
    return fmi2OK;
}

FMU_CONTINUOUS_FUNCTIONS(fmi2, fmi2Component, fmi2Real, fmi2GetDerivatives)

fmi2Status fmi2GetEventIndicators(fmi2Component c, fmi2Real eventIndicators[], size_t ni)
{
    (void)eventIndicators;
    return ni == 0 ? fmi2OK : (fmi2Status)core_unsupported(M, "fmi2GetEventIndicators with ni > 0");
}

/* ---- co-simulation ---- */

fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                       const fmi2Integer order[], const fmi2Real value[])
{
    (void)vr; (void)nvr; (void)order; (void)value;
    return (fmi2Status)core_unsupported(M, "fmi2SetRealInputDerivatives");
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                        const fmi2Integer order[], fmi2Real value[])
{
    (void)vr; (void)nvr; (void)order; (void)value;
    return (fmi2Status)core_unsupported(M, "fmi2GetRealOutputDerivatives");
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint, fmi2Real communicationStepSize,
                      fmi2Boolean noSetFMUStatePriorToCurrentCommunicationPoint)
{
    (void)noSetFMUStatePriorToCurrentCommunicationPoint;
    if (!c) return fmi2Error;
    return (fmi2Status)core_do_step(M, currentCommunicationPoint, communicationStepSize);
}

fmi2Status fmi2CancelStep(fmi2Component c) { return (fmi2Status)core_unsupported(M, "fmi2CancelStep"); }

/* FMI 2.0 (4.2.3): status kinds an FMU does not provide answer fmi2Discard. */
static fmi2Status no_status(fmi2Component c, const char *function)
{
    if (!c) return fmi2Error;
    core_log(M, STATUS_DISCARD, "logStatusDiscard", "%s: status kind not provided.", function);
    return fmi2Discard;
}

#define NO_STATUS(Fn, T)                                                                               \
    fmi2Status Fn(fmi2Component c, const fmi2StatusKind s, T *value)                                   \
    {                                                                                                  \
        (void)s; (void)value;                                                                          \
        return no_status(c, #Fn);                                                                      \
    }

NO_STATUS(fmi2GetStatus, fmi2Status)   /* only meaningful after fmi2Pending, never returned */
NO_STATUS(fmi2GetIntegerStatus, fmi2Integer)
NO_STATUS(fmi2GetStringStatus, fmi2String)

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value)
{
    if (!c || s != fmi2LastSuccessfulTime) return no_status(c, "fmi2GetRealStatus");
    *value = M->s.last_successful_time;
    return fmi2OK;
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value)
{
    if (!c || s != fmi2Terminated) return no_status(c, "fmi2GetBooleanStatus");
    *value = M->s.terminated ? fmi2True : fmi2False;
    return fmi2OK;
}
