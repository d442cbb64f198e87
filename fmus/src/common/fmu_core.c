/*
 * The component-independent half of fmu_core.h: instance life cycle,
 * logging, FMI mode checks, FMU-state snapshots (the whole ModelState,
 * nothing else) and the bodies the FMI 2.0 and 3.0 wrappers share. Compiled
 * into every FMU, plant or controller.
 */
#include <stdarg.h>
#include <stdio.h>
#include <string.h>

#include "fmu_core.h"

/* Serialized snapshots start with this tag so a buffer from another model
 * (or another build with a different layout) is refused, not misread. */
#define SNAPSHOT_MAGIC 0x4c424b53u  /* "LBKS" */

typedef struct {
    unsigned magic;
    unsigned size;
} SnapshotHeader;

ModelInstance *core_instantiate(size_t instance_size, const char *name, int is_cosim, int logging_on,
                                void *(*alloc)(size_t, size_t), void (*dealloc)(void *), LogSink sink)
{
    ModelInstance *m;
    if (!name) name = "";
    m = (ModelInstance *)alloc(1, instance_size);   /* alloc is calloc-like: zeroed */
    if (!m) return NULL;
    m->name = (char *)alloc(strlen(name) + 1, 1);
    if (!m->name) {
        dealloc(m);
        return NULL;
    }
    strcpy(m->name, name);
    m->is_cosim = is_cosim;
    m->logging_on = logging_on;
    m->alloc = alloc;
    m->dealloc = dealloc;
    m->sink = sink;
    core_reset(m);
    return m;
}

void core_free(ModelInstance *m)
{
    if (!m) return;
    m->dealloc(m->name);
    m->dealloc(m);
}

/*
 * Error and Fatal are always reported so a master learns why a run ended even
 * with logging off; everything else (Discard reasons, Warnings, events) only
 * when the master switched logging on.
 */
void core_log(ModelInstance *m, Status status, const char *category, const char *fmt, ...)
{
    char message[512];
    va_list args;
    if (!m || !m->sink) return;
    if (status < STATUS_ERROR && !m->logging_on) return;
    va_start(args, fmt);
    vsnprintf(message, sizeof(message), fmt, args);
    va_end(args);
    m->sink(m, status, category, message);
}

static const char *mode_name(Mode mode)
{
    switch (mode) {
    case MODE_INSTANTIATED: return "Instantiated";
    case MODE_INITIALIZATION: return "Initialization Mode";
    case MODE_EVENT: return "Event Mode";
    case MODE_CONTINUOUS_TIME: return "Continuous-Time Mode";
    case MODE_STEP: return "Step Mode";
    case MODE_TERMINATED: return "Terminated";
    default: return "Error";
    }
}

/* Returns 1 if the call is legal now; otherwise logs why and returns 0. */
int core_check_mode(ModelInstance *m, int allowed, const char *function)
{
    if (!m) return 0;
    if (m->s.mode & allowed) return 1;
    core_log(m, STATUS_ERROR, "logStatusError", "%s must not be called in %s.", function,
             mode_name(m->s.mode));
    return 0;
}

Status core_exit_initialization(ModelInstance *m)
{
    Status status;
    if (!core_check_mode(m, MODE_INITIALIZATION, "exitInitializationMode")) return STATUS_ERROR;
    status = core_validate(m);
    if (status >= STATUS_ERROR) return status;
    m->s.mode = m->is_cosim ? MODE_STEP : MODE_EVENT;
    return status;
}

Status core_unknown_vr(ModelInstance *m, unsigned vr, const char *what)
{
    core_log(m, STATUS_ERROR, "logStatusError", "%s: unknown value reference %u.", what, vr);
    return STATUS_ERROR;
}

Status core_check_nx(ModelInstance *m, size_t nx, const char *function)
{
    if (nx == core_n_states()) return STATUS_OK;
    core_log(m, STATUS_ERROR, "logStatusError", "%s: expected %u continuous states, got %u.", function,
             (unsigned)core_n_states(), (unsigned)nx);
    return STATUS_ERROR;
}

/* ---- the bodies of the FMI functions both versions share ---- */

const char *core_instantiation_problem(const char *token, int is_cosim, const char *wrong_token)
{
    if (!token || strcmp(token, INSTANTIATION_TOKEN) != 0) return wrong_token;
    if (is_cosim && !MODEL_HAS_CS) return "this FMU does not support co-simulation";
    if (!is_cosim && !MODEL_HAS_ME) return "this FMU does not support model exchange";
    return NULL;
}

Status core_set_logging(ModelInstance *m, int logging_on)
{
    if (!m) return STATUS_ERROR;
    m->logging_on = logging_on;
    return STATUS_OK;
}

Status core_in_mode(ModelInstance *m, int allowed, const char *function)
{
    return core_check_mode(m, allowed, function) ? STATUS_OK : STATUS_ERROR;   /* NULL: 0, nothing logged */
}

Status core_enter_mode(ModelInstance *m, int allowed, Mode next, const char *function)
{
    if (core_in_mode(m, allowed, function) != STATUS_OK) return STATUS_ERROR;
    m->s.mode = next;
    return STATUS_OK;
}

Status core_set_time(ModelInstance *m, int allowed, double time, const char *function)
{
    if (core_in_mode(m, allowed, function) != STATUS_OK) return STATUS_ERROR;
    m->s.time = time;
    return STATUS_OK;
}

Status core_terminate(ModelInstance *m, const char *function)
{
    return core_enter_mode(m, MODES_RUNNING | MODE_ERROR, MODE_TERMINATED, function);
}

Status core_reset_instance(ModelInstance *m)
{
    if (!m) return STATUS_ERROR;
    core_reset(m);
    return STATUS_OK;
}

Status core_get_real_values(ModelInstance *m, const unsigned vr[], size_t nvr, double values[])
{
    size_t k, at = 0, count;
    if (!m) return STATUS_ERROR;
    for (k = 0; k < nvr; at += count, k++)
        if (core_get_reals(m, vr[k], &values[at], &count) != STATUS_OK) return STATUS_ERROR;
    return STATUS_OK;
}

Status core_set_real_values(ModelInstance *m, const unsigned vr[], size_t nvr, const double values[])
{
    size_t k, at = 0, count;
    if (!m) return STATUS_ERROR;
    for (k = 0; k < nvr; at += count, k++)
        if (core_set_reals(m, vr[k], &values[at], &count) != STATUS_OK) return STATUS_ERROR;
    return STATUS_OK;
}

Status core_get_int_values(ModelInstance *m, const unsigned vr[], size_t nvr, int values[], IntGetter get)
{
    size_t k;
    if (!m) return STATUS_ERROR;
    for (k = 0; k < nvr; k++)
        if (get(m, vr[k], &values[k]) != STATUS_OK) return STATUS_ERROR;
    return STATUS_OK;
}

Status core_set_int_values(ModelInstance *m, const unsigned vr[], size_t nvr, const int values[], IntSetter set)
{
    size_t k;
    if (!m) return STATUS_ERROR;
    for (k = 0; k < nvr; k++)
        if (set(m, vr[k], values[k]) != STATUS_OK) return STATUS_ERROR;
    return STATUS_OK;
}

Status core_no_such_type(ModelInstance *m, size_t nvr, const char *function)
{
    if (!m) return STATUS_ERROR;
    if (nvr == 0) return STATUS_OK;
    core_log(m, STATUS_ERROR, "logStatusError", "%s: this FMU has no variables of that type.", function);
    return STATUS_ERROR;
}

Status core_unsupported(ModelInstance *m, const char *function)
{
    if (!m) return STATUS_ERROR;
    core_log(m, STATUS_ERROR, "logStatusError", "%s is not supported by this FMU.", function);
    return STATUS_ERROR;
}

/* ---- variable types a component does not have (model_config.h says which it has) ---- */

/* Every access to a missing type is an unknown value reference. */
#define NO_ACCESS(type, what)                                                                          \
    Status core_get_##type(ModelInstance *m, unsigned vr, int *value)                                  \
    {                                                                                                  \
        (void)value;                                                                                   \
        return core_unknown_vr(m, vr, "get " what);                                                    \
    }                                                                                                  \
    Status core_set_##type(ModelInstance *m, unsigned vr, int value)                                   \
    {                                                                                                  \
        (void)value;                                                                                   \
        return core_unknown_vr(m, vr, "set " what);                                                    \
    }

#if !COMPONENT_HAS_INTS
NO_ACCESS(int, "Integer/Int32")
#endif

#if !COMPONENT_HAS_BOOLS
NO_ACCESS(bool, "Boolean")
#endif

/* ---- FMU state snapshots ---- */

Status core_get_snapshot(ModelInstance *m, void **snapshot)
{
    if (!*snapshot) *snapshot = m->alloc(1, sizeof(ModelState));
    if (!*snapshot) {
        core_log(m, STATUS_ERROR, "logStatusError", "getFMUState: out of memory.");
        return STATUS_ERROR;
    }
    memcpy(*snapshot, &m->s, sizeof(ModelState));
    return STATUS_OK;
}

Status core_set_snapshot(ModelInstance *m, const void *snapshot)
{
    if (!snapshot) {
        core_log(m, STATUS_ERROR, "logStatusError", "setFMUState: NULL state.");
        return STATUS_ERROR;
    }
    memcpy(&m->s, snapshot, sizeof(ModelState));
    return STATUS_OK;
}

void core_free_snapshot(ModelInstance *m, void **snapshot)
{
    if (*snapshot) m->dealloc(*snapshot);
    *snapshot = NULL;
}

size_t core_serialized_size(void)
{
    return sizeof(SnapshotHeader) + sizeof(ModelState);
}

Status core_serialize(ModelInstance *m, const void *snapshot, unsigned char *buffer, size_t size)
{
    SnapshotHeader header;
    if (!snapshot || size < core_serialized_size()) {
        core_log(m, STATUS_ERROR, "logStatusError", "serializeFMUState: bad state or buffer too small.");
        return STATUS_ERROR;
    }
    header.magic = SNAPSHOT_MAGIC;
    header.size = (unsigned)sizeof(ModelState);
    memcpy(buffer, &header, sizeof(header));
    memcpy(buffer + sizeof(header), snapshot, sizeof(ModelState));
    return STATUS_OK;
}

Status core_deserialize(ModelInstance *m, const unsigned char *buffer, size_t size, void **snapshot)
{
    SnapshotHeader header;
    if (size != core_serialized_size()) goto bad;
    memcpy(&header, buffer, sizeof(header));
    if (header.magic != SNAPSHOT_MAGIC || header.size != sizeof(ModelState)) goto bad;
    if (!*snapshot) *snapshot = m->alloc(1, sizeof(ModelState));
    if (!*snapshot) {
        core_log(m, STATUS_ERROR, "logStatusError", "deserializeFMUState: out of memory.");
        return STATUS_ERROR;
    }
    memcpy(*snapshot, buffer + sizeof(header), sizeof(ModelState));
    return STATUS_OK;
bad:
    core_log(m, STATUS_ERROR, "logStatusError", "deserializeFMUState: not a state of %s.", MODEL_IDENTIFIER);
    return STATUS_ERROR;
}
