/*
 * The reference of an exported loop (fmus/export/reference_fmu.py) as a
 * component of the FMI wrappers (fmu_core.h): outputs xd[i] and xd_dot[i]
 * of the scenario's [reference] at the FMU's time, no inputs.
 *
 * model_config.h (generated) carries the reference's numbers, those of
 * cosim.loop.signals.ReferenceParams, as C99 hexadecimal literals: REF_KIND,
 * REF_A/B/C (N_OUT), REF_OFFSET, REF_START, REF_PERIOD, REF_DUTY and the
 * tables REF_TT, REF_VV, REF_WW (row-major, REF_<T>_ROWS x REF_<T>_COLS).
 */
#ifndef LBKAN_REFERENCE_H
#define LBKAN_REFERENCE_H

#include "../common/fmu_types.h"
#include "../common/model_config.h"

/* The kinds of cosim.loop.signals (KIND_CODES). */
#define REF_SINUSOID 0
#define REF_STEP 1
#define REF_RAMP 2
#define REF_SQUARE 3
#define REF_MULTISINE 4
#define REF_FILE 5

/* Value references: xd[i] = VR_XD + i, xd_dot[i] = VR_XD_DOT + i (i = 1 ... N_OUT). */
#define VR_XD 100
#define VR_XD_DOT 200

typedef struct {
    Mode mode;
    double time;
    int terminated;
    double last_successful_time;
} ModelState;

#include "../common/fmu_core.h"

#endif
