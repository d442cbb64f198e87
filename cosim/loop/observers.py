"""Observers: everything that leaves the master loop goes through one of these.

An observer has ``observe(k, t, x, xd, u, sample)``, called once per step
with the sample at ``t_k`` (before the plant advances) and what the
controller declared after its step (a :class:`lbkan_fmu.protocol.Sample`);
the arrays may be reused afterwards, so an observer copies what it keeps; and
``finish(steps, status)`` after the loop.

:class:`Recorder` keeps decimated time series in arrays allocated up front
and accumulates the metrics over *every* sample (docs/method.md §6), left Riemann sums
(a second-order plant's, ``x = [q; q̇]``: ``e = q − qd``, ``f`` the lower half of the drift, and the
series ``r = ė + α e``)
over ``k = 0 … N−1``:

    rms_e = sqrt((1/T) Σ_k h ‖e_k‖²),   rms_f = sqrt((1/T) Σ_k h ‖f(x_k) − Φ̂_k‖²)

and the same over the steady window ``t_k − t_0 ≥ steady_from``; also, over every sample, the step
metrics of :func:`accumulate_step` (docs/guide/metrics.md): ``max |e_i|`` over the steady window, the
control effort ``∫‖u‖² dt ≈ h Σ_k ‖u_k‖²`` (``u_k`` held over step ``k``), the total variation
``Σ_{k≥1} |u_k,i − u_{k−1},i|`` of the applied input ``u`` it records, and the time in saturation
``h ×`` the steps the actuator limits clipped each input (the controller's ``counts``).
"""

from __future__ import annotations

import math

import numpy as np

from cosim.loop.record_kernels import (E2, E2_SS, F2, F2_SS, N_SS, THETA_MAX, TV, U2, U_LAST,  # noqa: F401
                                      RecorderArrays, accumulate_sample, first_marks, record_common, record_row)
from cosim.loop.recording import RecordingPlan, record_sizes
from plants.disturbance import disturbance_at


class Recorder:
    """Preallocated time series and metric sums for one run.

    Parameters
    ----------
    plan : RecordingPlan
        What to keep: sizes, strides, the steady window.
    drift : callable or None
        ``drift(x) -> f(x)`` of the plant, or None when the plant cannot tell
        (then ``rms_f`` is NaN and ``f`` is not recorded).
    sink : object, optional
        Where the rows go as the run goes (:class:`cosim.storage.chunks.ChunkWriter`:
        ``append(series, snapshots)``): the arrays then hold one chunk of
        ``plan.chunk_steps`` steps (rounded to a multiple of ``every``), flushed at
        each chunk boundary and at :meth:`finish`, so memory does not grow
        with the run.  Without one the whole run is kept in memory
        (:meth:`arrays`, :meth:`snapshots`).
    disturbance : plants.disturbance.DisturbanceParams, optional
        The run's ``d(t)``: recorded at the sample times as the series ``d`` (none without it).

    Attributes
    ----------
    companions : list
        Observers with ``arrays()`` whose series join this one's in
        ``timeseries.npz`` (:func:`cosim.run.runner.write_results`).
    """

    def __init__(self, plan: RecordingPlan, drift=None, sink=None, disturbance=None):
        n_steps, every, n, h = plan.n_steps, plan.every, plan.n, plan.h
        self.n_steps = int(n_steps)
        self.snapshot_every = int(plan.snapshot_every or n_steps)
        rows, snaps = record_sizes(n_steps, every, self.snapshot_every)
        self.sink = sink
        self.chunk_steps = max(1, plan.chunk_steps // every) * every if sink is not None else self.n_steps
        if sink is not None:     # one chunk's rows and snapshots (+1: a chunk need not start on one)
            rows = min(rows, self.chunk_steps // every)
            snaps = min(snaps, self.chunk_steps // self.snapshot_every + 3)
        #: First step, row and snapshot index the arrays hold (0 for a run kept in memory).
        self.k_base = self.row_base = self.snap_base = 0
        self.snap_t = np.full(snaps, np.nan)
        self.snap_theta = np.zeros((snaps, plan.n_params))
        self.snap_ranges = np.zeros((snaps, 2, plan.n_nodes))
        self.every = int(every)
        self.h = float(h)
        # A window starting after the last step holds no sample (its metrics are n/a); capped at
        # n_steps so that the step index stays a machine integer for the compiled loop.
        self.k_steady = min(max(0, math.ceil(plan.steady_from / h - 1e-9)), self.n_steps)
        self.drift = drift
        self.has_drift = drift is not None
        self.t = np.zeros(rows)
        #: A second-order plant's α (n_q,): e is then q − qd and r = ė + α e is kept too; empty for order 1.
        self.alpha = np.asarray(plan.alpha, dtype=float)
        #: n_q of a second-order plant, 0 for order 1 (read every step: an int, not ``alpha.size``).
        self.n_q = int(self.alpha.size)
        nq = self.n_q or n
        self.x, self.xd = np.zeros((rows, n)), np.zeros((rows, n))
        self.e, self.f, self.phi_hat = (np.zeros((rows, nq)) for _ in range(3))
        self.r = np.zeros((rows if self.n_q else 0, nq))
        self.u = np.zeros((rows, n if plan.n_u is None else plan.n_u))
        self.disturbance = disturbance
        # d's channels: n, or an order-2 FMU's n_q inputs (cosim.config.disturbance.channels)
        self.d = np.zeros((rows, disturbance.level.shape[0]) if disturbance is not None else (0, n))
        self.companions: list = []
        #: ``u -> what the plant got`` (``plants.protocol``: ``sent_inputs``), recorded as ``u``; None: ``u``.
        self.u_map = None
        self._flushed_snap_t = math.nan
        self.theta_norm = np.zeros(rows)
        self.acc = np.zeros(7)
        #: :func:`accumulate_step`'s per-channel figures: max |e_i| over the steady window, (TV, last u).
        self.e_peak = np.zeros(nq)
        self.u_var = np.zeros((2, self.u.shape[1]))
        #: The controller's clipped-sample counts (n_u + 1,) (:func:`lbkan_fmu.actuation_kernels.actuate`),
        #: read for the time in saturation; None without limits (no input is ever clipped).
        self.clip_counts = None
        #: Fed the recorded ``t`` and ``x`` as they are flushed (``feed(t, x)``; a step reference's
        #: :class:`cosim.loop.step_response.StepResponse`), or None.
        self.step_response = None
        self.steps = 0
        self.status = "running"

    @classmethod
    def for_cost(cls, n_steps: int, n: int, h: float, plant, controller) -> "Recorder":
        """A Recorder for a search candidate's ``J`` over ``n_steps``: one row and one snapshot kept, the
        sums ``acc`` that ``J = h · acc[F2]`` reads; ``plant``'s drift, ``controller``'s sample sizes."""
        sample = controller.sample
        return cls(RecordingPlan(n_steps, n_steps, n, h, n_steps * h, snapshot_every=n_steps,
                                 n_params=sample.theta.size, n_nodes=sample.node_ranges.shape[1],
                                 n_u=len(plant.input_names)), drift=plant.drift)

    def kernel_arrays(self) -> RecorderArrays:
        return RecorderArrays(self.every, self.k_steady, self.t, self.x, self.xd, self.u, self.e, self.f,
                              self.phi_hat, self.theta_norm, self.acc, self.e_peak, self.u_var,
                              self.snapshot_every, self.snap_t, self.snap_theta, self.snap_ranges, self.d,
                              self.r)

    def observe(self, k, t, x, xd, u, sample) -> None:
        if k - self.k_base >= self.chunk_steps:
            self.flush(k)
        nq = self.n_q
        if nq:      # second order: the position error, the filtered error, the lower half of the drift
            e = x[:nq] - xd[:nq]
            rf = (x[nq:] - xd[nq:]) + self.alpha * e
        else:
            e = x - xd
        e2 = float(np.dot(e, e))       # np.dot, not @: the same ddot, without matmul's overhead
        phi = sample.phi_hat
        if self.has_drift and phi is not None:
            f = self.drift(x)[nq:] if nq else self.drift(x)
            r = f - phi
            f2 = float(np.dot(r, r))
        else:
            f, f2 = None, math.nan
        tn = sample.theta_norm
        if self.u_map is not None:
            u = self.u_map(u)
        accumulate_sample(self.acc, self.e_peak, self.u_var, k, self.k_steady, e2, f2, tn, e, u)
        if k % self.snapshot_every == 0 or k == self.n_steps - 1:
            s = k // self.snapshot_every - self.snap_base if k % self.snapshot_every == 0 else self.snap_t.size - 1
            self.snap_t[s] = t
            if self.snap_theta.shape[1]:
                self.snap_theta[s] = sample.theta
            if self.snap_ranges.shape[2]:
                self.snap_ranges[s] = sample.node_ranges
        if k % self.every == 0:
            r = k // self.every - self.row_base
            self.t[r] = t
            self.x[r] = x
            self.xd[r] = xd
            self.u[r] = u
            self.e[r] = e
            if nq:
                self.r[r] = rf
            self.theta_norm[r] = tn
            if phi is not None:
                self.phi_hat[r] = phi
            if f is not None:
                self.f[r] = f
            if self.disturbance is not None:
                disturbance_at(self.disturbance, float(t), self.d[r])

    def finish(self, steps: int, status: str) -> None:
        self.steps = int(steps)
        self.status = status
        self.flush(self.steps)
        if self.sink is None and self.step_response is not None:
            self.step_response.feed(self.t[:self.rows], self.x[:self.rows])

    def flush(self, k_next: int) -> None:
        """Steps ``k_base … k_next − 1`` are done: hand their rows to the sink and start a chunk at ``k_next``.

        ``k_next`` is a multiple of ``every`` except at the end of the run.
        Without a sink, nothing (the arrays hold the whole run).
        """
        if self.sink is None or k_next < self.k_base:
            return
        rows = -(-k_next // self.every) - self.row_base
        kept = np.isfinite(self.snap_t)
        if kept.any():
            self._flushed_snap_t = float(self.snap_t[kept].max())
        series = _trim(self._series(), rows)
        if self.step_response is not None:
            self.step_response.feed(series["t"], series["x"])
        self.sink.append(series, _trim(self._snaps(kept), None))
        self.snap_t[:] = np.nan
        self.k_base = k_next
        self.row_base = k_next // self.every
        self.snap_base = k_next // self.snapshot_every

    def final_snapshot(self, t: float, sample) -> None:
        """θ̂ (and the node ranges) of ``sample`` at ``t``, the last sample of a run that ended before its
        last step (whose snapshot the loop takes only at the end time); nothing if ``t`` has one already."""
        if self.steps >= self.n_steps or not self.snap_theta.shape[1] or t == self.last_snapshot_t():
            return
        if self.sink is not None:       # the loop's snapshots are flushed: this one follows them
            snaps = {"t": np.array([t]), "theta": np.array(sample.theta, dtype=float)[None]}
            if self.snap_ranges.shape[2]:
                snaps["eta_min"], snaps["eta_max"] = (np.array(sample.node_ranges[i], dtype=float)[None]
                                                      for i in (0, 1))
            self.sink.append({}, snaps)
            self._flushed_snap_t = t
            return
        # The slot of the end time's snapshot, which a run ending early never fills.
        self.snap_t[-1] = t
        self.snap_theta[-1] = sample.theta
        if self.snap_ranges.shape[2]:
            self.snap_ranges[-1] = sample.node_ranges

    def last_snapshot_t(self) -> float:
        """The time of the last θ̂ snapshot taken (NaN: none)."""
        kept = self.snap_t[np.isfinite(self.snap_t)]
        return float(kept.max()) if kept.size else self._flushed_snap_t

    @property
    def rows(self) -> int:
        """Samples recorded so far."""
        return (self.steps + self.every - 1) // self.every

    def metrics(self) -> dict:
        n, acc = max(self.steps, 1), self.acc
        n_ss = acc[N_SS]
        rms = lambda s, m: math.sqrt(s / m) if m > 0 else math.nan
        return {
            "rms_e": rms(acc[E2], n),
            "rms_f": rms(acc[F2], n) if self.has_drift else math.nan,
            "rms_e_ss": rms(acc[E2_SS], n_ss),
            "rms_f_ss": rms(acc[F2_SS], n_ss) if self.has_drift else math.nan,
            "theta_norm_max": float(acc[THETA_MAX]),
            **self.step_metrics(),
        }

    def step_metrics(self) -> dict:
        """The sums of :func:`accumulate_step` and the time in saturation as the summary's figures.

        ``steady_error`` (max over the states; NaN when no sample is in the steady window) and
        ``steady_error_per_state``; ``control_effort = h Σ_k ‖u_k‖²``; ``u_variation`` (summed over
        the inputs) and ``u_variation_per_input``; ``saturation_time = h ×`` the samples with any
        input clipped and ``saturation_time_per_input`` (0 without limits).
        """
        n_u = self.u_var.shape[1]
        peak = self.e_peak.tolist() if self.acc[N_SS] > 0 else [math.nan] * self.e_peak.size
        counts = self.clip_counts if self.clip_counts is not None else np.zeros(n_u + 1, np.int64)
        return {
            "steady_error": max(peak) if peak else math.nan,
            "steady_error_per_state": peak,
            "control_effort": float(self.acc[U2]) * self.h,
            "u_variation": float(sum(self.u_var[TV].tolist())),
            "u_variation_per_input": self.u_var[TV].tolist(),
            "saturation_time": int(counts[n_u]) * self.h,
            "saturation_time_per_input": [int(c) * self.h for c in counts[:n_u]],
        }

    def _series(self) -> dict:
        out = {"t": self.t, "x": self.x, "xd": self.xd, "u": self.u, "e": self.e, "phi_hat": self.phi_hat,
               "theta_norm": self.theta_norm}
        if self.has_drift:
            out["f"] = self.f
        if self.n_q:
            out["r"] = self.r
        if self.disturbance is not None:
            out["d"] = self.d
        return out

    def _snaps(self, kept) -> dict:
        out = {"t": self.snap_t[kept], "theta": self.snap_theta[kept]}
        if self.snap_ranges.shape[2]:
            out["eta_min"] = self.snap_ranges[kept, 0]
            out["eta_max"] = self.snap_ranges[kept, 1]
        return out

    def arrays(self) -> dict:
        """The recorded samples (trimmed to what was reached), for ``timeseries.npz`` (a run kept in memory)."""
        return _trim(self._series(), self.rows)

    def snapshots(self) -> dict:
        """θ̂ snapshots taken so far (and the KAN node input ranges), for ``snapshots.npz``."""
        return self._snaps(np.isfinite(self.snap_t))


def _trim(arrays: dict, rows) -> dict:
    return {k: v[:rows] for k, v in arrays.items()}
