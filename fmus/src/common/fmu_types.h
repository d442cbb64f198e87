/*
 * Types shared by every FMU built here (the plants of fmus/src and the
 * exported controller of fmus/export): FMI status and mode values and the
 * opaque instance handle the component headers refer to.
 */
#ifndef LBKAN_FMU_TYPES_H
#define LBKAN_FMU_TYPES_H

#include <stddef.h>

/* Numerically identical to fmi2Status and fmi3Status (OK .. Fatal). */
typedef enum {
    STATUS_OK = 0, STATUS_WARNING, STATUS_DISCARD, STATUS_ERROR, STATUS_FATAL
} Status;

/* Modes of the FMI state machines, merged for 2.0 / 3.0 and CS / ME. */
typedef enum {
    MODE_INSTANTIATED = 1 << 0,
    MODE_INITIALIZATION = 1 << 1,
    MODE_EVENT = 1 << 2,
    MODE_CONTINUOUS_TIME = 1 << 3,
    MODE_STEP = 1 << 4,
    MODE_TERMINATED = 1 << 5,
    MODE_ERROR = 1 << 6
} Mode;

#define MODES_RUNNING (MODE_EVENT | MODE_CONTINUOUS_TIME | MODE_STEP)
#define MODES_SETUP (MODE_INSTANTIATED | MODE_INITIALIZATION)
#define MODES_ANY 0x7f

typedef struct ModelInstance ModelInstance;

/* Wrapper-specific adapter from a formatted message to the FMI logger. */
typedef void (*LogSink)(ModelInstance *m, Status status, const char *category, const char *message);

#endif
