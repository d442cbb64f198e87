/*
 * The part of the FMI 3.0 API the components have no use for: variable types
 * other than Float64/Int32/Boolean, clocks, scheduled execution, configuration mode,
 * partial derivatives. They exist because an importer binds every function;
 * empty requests succeed, anything else is refused with a logged reason.
 */
#include "fmi3Functions.h"
#include "fmu_core.h"

#define M ((ModelInstance *)instance)

/* A function on value references of a type (or clock property) the components do not have:
 * `unused` casts its other parameters to void. */
#define NO_VALUES(Fn, unused, ...)                                                                     \
    fmi3Status Fn(fmi3Instance instance, const fmi3ValueReference valueReferences[],                   \
                  size_t nValueReferences, __VA_ARGS__)                                                \
    {                                                                                                  \
        (void)valueReferences; unused;                                                                 \
        return (fmi3Status)core_no_such_type(M, nValueReferences, #Fn);                                \
    }

#define NO_TYPE_ACCESS(Name, T)                                                                          \
    fmi3Status fmi3Get##Name(fmi3Instance instance, const fmi3ValueReference valueReferences[],          \
                             size_t nValueReferences, T values[], size_t nValues)                        \
    {                                                                                                    \
        (void)valueReferences; (void)values; (void)nValues;                                              \
        return (fmi3Status)core_no_such_type(M, nValueReferences, "fmi3Get" #Name);                      \
    }                                                                                                    \
    fmi3Status fmi3Set##Name(fmi3Instance instance, const fmi3ValueReference valueReferences[],          \
                             size_t nValueReferences, const T values[], size_t nValues)                  \
    {                                                                                                    \
        (void)valueReferences; (void)values; (void)nValues;                                              \
        return (fmi3Status)core_no_such_type(M, nValueReferences, "fmi3Set" #Name);                      \
    }

NO_TYPE_ACCESS(Float32, fmi3Float32)
NO_TYPE_ACCESS(Int8, fmi3Int8)
NO_TYPE_ACCESS(UInt8, fmi3UInt8)
NO_TYPE_ACCESS(Int16, fmi3Int16)
NO_TYPE_ACCESS(UInt16, fmi3UInt16)
NO_TYPE_ACCESS(UInt32, fmi3UInt32)
NO_TYPE_ACCESS(Int64, fmi3Int64)
NO_TYPE_ACCESS(UInt64, fmi3UInt64)
NO_TYPE_ACCESS(String, fmi3String)

fmi3Status fmi3GetBinary(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                         size_t nValueReferences, size_t valueSizes[], fmi3Binary values[], size_t nValues)
{
    (void)valueReferences; (void)valueSizes; (void)values; (void)nValues;
    return (fmi3Status)core_no_such_type(M, nValueReferences, "fmi3GetBinary");
}

fmi3Status fmi3SetBinary(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                         size_t nValueReferences, const size_t valueSizes[], const fmi3Binary values[],
                         size_t nValues)
{
    (void)valueReferences; (void)valueSizes; (void)values; (void)nValues;
    return (fmi3Status)core_no_such_type(M, nValueReferences, "fmi3SetBinary");
}

NO_VALUES(fmi3GetClock, (void)values, fmi3Clock values[])
NO_VALUES(fmi3SetClock, (void)values, const fmi3Clock values[])

fmi3Instance fmi3InstantiateScheduledExecution(fmi3String instanceName, fmi3String instantiationToken,
                                               fmi3String resourcePath, fmi3Boolean visible,
                                               fmi3Boolean loggingOn, fmi3InstanceEnvironment instanceEnvironment,
                                               fmi3LogMessageCallback logMessage, fmi3ClockUpdateCallback clockUpdate,
                                               fmi3LockPreemptionCallback lockPreemption,
                                               fmi3UnlockPreemptionCallback unlockPreemption)
{
    (void)instanceName; (void)instantiationToken; (void)resourcePath; (void)visible; (void)loggingOn;
    (void)clockUpdate; (void)lockPreemption; (void)unlockPreemption;
    if (logMessage)
        logMessage(instanceEnvironment, fmi3Error, "logStatusError", "Scheduled execution is not supported.");
    return NULL;
}

fmi3Status fmi3ActivateModelPartition(fmi3Instance instance, fmi3ValueReference clockReference,
                                      fmi3Float64 activationTime)
{
    (void)clockReference; (void)activationTime;
    return (fmi3Status)core_unsupported(M, "fmi3ActivateModelPartition");
}

fmi3Status fmi3GetNumberOfVariableDependencies(fmi3Instance instance, fmi3ValueReference valueReference,
                                               size_t *nDependencies)
{
    (void)valueReference; (void)nDependencies;
    return (fmi3Status)core_unsupported(M, "fmi3GetNumberOfVariableDependencies");
}

fmi3Status fmi3GetVariableDependencies(fmi3Instance instance, fmi3ValueReference dependent,
                                       size_t elementIndicesOfDependent[], fmi3ValueReference independents[],
                                       size_t elementIndicesOfIndependents[], fmi3DependencyKind dependencyKinds[],
                                       size_t nDependencies)
{
    (void)dependent; (void)elementIndicesOfDependent; (void)independents; (void)elementIndicesOfIndependents;
    (void)dependencyKinds; (void)nDependencies;
    return (fmi3Status)core_unsupported(M, "fmi3GetVariableDependencies");
}

/* Directional and adjoint derivatives take the same parameters. */
#define NO_DERIVATIVE(Fn)                                                                              \
    fmi3Status Fn(fmi3Instance instance, const fmi3ValueReference unknowns[], size_t nUnknowns,        \
                  const fmi3ValueReference knowns[], size_t nKnowns, const fmi3Float64 seed[],         \
                  size_t nSeed, fmi3Float64 sensitivity[], size_t nSensitivity)                        \
    {                                                                                                  \
        (void)unknowns; (void)nUnknowns; (void)knowns; (void)nKnowns; (void)seed; (void)nSeed;         \
        (void)sensitivity; (void)nSensitivity;                                                         \
        return (fmi3Status)core_unsupported(M, #Fn);                                                   \
    }

NO_DERIVATIVE(fmi3GetDirectionalDerivative)
NO_DERIVATIVE(fmi3GetAdjointDerivative)

fmi3Status fmi3EnterConfigurationMode(fmi3Instance instance)
{
    return (fmi3Status)core_unsupported(M, "fmi3EnterConfigurationMode (no structural parameters)");
}

fmi3Status fmi3ExitConfigurationMode(fmi3Instance instance)
{
    return (fmi3Status)core_unsupported(M, "fmi3ExitConfigurationMode (no structural parameters)");
}

fmi3Status fmi3GetOutputDerivatives(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                    size_t nValueReferences, const fmi3Int32 orders[], fmi3Float64 values[],
                                    size_t nValues)
{
    (void)valueReferences; (void)nValueReferences; (void)orders; (void)values; (void)nValues;
    return (fmi3Status)core_unsupported(M, "fmi3GetOutputDerivatives");
}

/* ---- clocks: the models have none ---- */

NO_VALUES(fmi3GetIntervalDecimal, ((void)intervals, (void)qualifiers), fmi3Float64 intervals[],
          fmi3IntervalQualifier qualifiers[])
NO_VALUES(fmi3GetIntervalFraction, ((void)counters, (void)resolutions, (void)qualifiers),
          fmi3UInt64 counters[], fmi3UInt64 resolutions[], fmi3IntervalQualifier qualifiers[])
NO_VALUES(fmi3GetShiftDecimal, (void)shifts, fmi3Float64 shifts[])
NO_VALUES(fmi3GetShiftFraction, ((void)counters, (void)resolutions), fmi3UInt64 counters[], fmi3UInt64 resolutions[])
NO_VALUES(fmi3SetIntervalDecimal, (void)intervals, const fmi3Float64 intervals[])
NO_VALUES(fmi3SetIntervalFraction, ((void)counters, (void)resolutions), const fmi3UInt64 counters[],
          const fmi3UInt64 resolutions[])
NO_VALUES(fmi3SetShiftDecimal, (void)shifts, const fmi3Float64 shifts[])
NO_VALUES(fmi3SetShiftFraction, ((void)counters, (void)resolutions), const fmi3UInt64 counters[],
          const fmi3UInt64 resolutions[])
