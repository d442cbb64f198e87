/*
 * The interface between the generic FMI wrappers (fmi2_wrapper.c,
 * fmi3_wrapper.c, fmi3_stubs.c) and one component: a plant model
 * (model.h + model_core.c) or the exported controller (fmus/export).
 *
 * model_config.h, generated per FMU, names the component's header in
 * COMPONENT_HEADER and says whether it has Integer and Boolean variables
 * (COMPONENT_HAS_INTS, COMPONENT_HAS_BOOLS: fmu_core.c refuses the others). That header defines ModelState, which must begin with
 * the fields the FMI state machine needs (mode, time, terminated,
 * last_successful_time) and is plain data: an FMU-state snapshot is a struct
 * copy, so it can never forget a field that is added later.
 *
 * fmu_core.c implements the component-independent half (instance life
 * cycle, logging, mode checks, snapshots, and the bodies of the FMI functions
 * both wrappers share, so a wrapper is its version's signatures and little
 * else); each component implements the rest (variables, doStep, reset,
 * validation, continuous states).
 */
#ifndef LBKAN_FMU_CORE_H
#define LBKAN_FMU_CORE_H

#include "fmu_types.h"
#include "model_config.h"
#include COMPONENT_HEADER

struct ModelInstance {
    ModelState s;
    int is_cosim;
    int logging_on;
    char *name;
    LogSink sink;
    void *(*alloc)(size_t nobj, size_t size);   /* FMI 2.0 wants the master's allocator */
    void (*dealloc)(void *p);
};

/* ---- fmu_core.c: the same for every component ---- */

ModelInstance *core_instantiate(size_t instance_size, const char *name, int is_cosim, int logging_on,
                                void *(*alloc)(size_t, size_t), void (*dealloc)(void *), LogSink sink);
void core_free(ModelInstance *m);
void core_log(ModelInstance *m, Status status, const char *category, const char *fmt, ...);
int core_check_mode(ModelInstance *m, int allowed, const char *function);
Status core_exit_initialization(ModelInstance *m);
Status core_unknown_vr(ModelInstance *m, unsigned vr, const char *what);
/* Log and refuse unless nx equals core_n_states(). */
Status core_check_nx(ModelInstance *m, size_t nx, const char *function);

/* ---- the bodies of the FMI functions both versions share (fmu_core.c) ----
 * Each takes the instance as the master passed it (NULL: STATUS_ERROR, nothing logged) and returns
 * the project's Status, which a wrapper casts to its own (the same numbers); `function` is the FMI
 * name its log lines give. A wrapper is left with its signatures and its version's own rules. */

/* Why this FMU cannot be instantiated (NULL: it can): `wrong_token` (the version's wording) when
 * token is not INSTANTIATION_TOKEN, else an interface (CS or ME) it does not have. */
const char *core_instantiation_problem(const char *token, int is_cosim, const char *wrong_token);
Status core_set_logging(ModelInstance *m, int logging_on);
/* STATUS_OK if function may be called in the current mode, else log why and STATUS_ERROR. */
Status core_in_mode(ModelInstance *m, int allowed, const char *function);
/* core_in_mode, then switch to mode next. */
Status core_enter_mode(ModelInstance *m, int allowed, Mode next, const char *function);
/* core_in_mode, then set the time. */
Status core_set_time(ModelInstance *m, int allowed, double time, const char *function);
/* Into Terminated, leniently: also from the error state, so a master's cleanup path cannot fail. */
Status core_terminate(ModelInstance *m, const char *function);
/* core_reset of a checked instance. */
Status core_reset_instance(ModelInstance *m);
/* The Real / Float64 variables vr[0 .. nvr-1] back to back in values (each takes core_real_count
 * of them); stops at the first refusal (STATUS_ERROR, whatever the component answered). */
Status core_get_real_values(ModelInstance *m, const unsigned vr[], size_t nvr, double values[]);
Status core_set_real_values(ModelInstance *m, const unsigned vr[], size_t nvr, const double values[]);
/* The same for scalar Integer / Int32 or Boolean variables through get (core_get_int or
 * core_get_bool) and set (core_set_int or core_set_bool); the component normalises Booleans. */
typedef Status (*IntGetter)(ModelInstance *m, unsigned vr, int *value);
typedef Status (*IntSetter)(ModelInstance *m, unsigned vr, int value);
Status core_get_int_values(ModelInstance *m, const unsigned vr[], size_t nvr, int values[], IntGetter get);
Status core_set_int_values(ModelInstance *m, const unsigned vr[], size_t nvr, const int values[], IntSetter set);
/* Access to a variable type no component has: an empty request succeeds, any other is refused. */
Status core_no_such_type(ModelInstance *m, size_t nvr, const char *function);
/* A function this FMU does not support: logged and refused. */
Status core_unsupported(ModelInstance *m, const char *function);

Status core_get_snapshot(ModelInstance *m, void **snapshot);
Status core_set_snapshot(ModelInstance *m, const void *snapshot);
void core_free_snapshot(ModelInstance *m, void **snapshot);
size_t core_serialized_size(void);
Status core_serialize(ModelInstance *m, const void *snapshot, unsigned char *buffer, size_t size);
Status core_deserialize(ModelInstance *m, const unsigned char *buffer, size_t size, void **snapshot);

/* The six FMU-state functions of either FMI version over the snapshots above; a
 * wrapper names its types, status values and function names (FMI 2.0 spells
 * "FMUstate" and "DeSerialize", FMI 3.0 "FMUState" and "Deserialize"). */
#define FMU_STATE_FUNCTIONS(Status, Instance, FMUState, Byte, OK, Error, Get, Set, Free, Size, Serialize,    \
                            Deserialize)                                                                 \
    Status Get(Instance instance, FMUState *state)                                                       \
    {                                                                                                    \
        if (!instance || !state) return Error;                                                           \
        return (Status)core_get_snapshot((ModelInstance *)instance, state);                              \
    }                                                                                                    \
    Status Set(Instance instance, FMUState state)                                                        \
    {                                                                                                    \
        if (!instance) return Error;                                                                     \
        return (Status)core_set_snapshot((ModelInstance *)instance, state);                              \
    }                                                                                                    \
    Status Free(Instance instance, FMUState *state)                                                      \
    {                                                                                                    \
        if (!instance || !state) return Error;                                                           \
        core_free_snapshot((ModelInstance *)instance, state);                                            \
        return OK;                                                                                       \
    }                                                                                                    \
    Status Size(Instance instance, FMUState state, size_t *size)                                         \
    {                                                                                                    \
        (void)state;                                                                                     \
        if (!instance || !size) return Error;                                                            \
        *size = core_serialized_size();                                                                  \
        return OK;                                                                                       \
    }                                                                                                    \
    Status Serialize(Instance instance, FMUState state, Byte serializedState[], size_t size)             \
    {                                                                                                    \
        if (!instance) return Error;                                                                     \
        return (Status)core_serialize((ModelInstance *)instance, state, (unsigned char *)serializedState, \
                                      size);                                                             \
    }                                                                                                    \
    Status Deserialize(Instance instance, const Byte serializedState[], size_t size, FMUState *state)    \
    {                                                                                                    \
        if (!instance || !state) return Error;                                                           \
        return (Status)core_deserialize((ModelInstance *)instance, (const unsigned char *)serializedState, \
                                        size, state);                                                    \
    }

/* The functions of event and continuous-time mode (model exchange) that the versions spell alike
 * but for the prefix `fmi` (fmi2 or fmi3), the instance and real types and the name of the
 * derivatives' getter (fmi2GetDerivatives, fmi3GetContinuousStateDerivatives). */
#define FMU_CONTINUOUS_FUNCTIONS(fmi, Instance, Real, GetDerivatives)                                          \
    fmi##Status fmi##EnterEventMode(Instance instance)                                                         \
    {                                                                                                          \
        return (fmi##Status)core_enter_mode((ModelInstance *)instance, MODE_EVENT | MODE_CONTINUOUS_TIME,      \
                                            MODE_EVENT, #fmi "EnterEventMode");                                \
    }                                                                                                          \
    fmi##Status fmi##EnterContinuousTimeMode(Instance instance)                                                \
    {                                                                                                          \
        return (fmi##Status)core_enter_mode((ModelInstance *)instance, MODE_EVENT, MODE_CONTINUOUS_TIME,       \
                                            #fmi "EnterContinuousTimeMode");                                   \
    }                                                                                                          \
    fmi##Status fmi##CompletedIntegratorStep(Instance instance, fmi##Boolean noSetFMUStatePriorToCurrentPoint, \
                                             fmi##Boolean *enterEventMode, fmi##Boolean *terminateSimulation)  \
    {                                                                                                          \
        (void)noSetFMUStatePriorToCurrentPoint;                                                                \
        if (core_in_mode((ModelInstance *)instance, MODE_CONTINUOUS_TIME, #fmi "CompletedIntegratorStep")      \
            != STATUS_OK)                                                                                      \
            return fmi##Error;                                                                                 \
        *enterEventMode = fmi##False;                                                                          \
        *terminateSimulation = fmi##False;                                                                     \
        return fmi##OK;                                                                                        \
    }                                                                                                          \
    fmi##Status fmi##SetTime(Instance instance, Real time)                                                     \
    {                                                                                                          \
        return (fmi##Status)core_set_time((ModelInstance *)instance, MODE_EVENT | MODE_CONTINUOUS_TIME, time,  \
                                          #fmi "SetTime");                                                     \
    }                                                                                                          \
    fmi##Status fmi##SetContinuousStates(Instance instance, const Real x[], size_t nx)                         \
    {                                                                                                          \
        if (core_in_mode((ModelInstance *)instance, MODE_EVENT | MODE_CONTINUOUS_TIME,                         \
                         #fmi "SetContinuousStates") != STATUS_OK)                                             \
            return fmi##Error;                                                                                 \
        return (fmi##Status)core_set_states((ModelInstance *)instance, x, nx);                                 \
    }                                                                                                          \
    fmi##Status GetDerivatives(Instance instance, Real derivatives[], size_t nx)                               \
    {                                                                                                          \
        if (!instance) return fmi##Error;                                                                      \
        return (fmi##Status)core_get_derivatives((ModelInstance *)instance, derivatives, nx);                  \
    }                                                                                                          \
    fmi##Status fmi##GetContinuousStates(Instance instance, Real x[], size_t nx)                               \
    {                                                                                                          \
        if (!instance) return fmi##Error;                                                                      \
        return (fmi##Status)core_get_states((ModelInstance *)instance, x, nx);                                 \
    }                                                                                                          \
    fmi##Status fmi##GetNominalsOfContinuousStates(Instance instance, Real nominals[], size_t nx)              \
    {                                                                                                          \
        if (!instance) return fmi##Error;                                                                      \
        return (fmi##Status)core_get_nominals((ModelInstance *)instance, nominals, nx);                        \
    }

/* ---- implemented by the component ---- */

/* Start values of every variable, mode Instantiated. */
void core_reset(ModelInstance *m);
/* Parameter checks at the end of initialisation; log and return STATUS_ERROR to refuse. */
Status core_validate(ModelInstance *m);
Status core_do_step(ModelInstance *m, double t, double h);

/* Real / Float64 access: core_real_count says how many values a value reference
 * stands for (1 for a scalar, FMI 2.0 knows no other; n for an FMI 3.0 array;
 * 0 if it is no Real variable), and core_get_reals / core_set_reals move them all
 * and say in *count how many they moved (the variable is looked up once per access). */
size_t core_real_count(ModelInstance *m, unsigned vr);
Status core_get_reals(ModelInstance *m, unsigned vr, double *values, size_t *count);
Status core_set_reals(ModelInstance *m, unsigned vr, const double *values, size_t *count);
Status core_get_int(ModelInstance *m, unsigned vr, int *value);
Status core_set_int(ModelInstance *m, unsigned vr, int value);
Status core_get_bool(ModelInstance *m, unsigned vr, int *value);
Status core_set_bool(ModelInstance *m, unsigned vr, int value);

/* Continuous states (model exchange). */
size_t core_n_states(void);
Status core_get_states(ModelInstance *m, double *x, size_t nx);
Status core_set_states(ModelInstance *m, const double *x, size_t nx);
Status core_get_nominals(ModelInstance *m, double *nominals, size_t nx);
Status core_get_derivatives(ModelInstance *m, double *dx, size_t nx);
/* Time events: the next one after the current time into *next; 1 if there is one, else 0. */
int core_next_time_event(const ModelInstance *m, double *next);

#endif
