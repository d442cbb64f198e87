/*
 * The network kernels the law (controller.c) calls, one implementation per
 * network kind (kan.c, dnn.c, lstm.c): C ports of the Python kernels
 * (lbkan_fmu/networks/kan_kernels.py, dnn_kernels.py, lstm_kernels.py) that
 * perform the same floating-point operations in the same order, so that
 * the exported FMU and the Python controller agree to the last bit wherever
 * the Python kernels are not compiled with reassociation.
 *
 * model_config.h says which optional kernels the network has: NET_SPARSE
 * (the update is added from work, no dense g: the KAN) and NET_RECURRENT
 * (state carried between steps: the LSTM).
 */
#ifndef LBKAN_NET_H
#define LBKAN_NET_H

/* phi = Φ̂(x, θ; state); fills work for the calls below. */
void net_forward(const double *x, const double *theta, const double *state, double *work, double *phi);

/* Back-propagate e at the point of the last net_forward; return θᵀ Φ̂'ᵀ e.
 * Without NET_SPARSE it also fills g = Φ̂'ᵀ e. */
double net_backward(const double *e, const double *theta, const double *state, double *work, double *g);

#if NET_SPARSE
/* θ += α Φ̂'ᵀ e after net_backward, touching only the non-zeros. */
void net_add_sparse(double alpha, double *theta, const double *work);
#endif

#if NET_RECURRENT
/* Carry recurrent state to the next step. */
void net_commit(double *state, const double *work);
#endif

/* aᵀb in the order of the Python kernels' reassociated dot (controller.c). */
double net_dot(const double *a, const double *b, int n);

#endif
