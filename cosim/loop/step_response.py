"""Step-response metrics of a run whose reference is a step: rise time, settling time, overshoot.

Per state channel ``i`` with a step (``[reference] kind = "step"``), after the channel's *last*
step at ``T`` from the level before it, ``a`` (the previous level, or the offset before the first
step), to the level after it, ``b``, with ``Δ = b − a`` and ``y(τ) = x_i(T + τ) − a`` over the
recorded samples ``t ≥ T`` (``τ = t − T``), the definitions of ``control.step_info`` with the
final value ``Δ`` (the commanded level, not where the response ends up):

- ``rise_time``: ``τ`` of the first sample with ``sgn(Δ) (y − 0.9 Δ) ≥ 0`` minus ``τ`` of the
  first with ``sgn(Δ) (y − 0.1 Δ) ≥ 0`` (10–90 %); NaN when 90 % is never reached;
- ``settling_time``: ``τ`` of the sample after the last one with ``|y/Δ − 1| ≥ 0.02`` (``τ`` of the
  first sample when none is); NaN when the last sample is still outside the 2 % band;
- ``overshoot``: ``100 |(|max sgn(Δ) y| − |Δ|) / Δ|`` % when positive, else 0.

The resolution is the recording interval (``[run] record_every`` steps): the times are those of
the recorded samples.  :class:`StepResponse` takes the samples chunk by chunk as the Recorder
flushes them (so a streamed run needs no second pass over its file) and gives the same numbers
as :func:`step_response_metrics` on the whole series.
"""

from __future__ import annotations

import math

import numpy as np

#: ``control.step_info``'s thresholds: the rise between 10 % and 90 %, settled within 2 %.
RISE_LOW, RISE_HIGH, SETTLING = 0.1, 0.9, 0.02
#: The summary's worst-channel figures (:func:`step_summary`).
FIGURES = ("rise_time", "settling_time", "overshoot")


class _Channel:
    """One channel's running figures after its last step (see the module's definitions)."""

    def __init__(self, i: int, t_step: float, before: float, after: float):
        self.i, self.t_step, self.before, self.after = i, t_step, before, after
        self.delta = after - before
        self.sign = float(np.sign(self.delta))
        self.t_low = self.t_high = self.settled = math.nan
        self.peak = -math.inf

    def feed(self, t: np.ndarray, x: np.ndarray) -> None:
        mask = t >= self.t_step
        if not mask.any():
            return
        tau = t[mask] - self.t_step
        y = x[mask, self.i] - self.before
        d, s = self.delta, self.sign
        if math.isnan(self.t_low):
            self.t_low = _first(tau, s * (y - RISE_LOW * d) >= 0)
        if math.isnan(self.t_high):
            self.t_high = _first(tau, s * (y - RISE_HIGH * d) >= 0)
        outside = np.nonzero(np.abs(y / d - 1) >= SETTLING)[0]
        if outside.size:
            j = outside[-1] + 1
            self.settled = float(tau[j]) if j < tau.size else math.nan
        elif math.isnan(self.settled):
            self.settled = float(tau[0])
        self.peak = max(self.peak, float((s * y).max()))

    def result(self) -> dict:
        over = math.nan
        if self.peak > -math.inf:
            dy = abs(self.peak) - abs(self.delta)
            over = abs(100.0 * dy / self.delta) if dy > 0 else 0.0
        return {"step_time": self.t_step, "from": self.before, "to": self.after,
                "rise_time": self.t_high - self.t_low, "settling_time": self.settled, "overshoot": over}


def _first(tau: np.ndarray, hit: np.ndarray) -> float:
    idx = np.nonzero(hit)[0]
    return float(tau[idx[0]]) if idx.size else math.nan


class StepResponse:
    """The step-response metrics of the channels with a step, fed the recorded samples in order.

    Parameters
    ----------
    schedule : sequence of (times, levels) per channel
        ``ReferenceConfig.step_schedule(n)``: per channel the step times (s, as the run's ``t``)
        and the level after each; a channel without times has no step (its entry is None).
    offset : float
        Added to every level (``[reference] offset``), and the level before the first step.
    """

    def __init__(self, schedule, offset: float = 0.0):
        self.channels: list = []
        for i, (times, levels) in enumerate(schedule):
            if len(times) == 0 or (len(levels) > 1 and levels[-1] == levels[-2]) or \
                    (len(levels) == 1 and levels[0] == 0.0):
                self.channels.append(None)      # no step, or a "step" to the level it was at
                continue
            before = offset + (levels[-2] if len(levels) > 1 else 0.0)
            self.channels.append(_Channel(i, float(times[-1]), before, offset + levels[-1]))

    def feed(self, t, x) -> None:
        """The next recorded samples: ``t`` (R,), ``x`` (R, n)."""
        t, x = np.asarray(t, dtype=float), np.asarray(x, dtype=float)
        if t.size:
            for c in self.channels:
                if c is not None:
                    c.feed(t, x)

    def result(self) -> list:
        """Per channel a dict (``step_time``, ``from``, ``to``, ``rise_time``, ``settling_time``,
        ``overshoot`` in %; NaN where undefined) or None (no step)."""
        return [None if c is None else c.result() for c in self.channels]


def step_response_metrics(t, x, schedule, offset: float = 0.0) -> list:
    """:meth:`StepResponse.result` of the whole recorded series ``t`` (R,), ``x`` (R, n)."""
    tracker = StepResponse(schedule, offset)
    tracker.feed(t, x)
    return tracker.result()


def tracker_for(reference_config, n: int):
    """A :class:`StepResponse` for a step reference (``step_schedule(n)`` with a step), else None."""
    schedule_of = getattr(reference_config, "step_schedule", None)
    schedule = schedule_of(n) if schedule_of is not None else ()
    if not any(len(times) for times, _ in schedule):
        return None
    return StepResponse(schedule, float(getattr(reference_config, "offset", 0.0)))


def step_summary(tracker) -> dict:
    """The summary's keys: ``step_response`` (the per-channel list, None without a step reference)
    and the worst channel's ``rise_time``, ``settling_time``, ``overshoot`` (the largest; NaN when
    a channel's is undefined, None without a step reference)."""
    if tracker is None:
        return {"step_response": None, **dict.fromkeys(FIGURES)}
    per = tracker.result()
    stepped = [p for p in per if p is not None]
    worst = {}
    for key in FIGURES:
        vals = [p[key] for p in stepped]
        worst[key] = math.nan if not vals or any(math.isnan(v) for v in vals) else max(vals)
    return {"step_response": per, **worst}
