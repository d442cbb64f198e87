/*
 * Generic FMI 3.0 wrapper (co-simulation and model exchange) over the
 * component interface in fmu_core.h (a plant model or the exported
 * controller). Functions for variable types, clocks and features the
 * components do not have are in fmi3_stubs.c; both files together export the
 * complete fmi3Functions.h API, which importers such as fmpy bind at load.
 */
#include <stdlib.h>

#include "fmi3Functions.h"
#include "fmu_core.h"

typedef struct {
    ModelInstance m;                /* first member: a ModelInstance* is an Fmi3Instance* */
    fmi3InstanceEnvironment env;
    fmi3LogMessageCallback log;
} Fmi3Instance;

#define M ((ModelInstance *)instance)
#define CHECK(modes, fn) \
    do { if (core_in_mode(M, (modes), fn) != STATUS_OK) return fmi3Error; } while (0)

/* The core's loops take value references as unsigned and Int32 values as int. */
typedef char fmi3_types_are_ints[sizeof(fmi3ValueReference) == sizeof(unsigned) && sizeof(fmi3Int32) == sizeof(int)
                                 ? 1 : -1];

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
    const char *problem = core_instantiation_problem(token, is_cosim,
                                                     "instantiationToken does not match modelDescription.xml");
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
    return (fmi3Status)core_set_logging(M, loggingOn);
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
    if (core_set_time(M, MODE_INSTANTIATED, startTime, "fmi3EnterInitializationMode") != STATUS_OK) return fmi3Error;
    M->s.mode = MODE_INITIALIZATION;
    return fmi3OK;
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance instance)
{
    if (!instance) return fmi3Error;
    return (fmi3Status)core_exit_initialization(M);
}

fmi3Status fmi3Terminate(fmi3Instance instance) { return (fmi3Status)core_terminate(M, "fmi3Terminate"); }

fmi3Status fmi3Reset(fmi3Instance instance) { return (fmi3Status)core_reset_instance(M); }

/* ---- Float64, Int32 and Boolean: the only variable types the components use ---- */

static fmi3Status check_scalars(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, size_t nValues,
                                const char *function)
{
    (void)vr;   /* float64_layout's parameters: ACCESS calls either */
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

/* Get and set of Float64 and Int32: this version's check of nValues, then the core's loop over
 * VALUES (the instance, the references and values[]). */
#define ACCESS(Fn, T, check, loop)                                                                     \
    fmi3Status Fn(fmi3Instance instance, const fmi3ValueReference valueReferences[],                   \
                  size_t nValueReferences, T values[], size_t nValues)                                 \
    {                                                                                                  \
        if (check(instance, valueReferences, nValueReferences, nValues, #Fn) != fmi3OK)                \
            return fmi3Error;                                                                          \
        return (fmi3Status)loop;                                                                       \
    }
#define VALUES M, valueReferences, nValueReferences, values

ACCESS(fmi3GetFloat64, fmi3Float64, float64_layout, core_get_real_values(VALUES))
ACCESS(fmi3SetFloat64, const fmi3Float64, float64_layout, core_set_real_values(VALUES))
ACCESS(fmi3GetInt32, fmi3Int32, check_scalars, core_get_int_values(VALUES, core_get_int))
ACCESS(fmi3SetInt32, const fmi3Int32, check_scalars, core_set_int_values(VALUES, core_set_int))

/* An fmi3Boolean is a bool, not an int: converted one by one (the component normalises). */
fmi3Status fmi3GetBoolean(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                          size_t nValueReferences, fmi3Boolean values[], size_t nValues)
{
    size_t k;
    int v;
    if (check_scalars(instance, valueReferences, nValueReferences, nValues, "fmi3GetBoolean") != fmi3OK)
        return fmi3Error;
    for (k = 0; k < nValueReferences; k++) {
        if (core_get_bool(M, valueReferences[k], &v) != STATUS_OK) return fmi3Error;
        values[k] = (fmi3Boolean)v;
    }
    return fmi3OK;
}

fmi3Status fmi3SetBoolean(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                          size_t nValueReferences, const fmi3Boolean values[], size_t nValues)
{
    size_t k;
    if (check_scalars(instance, valueReferences, nValueReferences, nValues, "fmi3SetBoolean") != fmi3OK)
        return fmi3Error;
    for (k = 0; k < nValueReferences; k++)
        if (core_set_bool(M, valueReferences[k], (int)values[k]) != STATUS_OK) return fmi3Error;
    return fmi3OK;
}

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

FMU_CONTINUOUS_FUNCTIONS(fmi3, fmi3Instance, fmi3Float64, fmi3GetContinuousStateDerivatives)

fmi3Status fmi3GetEventIndicators(fmi3Instance instance, fmi3Float64 eventIndicators[], size_t nEventIndicators)
{
    (void)eventIndicators;
    return nEventIndicators == 0 ? fmi3OK : (fmi3Status)core_unsupported(M, "fmi3GetEventIndicators (none)");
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
    if (!M->is_cosim) return (fmi3Status)core_unsupported(M, "fmi3EnterStepMode in model exchange");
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
