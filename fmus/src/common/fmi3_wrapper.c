/*
 * Generic FMI 3.0 wrapper (co-simulation and model exchange) over the
 * component interface in fmu_core.h (a plant model or the exported
 * controller). Functions for variable types, clocks and features the
 * components do not have are in fmi3_stubs.c; both files together export the
 * complete fmi3Functions.h API, which importers such as fmpy bind at load.
 */
#include <stdlib.h>
#include <string.h>

#include "fmi3Functions.h"
#include "fmu_core.h"

typedef struct {
    ModelInstance m;                /* first member: a ModelInstance* is an Fmi3Instance* */
    fmi3InstanceEnvironment env;
    fmi3LogMessageCallback log;
} Fmi3Instance;

#define M ((ModelInstance *)instance)
#define CHECK(modes, fn) \
    do { if (!instance) return fmi3Error; if (!core_check_mode(M, (modes), fn)) return fmi3Error; } while (0)

fmi3Status fmi3_unsupported(fmi3Instance instance, const char *function);   /* fmi3_stubs.c */

static void sink(ModelInstance *m, Status status, const char *category, const char *message)
{
    Fmi3Instance *inst = (Fmi3Instance *)m;
    if (inst->log) inst->log(inst->env, (fmi3Status)status, category, message);
}

static void *zalloc(size_t nobj, size_t size) { return calloc(nobj, size); }

static fmi3Instance instantiate(fmi3String instanceName, fmi3String token, int is_cosim, fmi3Boolean loggingOn,
                                fmi3InstanceEnvironment env, fmi3LogMessageCallback log)
{
    Fmi3Instance *inst;
    const char *problem = NULL;
    if (!token || strcmp(token, INSTANTIATION_TOKEN) != 0)
        problem = "instantiationToken does not match modelDescription.xml";
    else if (is_cosim && !MODEL_HAS_CS)
        problem = "this FMU does not support co-simulation";
    else if (!is_cosim && !MODEL_HAS_ME)
        problem = "this FMU does not support model exchange";
    if (problem) {
        if (log) log(env, fmi3Error, "logStatusError", problem);
        return NULL;
    }
    inst = (Fmi3Instance *)core_instantiate(sizeof(Fmi3Instance), instanceName, is_cosim, loggingOn, zalloc,
                                            free, sink);
    if (!inst) return NULL;
    inst->env = env;
    inst->log = log;
    return inst;
}

/* ---- common functions ---- */

const char *fmi3GetVersion(void) { return fmi3Version; }

fmi3Status fmi3SetDebugLogging(fmi3Instance instance, fmi3Boolean loggingOn, size_t nCategories,
                               const fmi3String categories[])
{
    (void)nCategories; (void)categories;   /* categories are informative only */
    if (!instance) return fmi3Error;
    M->logging_on = loggingOn;
    return fmi3OK;
}

fmi3Instance fmi3InstantiateModelExchange(fmi3String instanceName, fmi3String instantiationToken,
                                          fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                          fmi3InstanceEnvironment instanceEnvironment,
                                          fmi3LogMessageCallback logMessage)
{
    (void)resourcePath; (void)visible;
    return instantiate(instanceName, instantiationToken, 0, loggingOn, instanceEnvironment, logMessage);
}

fmi3Instance fmi3InstantiateCoSimulation(fmi3String instanceName, fmi3String instantiationToken,
                                         fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                         fmi3Boolean eventModeUsed, fmi3Boolean earlyReturnAllowed,
                                         const fmi3ValueReference requiredIntermediateVariables[],
                                         size_t nRequiredIntermediateVariables,
                                         fmi3InstanceEnvironment instanceEnvironment,
                                         fmi3LogMessageCallback logMessage,
                                         fmi3IntermediateUpdateCallback intermediateUpdate)
{
    /* No event mode, no early return, no intermediate updates: a plain fixed-step slave. */
    (void)resourcePath; (void)visible; (void)eventModeUsed; (void)earlyReturnAllowed;
    (void)requiredIntermediateVariables; (void)nRequiredIntermediateVariables; (void)intermediateUpdate;
    return instantiate(instanceName, instantiationToken, 1, loggingOn, instanceEnvironment, logMessage);
}

void fmi3FreeInstance(fmi3Instance instance) { core_free(M); }

fmi3Status fmi3EnterInitializationMode(fmi3Instance instance, fmi3Boolean toleranceDefined, fmi3Float64 tolerance,
                                       fmi3Float64 startTime, fmi3Boolean stopTimeDefined, fmi3Float64 stopTime)
{
    (void)toleranceDefined; (void)tolerance; (void)stopTimeDefined; (void)stopTime;
    CHECK(MODE_INSTANTIATED, "fmi3EnterInitializationMode");
    M->s.time = startTime;
    M->s.mode = MODE_INITIALIZATION;
    return fmi3OK;
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance instance)
{
    if (!instance) return fmi3Error;
    return (fmi3Status)core_exit_initialization(M);
}

fmi3Status fmi3EnterEventMode(fmi3Instance instance)
{
    CHECK(MODE_EVENT | MODE_CONTINUOUS_TIME, "fmi3EnterEventMode");
    M->s.mode = MODE_EVENT;
    return fmi3OK;
}

fmi3Status fmi3Terminate(fmi3Instance instance)
{
    /* Lenient: also from the error state, so a master's cleanup path cannot fail. */
    CHECK(MODES_RUNNING | MODE_ERROR, "fmi3Terminate");
    M->s.mode = MODE_TERMINATED;
    return fmi3OK;
}

fmi3Status fmi3Reset(fmi3Instance instance)
{
    if (!instance) return fmi3Error;
    core_reset(M);
    return fmi3OK;
}

/* ---- Float64, Int32 and Boolean: the only variable types the components use ---- */

static fmi3Status check_scalars(fmi3Instance instance, size_t nvr, size_t nValues, const char *function)
{
    if (!instance) return fmi3Error;
    if (nvr == nValues) return fmi3OK;
    core_log(M, STATUS_ERROR, "logStatusError", "%s: all variables are scalars, nValues must equal %u.",
             function, (unsigned)nvr);
    return fmi3Error;
}

/* Float64 variables may be arrays: values[] holds them back to back, and
 * nValues must be their total size. */
static fmi3Status float64_layout(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, size_t nValues,
                                 const char *function)
{
    size_t k, total = 0, count;
    if (!instance) return fmi3Error;
    for (k = 0; k < nvr; k++) {
        count = core_real_count(M, vr[k]);
        if (count == 0) return (fmi3Status)core_unknown_vr(M, vr[k], function);
        total += count;
    }
    if (total == nValues) return fmi3OK;
    core_log(M, STATUS_ERROR, "logStatusError", "%s: the variables hold %u values, nValues is %u.", function,
             (unsigned)total, (unsigned)nValues);
    return fmi3Error;
}

/* fmi3GetFloat64 and fmi3SetFloat64: one loop over the variables, each taking its size in values[]. */
#define FLOAT64_ACCESS(Fn, Values, access)                                                             \
    fmi3Status Fn(fmi3Instance instance, const fmi3ValueReference valueReferences[],                   \
                  size_t nValueReferences, Values values[], size_t nValues)                            \
    {                                                                                                  \
        size_t k, at = 0;                                                                              \
        if (float64_layout(instance, valueReferences, nValueReferences, nValues, #Fn) != fmi3OK)      \
            return fmi3Error;                                                                          \
        for (k = 0; k < nValueReferences; k++) {                                                       \
            if (access(M, valueReferences[k], &values[at]) != STATUS_OK) return fmi3Error;             \
            at += core_real_count(M, valueReferences[k]);                                              \
        }                                                                                              \
        return fmi3OK;                                                                                 \
    }

FLOAT64_ACCESS(fmi3GetFloat64, fmi3Float64, core_get_reals)
FLOAT64_ACCESS(fmi3SetFloat64, const fmi3Float64, core_set_reals)

/* Int32 and Boolean through the component's int access; one macro so the
 * two types share the loops (the component normalises Booleans). */
#define INT_ACCESS(Name, T, get, set)                                                                   \
    fmi3Status fmi3Get##Name(fmi3Instance instance, const fmi3ValueReference valueReferences[],          \
                             size_t nValueReferences, T values[], size_t nValues)                        \
    {                                                                                                    \
        size_t k;                                                                                        \
        int v;                                                                                           \
        if (check_scalars(instance, nValueReferences, nValues, "fmi3Get" #Name) != fmi3OK)               \
            return fmi3Error;                                                                            \
        for (k = 0; k < nValueReferences; k++) {                                                         \
            if (get(M, valueReferences[k], &v) != STATUS_OK) return fmi3Error;                           \
            values[k] = (T)v;                                                                            \
        }                                                                                                \
        return fmi3OK;                                                                                   \
    }                                                                                                    \
    fmi3Status fmi3Set##Name(fmi3Instance instance, const fmi3ValueReference valueReferences[],          \
                             size_t nValueReferences, const T values[], size_t nValues)                  \
    {                                                                                                    \
        size_t k;                                                                                        \
        if (check_scalars(instance, nValueReferences, nValues, "fmi3Set" #Name) != fmi3OK)               \
            return fmi3Error;                                                                            \
        for (k = 0; k < nValueReferences; k++)                                                           \
            if (set(M, valueReferences[k], (int)values[k]) != STATUS_OK) return fmi3Error;              \
        return fmi3OK;                                                                                   \
    }

INT_ACCESS(Int32, fmi3Int32, core_get_int, core_set_int)
INT_ACCESS(Boolean, fmi3Boolean, core_get_bool, core_set_bool)

/* ---- FMU state ---- */

FMU_STATE_FUNCTIONS(fmi3Status, fmi3Instance, fmi3FMUState, fmi3Byte, fmi3OK, fmi3Error, fmi3GetFMUState,
                    fmi3SetFMUState, fmi3FreeFMUState, fmi3SerializedFMUStateSize, fmi3SerializeFMUState,
                    fmi3DeserializeFMUState)

/* ---- event mode (model exchange; there are no events) ---- */

fmi3Status fmi3EvaluateDiscreteStates(fmi3Instance instance)
{
    CHECK(MODE_EVENT | MODE_CONTINUOUS_TIME, "fmi3EvaluateDiscreteStates");
    return fmi3OK;
}

fmi3Status fmi3UpdateDiscreteStates(fmi3Instance instance, fmi3Boolean *discreteStatesNeedUpdate,
                                    fmi3Boolean *terminateSimulation,
                                    fmi3Boolean *nominalsOfContinuousStatesChanged,
                                    fmi3Boolean *valuesOfContinuousStatesChanged, fmi3Boolean *nextEventTimeDefined,
                                    fmi3Float64 *nextEventTime)
{
    CHECK(MODE_EVENT, "fmi3UpdateDiscreteStates");
    *discreteStatesNeedUpdate = fmi3False;
    *terminateSimulation = fmi3False;
    *nominalsOfContinuousStatesChanged = fmi3False;
    *valuesOfContinuousStatesChanged = fmi3False;
    *nextEventTimeDefined = core_next_time_event(M, nextEventTime) ? fmi3True : fmi3False;
    return fmi3OK;
}

/* ---- model exchange ---- */

fmi3Status fmi3EnterContinuousTimeMode(fmi3Instance instance)
{
    CHECK(MODE_EVENT, "fmi3EnterContinuousTimeMode");
    M->s.mode = MODE_CONTINUOUS_TIME;
    return fmi3OK;
}

fmi3Status fmi3CompletedIntegratorStep(fmi3Instance instance, fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi3Boolean *enterEventMode, fmi3Boolean *terminateSimulation)
{
    (void)noSetFMUStatePriorToCurrentPoint;
    CHECK(MODE_CONTINUOUS_TIME, "fmi3CompletedIntegratorStep");
    *enterEventMode = fmi3False;
    *terminateSimulation = fmi3False;
    return fmi3OK;
}

fmi3Status fmi3SetTime(fmi3Instance instance, fmi3Float64 time)
{
    CHECK(MODE_EVENT | MODE_CONTINUOUS_TIME, "fmi3SetTime");
    M->s.time = time;
    return fmi3OK;
}

fmi3Status fmi3SetContinuousStates(fmi3Instance instance, const fmi3Float64 continuousStates[],
                                   size_t nContinuousStates)
{
    CHECK(MODE_EVENT | MODE_CONTINUOUS_TIME, "fmi3SetContinuousStates");
    return (fmi3Status)core_set_states(M, continuousStates, nContinuousStates);
}

fmi3Status fmi3GetContinuousStateDerivatives(fmi3Instance instance, fmi3Float64 derivatives[],
                                             size_t nContinuousStates)
{
    if (!instance) return fmi3Error;
    return (fmi3Status)core_get_derivatives(M, derivatives, nContinuousStates);
}

fmi3Status fmi3GetEventIndicators(fmi3Instance instance, fmi3Float64 eventIndicators[], size_t nEventIndicators)
{
    (void)eventIndicators;
    return nEventIndicators == 0 ? fmi3OK : fmi3_unsupported(instance, "fmi3GetEventIndicators (none)");
}

fmi3Status fmi3GetContinuousStates(fmi3Instance instance, fmi3Float64 continuousStates[],
                                   size_t nContinuousStates)
{
    if (!instance) return fmi3Error;
    return (fmi3Status)core_get_states(M, continuousStates, nContinuousStates);
}

fmi3Status fmi3GetNominalsOfContinuousStates(fmi3Instance instance, fmi3Float64 nominals[],
                                             size_t nContinuousStates)
{
    if (!instance) return fmi3Error;
    return (fmi3Status)core_get_nominals(M, nominals, nContinuousStates);
}

fmi3Status fmi3GetNumberOfEventIndicators(fmi3Instance instance, size_t *nEventIndicators)
{
    if (!instance) return fmi3Error;
    *nEventIndicators = 0;
    return fmi3OK;
}

fmi3Status fmi3GetNumberOfContinuousStates(fmi3Instance instance, size_t *nContinuousStates)
{
    if (!instance) return fmi3Error;
    *nContinuousStates = core_n_states();
    return fmi3OK;
}

/* ---- co-simulation ---- */

fmi3Status fmi3EnterStepMode(fmi3Instance instance)
{
    CHECK(MODE_EVENT | MODE_STEP, "fmi3EnterStepMode");
    if (!M->is_cosim) return fmi3_unsupported(instance, "fmi3EnterStepMode in model exchange");
    M->s.mode = MODE_STEP;
    return fmi3OK;
}

fmi3Status fmi3DoStep(fmi3Instance instance, fmi3Float64 currentCommunicationPoint,
                      fmi3Float64 communicationStepSize, fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                      fmi3Boolean *eventHandlingNeeded, fmi3Boolean *terminateSimulation, fmi3Boolean *earlyReturn,
                      fmi3Float64 *lastSuccessfulTime)
{
    Status status;
    (void)noSetFMUStatePriorToCurrentPoint;
    if (!instance) return fmi3Error;
    status = core_do_step(M, currentCommunicationPoint, communicationStepSize);
    *eventHandlingNeeded = fmi3False;
    *earlyReturn = fmi3False;
    *terminateSimulation = M->s.terminated ? fmi3True : fmi3False;
    *lastSuccessfulTime = M->s.last_successful_time;
    return (fmi3Status)status;
}
