/*
 * Lb-LSTM kernels (SPEC §5): a C port of lbkan_fmu/networks/lstm_kernels.py,
 * same work layout and same order of operations. model_config.h supplies
 * LSTM_N (state dimension) and LSTM_U (units); state = [ĥ; ĉ].
 */
#include <math.h>

#include "../common/model_config.h"
#include "net.h"

#define N LSTM_N
#define U LSTM_U
#define MZ (N + U + 1)          /* length of ζ = [x; ĥ; 1] */
#define GS (MZ * U)             /* size of one gate matrix */
#define HA 0                    /* [h; 1] */
#define CN (U + 1)              /* c */
#define ZT (2 * U + 1)          /* ζ */
#define KK (ZT + MZ)            /* k_f, k_i, k_o, k_c */
#define HO (4 * GS)             /* start of W_h in θ */

static double sigmoid(double z) { return 1.0 / (1.0 + exp(-z)); }

void net_forward(const double *x, const double *theta, const double *state, double *work, double *phi)
{
    int r, u, j;
    for (r = 0; r < N; r++) work[ZT + r] = x[r];
    for (u = 0; u < U; u++) work[ZT + N + u] = state[u];
    work[ZT + N + U] = 1.0;
    for (u = 0; u < U; u++) {
        const int bf = u * MZ;
        double zf = 0.0, zi = 0.0, zo = 0.0, zc = 0.0, f, i, o, cs, c_prev, c, tc, dc;
        for (r = 0; r < MZ; r++) {
            const double z = work[ZT + r];
            zf += theta[bf + r] * z;
            zi += theta[GS + bf + r] * z;
            zo += theta[2 * GS + bf + r] * z;
            zc += theta[3 * GS + bf + r] * z;
        }
        f = sigmoid(zf);
        i = sigmoid(zi);
        o = sigmoid(zo);
        cs = tanh(zc);
        c_prev = state[U + u];
        c = f * c_prev + i * cs;
        tc = tanh(c);
        work[HA + u] = o * tc;
        work[CN + u] = c;
        dc = o * (1.0 - tc * tc);
        work[KK + u] = dc * c_prev * f * (1.0 - f);
        work[KK + U + u] = dc * cs * i * (1.0 - i);
        work[KK + 2 * U + u] = tc * o * (1.0 - o);
        work[KK + 3 * U + u] = dc * i * (1.0 - cs * cs);
    }
    work[HA + U] = 1.0;
    for (j = 0; j < N; j++) {
        const int base = HO + j * (U + 1);
        double acc = 0.0;
        for (r = 0; r < U + 1; r++) acc += theta[base + r] * work[HA + r];
        phi[j] = acc;
    }
}

double net_backward(const double *e, const double *theta, const double *state, double *work, double *g)
{
    int j, r, u, q;
    (void)state;
    for (j = 0; j < N; j++) {
        const int base = HO + j * (U + 1);
        const double ej = e[j];
        for (r = 0; r < U + 1; r++) g[base + r] = work[HA + r] * ej;
    }
    for (u = 0; u < U; u++) {
        double dh = 0.0;
        for (j = 0; j < N; j++) dh += theta[HO + j * (U + 1) + u] * e[j];
        for (q = 0; q < 4; q++) {
            const double d = dh * work[KK + q * U + u];
            const int base = q * GS + u * MZ;
            for (r = 0; r < MZ; r++) g[base + r] = work[ZT + r] * d;
        }
    }
    return net_dot(theta, g, N_PARAMS);
}

void net_commit(double *state, const double *work)
{
    int u;
    for (u = 0; u < U; u++) {
        state[u] = work[u];
        state[U + u] = work[U + 1 + u];
    }
}
