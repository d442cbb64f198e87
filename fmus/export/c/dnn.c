/*
 * Lb-DNN kernels (SPEC §5): a C port of lbkan_fmu/networks/dnn_kernels.py,
 * same work layout and same order of operations.
 *
 * model_config.h supplies DNN_L weight matrices and the widths DNN_WIDTHS
 * (n_0 ... n_L); DNN_WIDEST is max n_j.
 */
#include <math.h>

#include "../common/model_config.h"
#include "net.h"

static const int W[DNN_L + 1] = { DNN_WIDTHS };

void net_forward(const double *x, const double *theta, const double *state, double *work, double *phi)
{
    int po = 0, toff = 0, j, c, r;
    (void)state;
    for (r = 0; r < W[0]; r++) work[r] = x[r];
    work[W[0]] = 1.0;
    for (j = 0; j < DNN_L; j++) {
        const int m = W[j] + 1, n_out = W[j + 1], pn = po + m;
        for (c = 0; c < n_out; c++) {
            const int base = toff + c * m;
            double acc = 0.0;
            for (r = 0; r < m; r++) acc += theta[base + r] * work[po + r];
            if (j < DNN_L - 1) work[pn + c] = tanh(acc);
            else phi[c] = acc;
        }
        if (j < DNN_L - 1) work[pn + n_out] = 1.0;
        po = pn;
        toff += m * n_out;
    }
}

double net_backward(const double *e, const double *theta, const double *state, double *work, double *g)
{
    int po = 0, toff = 0, j, c, r, d_out, d_in, tmp;
    (void)state;
    for (j = 0; j < DNN_L - 1; j++) {
        po += W[j] + 1;
        toff += (W[j] + 1) * W[j + 1];
    }
    d_out = po + W[DNN_L - 1] + 1;
    d_in = d_out + DNN_WIDEST;
    for (c = 0; c < W[DNN_L]; c++) work[d_out + c] = e[c];
    for (j = DNN_L - 1; j >= 0; j--) {
        const int n_in = W[j], n_out = W[j + 1], m = n_in + 1;
        if (j > 0)
            for (r = 0; r < n_in; r++) work[d_in + r] = 0.0;
        for (c = 0; c < n_out; c++) {
            const double d = work[d_out + c];
            const int base = toff + c * m;
            for (r = 0; r < m; r++) g[base + r] = work[po + r] * d;
            if (j > 0)
                for (r = 0; r < n_in; r++) work[d_in + r] += theta[base + r] * d;
        }
        if (j > 0) {
            for (r = 0; r < n_in; r++) {
                const double a = work[po + r];
                work[d_in + r] *= 1.0 - a * a;
            }
            tmp = d_out; d_out = d_in; d_in = tmp;
            po -= W[j - 1] + 1;
            toff -= (W[j - 1] + 1) * n_in;
        }
    }
    return net_dot(theta, g, N_PARAMS);
}
