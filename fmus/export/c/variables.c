/*
 * The exported controller's variables (fmu_core.h's get/set side): the
 * groups of model_config.h, their value references (VR_STARTS of
 * model_config.h, allocated by fmus/export/spec.py vr_starts), the modes in
 * which each may be set.  The law is controller.c; the model-exchange stubs of
 * a co-simulation-only FMU are cs_stubs.c.
 */
#include <math.h>
#include <stddef.h>
#include <string.h>

#include "controller.h"

enum { K_TIME, K_INPUT, K_OUTPUT, K_PARAM, K_FIXED, K_LOCAL };

typedef struct {
    const char *name;
    int kind;
    int size;           /* 1, N_IN, N_PARAMS or N_BINV */
    size_t offset;      /* of the first double (an int for a Boolean) in ModelState */
    int present;        /* a variable of this export (time: FMI 3.0; input_scale, input_matrix_inverse: the map) */
    int boolean;
} Group;

/* One row per group G_*, generated (model_config.h VARIABLE_GROUPS, fmus/export/generate.py
 * group_rows) from the variables that modelDescription.xml lists: the one definition of which
 * variables an export has. An absent group's row is all zeros (present = 0). */
static const Group GROUPS[] = { VARIABLE_GROUPS };
typedef char one_row_per_group[sizeof(GROUPS) / sizeof(GROUPS[0]) == N_GROUPS ? 1 : -1];

/* ---- variables: value reference = the group's start (+ element in FMI 2.0 arrays) ---- */

static const unsigned VR_START[N_GROUPS] = { VR_STARTS };
/* model_config.h gives one start per group, increasing (a mismatch does not compile). */
typedef char vr_starts_per_group[sizeof(VR_START) / sizeof(VR_START[0]) == N_GROUPS ? 1 : -1];

/* The group index of vr (the last group starting at or below it), or -1 below the first. */
static int group_of(unsigned vr)
{
    int lo = 0, hi = N_GROUPS - 1;
    if (vr < VR_START[0]) return -1;
    while (lo < hi) {                       /* binary search: θ̂'s scalars are looked up one by one */
        const int mid = (lo + hi + 1) / 2;
        if (VR_START[mid] <= vr) lo = mid;
        else hi = mid - 1;
    }
    return lo;
}

/* The group of vr and the first element it stands for; NULL if vr is not a variable of this FMU. */
static const Group *decode(unsigned vr, int *element)
{
    const int g = group_of(vr);
    const Group *grp;
    unsigned k;
    if (g < 0) return NULL;
    grp = &GROUPS[g];
    k = vr - VR_START[g];
    if (!grp->present) return NULL;
    if (grp->size == 1 || FMI_MAJOR == 3) {
        if (k != 0) return NULL;
        *element = 0;
    } else {
        if (k < 1 || k > (unsigned)grp->size) return NULL;
        *element = (int)k - 1;
    }
    return grp;
}

size_t core_real_count(ModelInstance *m, unsigned vr)
{
    int element;
    const Group *grp = decode(vr, &element);
    (void)m;
    if (!grp || grp->boolean) return 0;
    return FMI_MAJOR == 3 ? (size_t)grp->size : 1;
}

Status core_get_reals(ModelInstance *m, unsigned vr, double *values, size_t *moved)
{
    int element = 0, i;
    const Group *grp = decode(vr, &element);
    const size_t count = core_real_count(m, vr);
    const double *field;
    *moved = count;
    if (!count) return core_unknown_vr(m, vr, "get Real/Float64");
    if (grp->kind == K_OUTPUT && grp != &GROUPS[G_THETA_NORM] && !m->s.evaluated) ctl_evaluate(m);
    field = (const double *)((const char *)&m->s + grp->offset) + element;
    for (i = 0; i < (int)count; i++) values[i] = field[i];
    /* held outputs of a non-finite evaluation are defined values (the Warning is logged by hold; the
     * wrappers report any other status of a getter as Error), and the doStep after it says Discard */
    return STATUS_OK;
}

Status core_set_reals(ModelInstance *m, unsigned vr, const double *values, size_t *moved)
{
    int element = 0, i;
    const Group *grp = decode(vr, &element);
    const size_t count = core_real_count(m, vr);
    ModelState saved;
    double *field;
    *moved = count;
    if (!count) return core_unknown_vr(m, vr, "set Real/Float64");
    if (grp->kind == K_INPUT) {
        if (!core_check_mode(m, MODES_SETUP | MODES_RUNNING, "set input")) return STATUS_ERROR;
    } else if (grp->kind == K_PARAM) {
        if (!core_check_mode(m, MODES_SETUP | MODE_STEP, grp->name)) return STATUS_ERROR;
    } else if (grp->kind == K_FIXED) {
        if (!core_check_mode(m, MODES_SETUP, grp->name)) return STATUS_ERROR;
    } else {
        core_log(m, STATUS_ERROR, "logStatusError", "Variable %s (vr %u) is calculated and cannot be set.",
                 grp->name, vr);
        return STATUS_ERROR;
    }
    if (grp->kind == K_PARAM) saved = m->s;
    field = (double *)((char *)&m->s + grp->offset) + element;
    for (i = 0; i < (int)count; i++) field[i] = values[i];
    m->s.evaluated = 0;
    if (grp == &GROUPS[G_THETA0]) ctl_restart_theta(&m->s);
    /* Gains are checked as they are set: refused values leave the old ones. */
    if (grp->kind == K_PARAM && grp->size == 1 && ctl_check_gains(m) != STATUS_OK) {
        m->s = saved;
        return STATUS_ERROR;
    }
    return STATUS_OK;
}

/* The Boolean parameters (adapt, freeze_saturated); NULL for any other vr. */
static int *boolean(ModelInstance *m, unsigned vr)
{
    int element;
    const Group *grp = decode(vr, &element);
    return grp && grp->boolean ? (int *)((char *)&m->s + grp->offset) : NULL;
}

Status core_get_bool(ModelInstance *m, unsigned vr, int *value)
{
    const int *field = boolean(m, vr);
    if (!field) return core_unknown_vr(m, vr, "get Boolean");
    *value = *field;
    return STATUS_OK;
}

Status core_set_bool(ModelInstance *m, unsigned vr, int value)
{
    int *field = boolean(m, vr);
    if (!field) return core_unknown_vr(m, vr, "set Boolean");
    if (!core_check_mode(m, MODES_SETUP | MODE_STEP, GROUPS[group_of(vr)].name)) return STATUS_ERROR;
    *field = value != 0;
    m->s.evaluated = 0;
    return STATUS_OK;
}

/* no continuous states: cs_stubs.c */
