/*
 * KAN kernels (SPEC §3): a C port of lbkan_fmu/networks/kan_kernels.py and
 * bspline.py's local_basis, same work layout and same order of operations.
 *
 * model_config.h supplies the architecture: KAN_L layers, widths KAN_WIDTHS
 * (n_1 ... n_{L+1}), grid size KAN_G, spline degree KAN_K, per-layer grid
 * start KAN_GRID_LO and knot spacing KAN_GRID_H, and the offsets of the work
 * array (KAN_CACHE: feature cache; activations; deltas at KAN_DELTA).
 */
#include <math.h>

#include "../common/model_config.h"
#include "net.h"

#define K KAN_K
#define G KAN_G
#define M (KAN_G + KAN_K)
#define M1 (M + 1)
#define SLOT (3 + 2 * (K + 1))   /* per node: span start, b, b', B_0..B_k, B'_0..B'_k */

static const int W[KAN_L + 1] = { KAN_WIDTHS };
static const double LO[KAN_L] = { KAN_GRID_LO };
static const double HH[KAN_L] = { KAN_GRID_H };

static void silu(double x, double *b, double *db)
{
    const double sig = 1.0 / (1.0 + exp(-x));
    *b = x * sig;
    *db = sig * (1.0 + x * (1.0 - sig));
}

/* The k + 1 bases that can be non-zero at x and their derivatives into
 * buf[0..k] and buf[k+1..2k+1]; returns the index of the first (bspline.py). */
static int local_basis(double x, double lo, double h, double *buf)
{
    const double z = (x - lo) / h + K;
    int mu, first, shift, r, j, src;
    double s;
    if (!(z >= 0.0 && z < G + 2 * K)) {
        for (r = 0; r < K + 1; r++) {
            buf[r] = 0.0;
            buf[K + 1 + r] = 0.0;
        }
        return 0;
    }
    mu = (int)floor(z);
    s = z - mu;
    first = mu - K;
    if (K == 3 && first >= 0 && mu < M) {
        const double r_ = 1.0 - s, s2 = s * s, ih = 1.0 / h;
        buf[0] = r_ * r_ * r_ / 6.0;
        buf[1] = (3.0 * s2 * s - 6.0 * s2 + 4.0) / 6.0;
        buf[2] = (-3.0 * s2 * s + 3.0 * s2 + 3.0 * s + 1.0) / 6.0;
        buf[3] = s2 * s / 6.0;
        buf[K + 1 + 0] = -0.5 * r_ * r_ * ih;
        buf[K + 1 + 1] = (1.5 * s2 - 2.0 * s) * ih;
        buf[K + 1 + 2] = (-1.5 * s2 + s + 0.5) * ih;
        buf[K + 1 + 3] = 0.5 * s2 * ih;
        return first;
    }
    buf[0] = 1.0;
    for (j = 1; j < K + 1; j++) {
        double saved = 0.0;
        const double inv_j = 1.0 / j;
        if (j == K)
            for (r = 0; r < K; r++) buf[K + 1 + r] = buf[r];
        for (r = 0; r < j; r++) {
            const double temp = buf[r] * inv_j;
            buf[r] = saved + (r + 1 - s) * temp;
            saved = (s + j - r - 1) * temp;
        }
        buf[j] = saved;
    }
    if (K == 0) {
        buf[K + 1] = 0.0;
    } else {
        double prev = 0.0;
        for (r = 0; r < K + 1; r++) {
            const double cur = r < K ? buf[K + 1 + r] : 0.0;
            buf[K + 1 + r] = (prev - cur) / h;
            prev = cur;
        }
    }
    shift = first < 0 ? -first : (M - 1 - K - first < 0 ? M - 1 - K - first : 0);
    if (shift > 0) {
        for (r = 0; r < K + 1; r++) {
            src = r + shift;
            buf[r] = src <= K ? buf[src] : 0.0;
            buf[K + 1 + r] = src <= K ? buf[K + 1 + src] : 0.0;
        }
    } else if (shift < 0) {
        for (r = K; r >= 0; r--) {
            src = r + shift;
            buf[r] = src >= 0 ? buf[src] : 0.0;
            buf[K + 1 + r] = src >= 0 ? buf[K + 1 + src] : 0.0;
        }
    }
    return first + shift;
}

void net_forward(const double *restrict x, const double *restrict theta, const double *restrict state,
                 double *restrict work, double *restrict phi)
{
    int act = KAN_CACHE, cache = 0, toff = 0, l, i, j, r;
    double acc[KAN_WIDEST];
    (void)state;
    for (i = 0; i < W[0]; i++) work[act + i] = x[i];
    for (l = 0; l < KAN_L; l++) {
        const int n_in = W[l], n_out = W[l + 1], a_out = act + n_in;
        for (i = 0; i < n_in; i++) {
            const int c = cache + i * SLOT;
            const double eta = work[act + i];
            double b, db;
            silu(eta, &b, &db);
            work[c] = (double)local_basis(eta, LO[l], HH[l], work + c + 3);
            work[c + 1] = b;
            work[c + 2] = db;
        }
        /* A local accumulator (same additions in the same order as the Python
         * kernel's work[a_out + j] +=) stays in registers. */
        for (j = 0; j < n_out; j++) acc[j] = 0.0;
        for (i = 0; i < n_in; i++) {
            const int c = cache + i * SLOT, base = toff + i * M1 * n_out;
            const int col = base + (1 + (int)work[c]) * n_out;
            const double b = work[c + 1];
            for (j = 0; j < n_out; j++) acc[j] += theta[base + j] * b;
            for (r = 0; r < K + 1; r++) {
                const double v = work[c + 3 + r];
                const int cr = col + r * n_out;
                for (j = 0; j < n_out; j++) acc[j] += theta[cr + j] * v;
            }
        }
        for (j = 0; j < n_out; j++) work[a_out + j] = acc[j];
        cache += n_in * SLOT;
        act += n_in;
        toff += n_in * M1 * n_out;
    }
    for (j = 0; j < W[KAN_L]; j++) phi[j] = work[act + j];
}

/* The deltas δ_l = Ξ_lᵀ δ_{l+1} into work; θᵀ Φ̂'ᵀ e without a dense vector. */
double net_backward(const double *restrict e, const double *restrict theta, const double *restrict state,
                    double *restrict work, double *restrict g)
{
    int toff = 0, a_off = 0, c_off = 0, l, i, j, r, d_out;
    double tg = 0.0;
    (void)state; (void)g;
    for (l = 0; l < KAN_L - 1; l++) {
        toff += W[l] * M1 * W[l + 1];
        a_off += W[l];
        c_off += W[l] * SLOT;
    }
    d_out = KAN_DELTA + a_off + W[KAN_L - 1];
    for (j = 0; j < W[KAN_L]; j++) work[d_out + j] = e[j];
    for (l = KAN_L - 1; l >= 0; l--) {
        const int n_in = W[l], n_out = W[l + 1], d_in = KAN_DELTA + a_off;
        for (i = 0; i < n_in; i++) {
            const int c = c_off + i * SLOT, base = toff + i * M1 * n_out;
            const int col0 = base + (1 + (int)work[c]) * n_out;
            double s = 0.0, acc;
            for (j = 0; j < n_out; j++) s += theta[base + j] * work[d_out + j];
            acc = s * work[c + 2];
            tg += s * work[c + 1];
            for (r = 0; r < K + 1; r++) {
                const int col = col0 + r * n_out;
                s = 0.0;
                for (j = 0; j < n_out; j++) s += theta[col + j] * work[d_out + j];
                acc += s * work[c + 4 + K + r];
                tg += s * work[c + 3 + r];
            }
            work[d_in + i] = acc;
        }
        if (l > 0) {
            d_out = d_in;
            toff -= W[l - 1] * M1 * W[l];
            a_off -= W[l - 1];
            c_off -= W[l - 1] * SLOT;
        }
    }
    return tg;
}

/* Block l of Φ̂'ᵀe is vec(δ_{l+1} X_lᵀ): only the SiLU and the k + 1 active
 * B-splines of each node are non-zero. */
void net_add_sparse(double alpha, double *restrict theta, const double *restrict work)
{
    int toff = 0, a_off = 0, c_off = 0, l, i, j, r;
    for (l = 0; l < KAN_L; l++) {
        const int n_in = W[l], n_out = W[l + 1], d_out = KAN_DELTA + a_off + n_in;
        for (i = 0; i < n_in; i++) {
            const int c = c_off + i * SLOT, base = toff + i * M1 * n_out;
            const int col0 = base + (1 + (int)work[c]) * n_out;
            const double b = alpha * work[c + 1];
            for (j = 0; j < n_out; j++) theta[base + j] += work[d_out + j] * b;
            for (r = 0; r < K + 1; r++) {
                const double v = alpha * work[c + 3 + r];
                const int col = col0 + r * n_out;
                for (j = 0; j < n_out; j++) theta[col + j] += work[d_out + j] * v;
            }
        }
        toff += n_in * M1 * n_out;
        a_off += n_in;
        c_off += n_in * SLOT;
    }
}
