/*
 * The exported controller's half of fmu_core.h: variables, the law and the
 * update (a C port of lbkan_fmu/lyapunov.py::lb_step and lbkan_fmu/law.py),
 * with the network's kernels behind net.h.
 *
 * Timing (SPEC §7.1): u and phi_hat are a direct feed-through of the
 * current inputs, evaluated lazily when an output is read after inputs or
 * parameters changed, so a master that sets x_k before reading u applies
 * u_k from x_k; doStep(t_k, h) then advances θ̂ with the error at t_k (the
 * forward pass of those inputs), exactly one lb_step.
 *
 * The input map and the actuator limits are those of lbkan_fmu/actuation.py
 * (actuate) and lyapunov.py (lb_step_actuated): the law's v is mapped to
 * u = B⁻¹ v + input_offset (MAP_FULL) or u_i = input_scale_i v_i +
 * input_offset_i (MAP_DIAG; MAP_NONE: u = v unless a scale or offset was
 * set), then clipped to [u_min, u_max]; a channel is clipped when it lay
 * strictly outside (NaN never is). Under freeze the update of the same
 * doStep leaves clipped channels out: e_i = 0 in Φ̂'ᵀe, or with a full B no
 * update at all while any channel is clipped (recurrent state still
 * carried). Beyond the Python controller: the measured state is x =
 * state_scale*x_in + state_offset per channel (defaults 1, 0).
 *
 * Non-finite values (SPEC: never a silent wrong answer): an evaluation whose
 * inputs x, xd, xd_dot, mapped state, error e, phi_hat, v or u is NaN or
 * infinite (a NaN input, inf, or 1e308 that overflows) keeps the outputs u, v,
 * phi_hat and clipped at their last finite values (u clipped into the current
 * limits) and logs the variable with a Warning (the getters return OK: the
 * held values are defined); the doStep after it returns Discard (FMI 2.0 2.1.3 allows it for
 * fmi2DoStep; FMI 3.0: "the FMU is in the same state as before the call ...
 * the computation can continue") and leaves θ̂, its norm and the recurrent
 * state as they were, so the master may set finite inputs and repeat the
 * step.  An update that would make θ̂ non-finite is undone the same way.  So
 * u is never NaN while θ̂ is finite, limits and the freeze rule included.
 *
 * The variables (value references, getters and setters) are variables.c.
 */
#include <math.h>
#include <string.h>

#include "controller.h"
#include "net.h"

static const double THETA0[N_PARAMS] = { THETA0_VALUES };
static const double U_MIN[N_IN] = { U_MIN_VALUES }, U_MAX[N_IN] = { U_MAX_VALUES };
static const double INPUT_SCALE[N_IN] = { INPUT_SCALE_VALUES }, INPUT_OFFSET[N_IN] = { INPUT_OFFSET_VALUES };
static const double STATE_SCALE[N_IN] = { STATE_SCALE_VALUES }, STATE_OFFSET[N_IN] = { STATE_OFFSET_VALUES };
#if MAP_MODE == MAP_FULL
static const double BINV[N_BINV] = { BINV_VALUES };
#endif

/* Entries shrunk below this are set to zero (law.py TINY: subnormals). */
#define TINY 1e-150


/*
 * aᵀb in the order numba (LLVM) evaluates law.py's dot on x86-64 with AVX2
 * and FMA, where it has reassociation and contraction: 16 partial sums (four
 * vectors of four lanes) fused-multiply-added over the first n & ~15
 * entries, reduced as ((A3 + A2) + (A1 + A0)) lane-wise, then lanes
 * (0 + 2) + (1 + 3); the next multiple of four in one vector started from
 * that sum, reduced alike; the rest one by one. The projection switches where
 * ‖θ̂‖ = θ̄ at the last bit of this sum, so matching it keeps the exported
 * controller on the Python trajectory there too (elsewhere any order would
 * do: it only changes theta_norm at rounding level).
 */
#define DOT_BODY(FMA)                                                                   \
    double s = 0.0;                                                                     \
    int i = 0, j;                                                                       \
    if (n >= 16) {                                                                      \
        double A[16] = { 0.0 }, D[4];                                                   \
        for (; i + 16 <= n; i += 16)                                                    \
            for (j = 0; j < 16; j++) A[j] = FMA(a[i + j], b[i + j], A[j]);              \
        for (j = 0; j < 4; j++) D[j] = (A[12 + j] + A[8 + j]) + (A[4 + j] + A[j]);      \
        s = (D[0] + D[2]) + (D[1] + D[3]);                                              \
    }                                                                                   \
    if (n - i >= 4) {                                                                   \
        double E[4];                                                                    \
        E[0] = s; E[1] = E[2] = E[3] = 0.0;                                             \
        for (; i + 4 <= n; i += 4)                                                      \
            for (j = 0; j < 4; j++) E[j] = FMA(a[i + j], b[i + j], E[j]);               \
        s = (E[0] + E[2]) + (E[1] + E[3]);                                              \
    }                                                                                   \
    for (; i < n; i++) s = FMA(a[i], b[i], s);                                          \
    return s;

static double dot_portable(const double *a, const double *b, int n) { DOT_BODY(fma) }

#if defined(__x86_64__) && defined(__GNUC__)
/* The same with the FMA instructions inlined where the CPU has them (the
 * portable one calls libm's fma per entry). */
__attribute__((target("fma"))) static double dot_fma(const double *a, const double *b, int n)
{
    DOT_BODY(__builtin_fma)
}

double net_dot(const double *a, const double *b, int n)
{
    static int has_fma = -1;
    if (has_fma < 0) has_fma = __builtin_cpu_supports("fma") ? 1 : 0;
    return has_fma ? dot_fma(a, b, n) : dot_portable(a, b, n);
}
#else
double net_dot(const double *a, const double *b, int n) { return dot_portable(a, b, n); }
#endif

static void scale(double *theta, double factor)
{
    int i;
    for (i = 0; i < N_PARAMS; i++) {
        const double v = theta[i] * factor;
        theta[i] = fabs(v) >= TINY ? v : 0.0;
    }
}

/* θ̂ ← min(1, θ̄/‖θ̂‖) θ̂ (law.py rescale_to_ball); sets theta_norm and theta_n2.  Returns 0 (and changes
 * nothing) when ‖θ̂‖² is not finite: an update that overflowed, which the caller undoes. */
static int rescale_to_ball(ModelState *s)
{
    const double m2 = net_dot(s->theta, s->theta, N_PARAMS);
    if (!isfinite(m2)) return 0;
    if (m2 > s->theta_bar * s->theta_bar) {
        scale(s->theta, s->theta_bar / sqrt(m2));
        s->theta_norm = s->theta_bar;
        s->theta_n2 = net_dot(s->theta, s->theta, N_PARAMS);
    } else {
        s->theta_norm = sqrt(m2);
        s->theta_n2 = m2;
    }
    return 1;
}

static double sign(double v) { return v > 0.0 ? 1.0 : (v < 0.0 ? -1.0 : (v == 0.0 ? 0.0 : v)); }

/* θ̂ ← θ̂(0), recurrent state zero (a fresh controller, lbkan_fmu LyapunovController.reset). */
void ctl_restart_theta(ModelState *s)
{
    memcpy(s->theta, s->theta0, sizeof(s->theta));
    memset(s->rstate, 0, sizeof(s->rstate));
    s->theta_n2 = net_dot(s->theta, s->theta, N_PARAMS);
    s->theta_norm = sqrt(s->theta_n2);
    s->evaluated = 0;
}

void core_reset(ModelInstance *m)
{
    ModelState *s = &m->s;
    memset(s, 0, sizeof(*s));
    s->k_e = K_E_START;
    s->k_s = K_S_START;
    s->gamma = GAMMA_START;
    s->theta_bar = THETA_BAR_START;
    s->adapt = 1;
    s->freeze = FREEZE_START;
    memcpy(s->u_min, U_MIN, sizeof(U_MIN));
    memcpy(s->u_max, U_MAX, sizeof(U_MAX));
    memcpy(s->input_scale, INPUT_SCALE, sizeof(INPUT_SCALE));
    memcpy(s->input_offset, INPUT_OFFSET, sizeof(INPUT_OFFSET));
    memcpy(s->state_scale, STATE_SCALE, sizeof(STATE_SCALE));
    memcpy(s->state_offset, STATE_OFFSET, sizeof(STATE_OFFSET));
#if MAP_MODE == MAP_FULL
    memcpy(s->binv, BINV, sizeof(BINV));
#endif
    memcpy(s->theta0, THETA0, sizeof(THETA0));
    ctl_restart_theta(s);
    s->mode = MODE_INSTANTIATED;
}

/* u = the map of v (actuation_kernels.py actuate, the same operations in the same order). */
static void map_input(ModelState *s)
{
    int i;
#if MAP_MODE == MAP_FULL
    int j;
    for (i = 0; i < N_IN; i++) {
        double u = s->input_offset[i];
        for (j = 0; j < N_IN; j++) u += s->binv[i * N_IN + j] * s->v[j];
        s->u[i] = u;
    }
#else
    /* MAP_NONE passes v through (bit for bit: 1 v + 0 would turn -0 into +0) until a scale or offset is set. */
    for (i = 0; i < N_IN; i++)
        s->u[i] = MAP_MODE == MAP_DIAG || s->input_scale[i] != 1.0 || s->input_offset[i] != 0.0
                      ? s->input_scale[i] * s->v[i] + s->input_offset[i] : s->v[i];
#endif
}

/* What an evaluation found non-finite (ModelState.bad), named as a master sees it. */
enum { BAD_NONE, BAD_X, BAD_XD, BAD_XD_DOT, BAD_XM, BAD_E, BAD_PHI_HAT, BAD_V, BAD_U };
static const char *const BAD_NAMES[] = {
    "", "input x", "input xd", "input xd_dot", "mapped state state_scale*x + state_offset",
    "error e = x - xd", "output phi_hat", "output v", "output u"
};

/* After a non-finite evaluation: the outputs go back to their last finite values (u into the current limits),
 * and the Warning names what was not finite. */
static void hold(ModelInstance *m, double held[4][N_IN])
{
    ModelState *s = &m->s;
    int i;
    memcpy(s->u, held[0], sizeof(s->u));
    memcpy(s->v, held[1], sizeof(s->v));
    memcpy(s->phi_hat, held[2], sizeof(s->phi_hat));
    memcpy(s->clipped, held[3], sizeof(s->clipped));
    s->n_clipped = 0;
    for (i = 0; i < N_IN; i++) {
        if (s->u[i] < s->u_min[i]) s->u[i] = s->u_min[i], s->clipped[i] = 1.0;
        else if (s->u[i] > s->u_max[i]) s->u[i] = s->u_max[i], s->clipped[i] = 1.0;
        s->n_clipped += s->clipped[i] != 0.0;
    }
    core_log(m, STATUS_WARNING, "logStatusWarning",
             "%s[%d] = %g is not finite: u, v, phi_hat keep their last finite values and the next doStep is "
             "discarded (theta is left as it was).", BAD_NAMES[s->bad], s->bad_index + 1, s->bad_value);
}


/* The first non-finite entry of a[0..N_IN) as (what, channel, value) in s; 1 if there is one. */
static int find_bad(ModelState *s, const double *a, int what)
{
    int i;
    for (i = 0; i < N_IN; i++)
        if (!isfinite(a[i])) {
            s->bad = what;
            s->bad_index = i;
            s->bad_value = a[i];
            return 1;
        }
    return 0;
}

/* Forward pass, control law, map and limits at the current inputs and θ̂ (lb_step_actuated before the update).
 * A non-finite value on the way keeps the last finite outputs (module comment) and sets s->bad. */
void ctl_evaluate(ModelInstance *m)
{
    ModelState *s = &m->s;
    double xm[N_IN], held[4][N_IN];
    int i;
    memcpy(held[0], s->u, sizeof(s->u));
    memcpy(held[1], s->v, sizeof(s->v));
    memcpy(held[2], s->phi_hat, sizeof(s->phi_hat));
    memcpy(held[3], s->clipped, sizeof(s->clipped));
    s->bad = BAD_NONE;
    s->evaluated = 1;
    for (i = 0; i < N_IN; i++) xm[i] = s->state_scale[i] * s->x[i] + s->state_offset[i];
    if (find_bad(s, s->x, BAD_X) || find_bad(s, s->xd, BAD_XD) || find_bad(s, s->xd_dot, BAD_XD_DOT)
        || find_bad(s, xm, BAD_XM)) {
        hold(m, held);
        return;
    }
    net_forward(xm, s->theta, s->rstate, s->work, s->phi_hat);
    for (i = 0; i < N_IN; i++) s->e[i] = xm[i] - s->xd[i];
    for (i = 0; i < N_IN; i++)
        s->v[i] = -s->phi_hat[i] - s->k_e * s->e[i] - s->k_s * sign(s->e[i]) + s->xd_dot[i];
    map_input(s);
    s->n_clipped = 0;
    for (i = 0; i < N_IN; i++) {
        /* Strictly outside only (a NaN fails both tests: it is caught below, never passed on). */
        const int low = s->u[i] < s->u_min[i], high = s->u[i] > s->u_max[i];
        if (low) s->u[i] = s->u_min[i];
        else if (high) s->u[i] = s->u_max[i];
        s->clipped[i] = low || high ? 1.0 : 0.0;
        s->n_clipped += low || high;
    }
    if (find_bad(s, s->e, BAD_E) || find_bad(s, s->phi_hat, BAD_PHI_HAT) || find_bad(s, s->v, BAD_V)
        || find_bad(s, s->u, BAD_U))
        hold(m, held);
}

Status core_do_step(ModelInstance *m, double t, double h)
{
    ModelState *s = &m->s;
    if (!core_check_mode(m, MODE_STEP, "doStep")) return STATUS_ERROR;
    if (!(fabs(h - DESIGN_STEP) <= 1e-9 * DESIGN_STEP)) {
        core_log(m, STATUS_ERROR, "logStatusError",
                 "doStep: communication step size %.17g differs from the design step %.17g of this controller "
                 "(re-export it for another step).", h, DESIGN_STEP);
        return STATUS_ERROR;
    }
    if (!s->evaluated) ctl_evaluate(m);
    if (s->bad) {
        core_log(m, STATUS_DISCARD, "logStatusDiscard",
                 "doStep at t = %g: %s[%d] = %g is not finite; the step is discarded, theta and the outputs are "
                 "left as they were (set finite inputs and repeat the step).", t, BAD_NAMES[s->bad],
                 s->bad_index + 1, s->bad_value);
        return STATUS_DISCARD;
    }
    /* freeze with a full B: every channel mixes into every u_j, so no update while any is clipped. */
    const int paused = s->adapt && s->freeze && s->n_clipped && MAP_MODE == MAP_FULL;
    if (s->adapt && !paused) {
        /* θ̂ ← (1 − hγc) θ̂ + hγ Φ̂'ᵀe, then onto the ball (lyapunov.py lb_update), without the clipped
         * channels' e_i under freeze. */
        double e[N_IN];
        int k;
        for (k = 0; k < N_IN; k++) e[k] = s->freeze && s->clipped[k] != 0.0 ? 0.0 : s->e[k];
        const double tg = net_backward(e, s->theta, s->rstate, s->work, s->g);
        const double hg = DESIGN_STEP * s->gamma;
        const double n2 = s->theta_n2;
        const double c = n2 >= s->theta_bar * s->theta_bar && tg > 0.0 ? tg / n2 : 0.0;
        int i;
        memcpy(s->theta_prev, s->theta, sizeof(s->theta));
        if (c != 0.0) scale(s->theta, 1.0 - hg * c);
#if NET_SPARSE
        net_add_sparse(hg, s->theta, s->work);
        (void)i;
#else
        for (i = 0; i < N_PARAMS; i++) s->theta[i] += hg * s->g[i];
#endif
        if (!rescale_to_ball(s)) {
            memcpy(s->theta, s->theta_prev, sizeof(s->theta));
            core_log(m, STATUS_DISCARD, "logStatusDiscard",
                     "doStep at t = %g: the update of theta overflowed (|theta|^2 not finite; the inputs are too "
                     "large); the step is discarded, theta is left as it was.", t);
            return STATUS_DISCARD;
        }
    }
    /* (the projection touches theta only: done before the recurrent state is carried, which a discard keeps) */
#if NET_RECURRENT
    net_commit(s->rstate, s->work);
#endif
    if (paused) s->theta_norm = sqrt(s->theta_n2);      /* as lb_step_actuated returns it */
    s->evaluated = 0;
    s->time = t + h;
    s->last_successful_time = s->time;
    return STATUS_OK;
}

Status ctl_check_gains(ModelInstance *m)
{
    const ModelState *s = &m->s;
    int i;
    if (!(s->k_e > 0 && s->k_s >= 0 && s->gamma > 0 && s->theta_bar > 0)) {
        core_log(m, STATUS_ERROR, "logStatusError",
                 "gains k_e = %g, gamma = %g, theta_bar = %g must be > 0 and k_s = %g >= 0.", s->k_e, s->gamma,
                 s->theta_bar, s->k_s);
        return STATUS_ERROR;
    }
    for (i = 0; i < N_IN; i++)
        if (!(s->u_min[i] <= s->u_max[i]) || !isfinite(s->input_scale[i]) || s->input_scale[i] == 0.0
            || !isfinite(s->input_offset[i]) || !isfinite(s->state_scale[i]) || !isfinite(s->state_offset[i])) {
            core_log(m, STATUS_ERROR, "logStatusError",
                     "channel %d: need u_min <= u_max (%g, %g), a finite non-zero input_scale (%g) and finite "
                     "input_offset, state_scale, state_offset (%g, %g, %g).", i + 1, s->u_min[i], s->u_max[i],
                     s->input_scale[i], s->input_offset[i], s->state_scale[i], s->state_offset[i]);
            return STATUS_ERROR;
        }
    return STATUS_OK;
}

Status core_validate(ModelInstance *m) { return ctl_check_gains(m); }
