"""The compiled side of the :class:`cosim.loop.observers.Recorder`: its arrays as a record and the
kernels every loop calls to fill them (one definition each: the compiled loops call them compiled, the
Recorder interpreted).  The metric definitions are in :mod:`cosim.loop.observers`' docstring.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from lbkan_fmu.filtered_error import ALPHA
from lbkan_fmu.jit import inline_kernel, step_kernel


#: Slots of ``Recorder.acc``: sums of ‖e‖², ‖f−Φ̂‖², the same in the steady
#: window, the number of steady samples, max ‖θ̂‖ over all steps, and the sum of ‖u‖².
E2, F2, E2_SS, F2_SS, N_SS, THETA_MAX, U2 = range(7)
#: Rows of ``Recorder.u_var`` (2, n_u): the total variation of each input so far, and its last value.
TV, U_LAST = 0, 1


@inline_kernel
def accumulate(acc, k, k_steady, e2, f2, tn):
    """Add one sample's ``‖e‖²``, ``‖f − Φ̂‖²`` (NaN without a drift) and ``‖θ̂‖`` to the metric sums ``acc``.

    The one definition of the sums, for the compiled loops and (interpreted) the :class:`Recorder`.
    """
    acc[E2] += e2
    acc[F2] += f2
    if k >= k_steady:
        acc[E2_SS] += e2
        acc[F2_SS] += f2
        acc[N_SS] += 1
    if tn > acc[THETA_MAX]:
        acc[THETA_MAX] = tn




@inline_kernel
def accumulate_step(acc, e_peak, u_var, k, k_steady, e, u):
    """Add sample ``k``'s per-channel figures: ``e_peak[i] = max |e_i|`` over the steady window
    (``k ≥ k_steady``), ``acc[U2] += ‖u‖²`` (a plain sum over the inputs in order), and per input
    ``u_var[TV, i] += |u_i − u_var[U_LAST, i]|`` (from ``k = 1`` on), ``u_var[U_LAST, i] = u_i``.

    The one definition, for the compiled loops and (interpreted) the :class:`Recorder`: per
    channel the same IEEE operations in the same order, so every loop gives the same numbers bit
    for bit from the same samples.  ``e`` (n,) is ``x − xd``, ``u`` (n_u,) the applied input the
    Recorder records.  A NaN ``e_i`` leaves ``e_peak[i]`` as it was.
    """
    if k >= k_steady:
        for i in range(e.shape[0]):
            a = abs(e[i])
            if a > e_peak[i]:
                e_peak[i] = a
    s = 0.0
    for i in range(u.shape[0]):
        s += u[i] * u[i]
        if k > 0:
            u_var[TV, i] += abs(u[i] - u_var[U_LAST, i])
        u_var[U_LAST, i] = u[i]
    acc[U2] += s




@step_kernel
def accumulate_sample(acc, e_peak, u_var, k, k_steady, e2, f2, tn, e, u):
    """:func:`accumulate` then :func:`accumulate_step`: the :class:`Recorder`'s sums of one sample.

    Why compiled: the generic master's Recorder calls it every step, and one dispatch to machine
    code costs a third of what interpreting the two kernels' per-channel loops does.  The same
    kernels as the compiled loops inline, so the sums are the same doubles.  Without reference
    counts (:data:`lbkan_fmu.jit.step_kernel`: it makes no arrays), the call takes its five arrays
    as they are, where a counted one wraps each in a new meminfo (a malloc and a free): the generic
    master step went from 113,891 to 112,128 instructions (callgrind, 3000 steps minus 1000).
    """
    accumulate(acc, k, k_steady, e2, f2, tn)
    accumulate_step(acc, e_peak, u_var, k, k_steady, e, u)


@inline_kernel
def first_marks(rec, k_begin, marks):
    """``marks = [next row's step, next snapshot's step]`` from ``k_begin`` on, for :func:`record_common`."""
    marks[0] = -(-k_begin // rec.every) * rec.every
    marks[1] = -(-k_begin // rec.snapshot_every) * rec.snapshot_every


@inline_kernel
def record_common(rec, marks, k, t, n_steps, row_base, snap_base, e2, f2, tn, theta, ranges):
    """A compiled loop's sample ``k`` into ``rec`` (:class:`RecorderArrays`): the metric sums, the θ̂
    snapshot when one is due, and ``t``, ``‖θ̂‖`` of a row when one is due; return the row (-1: none).

    The steps of the next row and snapshot are counted up in ``marks``
    (:func:`first_marks`) instead of two integer divisions a step; the caller
    writes the row's state columns, which differ between loops.
    """
    accumulate(rec.acc, k, rec.k_steady, e2, f2, tn)
    if k == marks[1] or k == n_steps - 1:
        if k == marks[1]:
            s = k // rec.snapshot_every - snap_base
            marks[1] += rec.snapshot_every
        else:
            s = rec.snap_t.shape[0] - 1
        rec.snap_t[s] = t
        # Element loops, not slice copies: no shape checks with their error paths in the loop's code.
        for i in range(theta.shape[0]):
            rec.snap_theta[s, i] = theta[i]
        for i in range(ranges.shape[0]):
            for q in range(ranges.shape[1]):
                rec.snap_ranges[s, i, q] = ranges[i, q]
    if k != marks[0]:
        return -1
    marks[0] += rec.every
    r = k // rec.every - row_base
    rec.t[r] = t
    rec.theta_norm[r] = tn
    return r


@inline_kernel
def record_row(rec, r, x, xd, e, phi):
    """Row ``r`` of a compiled loop's state columns every loop has: ``x``, ``xd``, ``e``, ``Φ̂`` (n,)."""
    for i in range(x.shape[0]):
        rec.x[r, i] = x[i]
        rec.xd[r, i] = xd[i]
        rec.e[r, i] = e[i]
        rec.phi_hat[r, i] = phi[i]


@inline_kernel
def record_row2(rec, r, x, xd, er, phi, gains):
    """Row ``r`` of a second-order run: ``x``, ``xd`` (2 n_q), ``e = q − qd`` (``er``), ``Φ̂`` and the true
    ``r = (q̇ − q̇d) + α e`` (n_q), in the Recorder's operations (``α``: the law's ``gains[ALPHA:]``,
    :mod:`lbkan_fmu.filtered_error`)."""
    nq = phi.shape[0]
    for i in range(x.shape[0]):
        rec.x[r, i] = x[i]
        rec.xd[r, i] = xd[i]
    for i in range(nq):
        rec.e[r, i] = er[i]
        rec.phi_hat[r, i] = phi[i]
        rec.r[r, i] = (x[nq + i] - xd[nq + i]) + gains[ALPHA + i] * er[i]


@inline_kernel
def record_rows(rec, r, second, x, xd, er, phi, gains):
    """Row ``r`` of a compiled loop: :func:`record_row2` for a second-order run (``second``), else
    :func:`record_row`."""
    if second:
        record_row2(rec, r, x, xd, er, phi, gains)
    else:
        record_row(rec, r, x, xd, er, phi)


class RecorderArrays(NamedTuple):
    """A :class:`Recorder`'s arrays and strides, as a compiled loop fills them (same meaning as there).

    ``every`` and ``k_steady`` (int); rows ``t``, ``theta_norm`` (R,) and
    ``x, xd, u, e, f, phi_hat`` (R, n); ``acc`` (7,); ``e_peak`` (n,) and ``u_var`` (2, n_u)
    (:func:`accumulate_step`); ``snapshot_every``;
    ``snap_t`` (S,), ``snap_theta`` (S, p), ``snap_ranges`` (S, 2, n_nodes);
    ``d`` (R, n) the disturbance ``d(t_k)`` (0 rows when the Recorder has none); ``r`` (R, n_q) a
    second-order plant's filtered error (0 rows for order 1, whose ``e``, ``f``, ``phi_hat`` are
    (R, n); order 2's are (R, n_q), n = 2 n_q).
    """

    every: int
    k_steady: int
    t: np.ndarray
    x: np.ndarray
    xd: np.ndarray
    u: np.ndarray
    e: np.ndarray
    f: np.ndarray
    phi_hat: np.ndarray
    theta_norm: np.ndarray
    acc: np.ndarray
    e_peak: np.ndarray
    u_var: np.ndarray
    snapshot_every: int
    snap_t: np.ndarray
    snap_theta: np.ndarray
    snap_ranges: np.ndarray
    d: np.ndarray
    r: np.ndarray
