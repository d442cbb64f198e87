"""Step-response metrics (cosim/analysis/step_response.py) against python-control's ``step_info``.

A second-order step response from ``control.step_response``, shifted to a step time, raised from
the level before the step to the level after it (up and down), gives ``step_info``'s rise time,
settling time and overshoot of the same system on the same grid; the overshoot is also the
closed form ``100 exp(−ζπ/√(1−ζ²))`` to the grid's resolution.  The run's summary carries the
metrics of its own recorded series, the same whether the run streamed to disk in chunks or not.
"""

from __future__ import annotations

import json
import math

import control
import numpy as np
import pytest

from cosim.loop.step_response import StepResponse, step_response_metrics, step_summary, tracker_for
from cosim.config import scenario as sc
from cosim.config.reference import ReferenceConfig
from cosim.storage.names import jsonable

WN, ZETA = 2.0, 0.3
T = np.linspace(0.0, 10.0, 2001)         # 5 ms: the recording interval of these "runs"
T_STEP, OFFSET = 3.0, 0.25


def same(a, b) -> bool:
    """Equal as the summary writes them (NaN as null; floats by repr, so bit for bit)."""
    return json.dumps(jsonable(a)) == json.dumps(jsonable(b))


def second_order():
    g = control.tf([WN ** 2], [1.0, 2 * ZETA * WN, WN ** 2])
    return g, control.step_response(g, T).outputs


def series(levels_up, levels_down):
    """Three channels over [0, T_STEP + 10]: a step up at T_STEP (after an earlier one at 1 s), a step
    down at T_STEP, no step; the second-order response after T_STEP, a constant before."""
    _, y = second_order()
    pre = np.arange(0.0, T_STEP, T[1])
    t = np.concatenate([pre, T_STEP + T])
    x = np.zeros((t.size, 3))
    for i, (a, b) in enumerate((levels_up[-2:], levels_down)):
        before, after = OFFSET + a, OFFSET + b
        x[:, i] = np.concatenate([np.full(pre.size, before), before + (after - before) * y])
    x[:, 2] = OFFSET + np.sin(t)
    schedule = (((1.0, T_STEP), levels_up), ((T_STEP,), (levels_down[1],)), ((), ()))
    return t, x, schedule


def test_a_shifted_second_order_step_gives_step_info():
    g, _ = second_order()
    info = control.step_info(g, T=T)
    t, x, schedule = series((0.5, 2.5), (0.0, -0.75))        # up by 2.0 (after 0.5 at 1 s), down by 0.75
    up, down, none = step_response_metrics(t, x, schedule, OFFSET)
    assert none is None
    assert (up["step_time"], up["from"], up["to"]) == (T_STEP, OFFSET + 0.5, OFFSET + 2.5)
    assert (down["from"], down["to"]) == (OFFSET, OFFSET - 0.75)
    for m in (up, down):
        assert m["rise_time"] == pytest.approx(info["RiseTime"], rel=1e-12)
        assert m["settling_time"] == pytest.approx(info["SettlingTime"], rel=1e-12)
        assert m["overshoot"] == pytest.approx(info["Overshoot"], rel=1e-9)
    closed = 100 * math.exp(-ZETA * math.pi / math.sqrt(1 - ZETA ** 2))
    assert up["overshoot"] == pytest.approx(closed, abs=0.05)
    assert up["settling_time"] > up["rise_time"] > 0


def test_fed_in_chunks_it_is_the_whole_series():
    t, x, schedule = series((0.5, 2.5), (0.0, -0.75))
    whole = step_response_metrics(t, x, schedule, OFFSET)
    rng = np.random.default_rng(0)
    cuts = np.sort(rng.choice(np.arange(1, t.size), 12, replace=False))
    cuts = np.concatenate([cuts, [t.size - 1, 600, 601]])        # a piece of one row, pieces around the step
    tracker = StepResponse(schedule, OFFSET)
    for a, b in zip(np.r_[0, np.sort(cuts)], np.r_[np.sort(cuts), t.size]):
        tracker.feed(t[a:b], x[a:b])
    assert same(tracker.result(), whole)


def test_undefined_figures_are_nan_and_the_worst_channel_is_summarised():
    t, x, schedule = series((0.5, 2.5), (0.0, -0.75))
    _, y = second_order()
    for end in (1.0, 1.2):      # the run ends inside the band for a moment (settled, as step_info says), or out
        cut = t <= T_STEP + end
        up, down, _ = step_response_metrics(t[cut], x[cut], schedule, OFFSET)
        info = control.step_info(y[T <= end], T[T <= end], yfinal=1.0)
        assert np.allclose([up["rise_time"], up["settling_time"]], [info["RiseTime"], info["SettlingTime"]],
                           rtol=1e-12, equal_nan=True)
    assert math.isnan(up["settling_time"]) and up["rise_time"] > 0
    early = step_response_metrics(t[t <= T_STEP + 0.6], x[t <= T_STEP + 0.6], schedule, OFFSET)[0]
    assert math.isnan(early["rise_time"])          # 90 % not reached (step_info raises IndexError)
    late = (((20.0,), (1.0,)), ((), ()), ((), ()))          # a step after the last sample
    (m, *_) = step_response_metrics(t, x, late)
    assert all(math.isnan(m[k]) for k in ("rise_time", "settling_time", "overshoot"))
    tracker = StepResponse(schedule, OFFSET)
    tracker.feed(t, x)
    s = step_summary(tracker)
    assert s["overshoot"] == max(p["overshoot"] for p in s["step_response"] if p)
    short = StepResponse(schedule, OFFSET)
    short.feed(t[t <= T_STEP + 1.2], x[t <= T_STEP + 1.2])
    assert math.isnan(step_summary(short)["settling_time"])
    assert step_summary(None) == {"step_response": None, "rise_time": None, "settling_time": None,
                                  "overshoot": None}


def test_a_sinusoid_reference_has_no_step_metrics(tmp_path):
    from cosim.run.runner import run_folder

    assert tracker_for(ReferenceConfig(), 4) is None
    summary = run_folder(sc.Scenario().replace(run__duration=0.05), 0, tmp_path / "r")
    doc = json.loads((tmp_path / "r" / "summary.json").read_text())
    assert summary["step_response"] is None
    assert {k: doc[k] for k in ("step_response", "rise_time", "settling_time", "overshoot")} == \
        dict.fromkeys(("step_response", "rise_time", "settling_time", "overshoot"))
    assert doc["control_effort"] > 0 and doc["steady_error"] is None      # steady_from 10 s > 0.05 s


def test_the_summary_has_the_metrics_of_the_recorded_series_streamed_or_not(tmp_path, monkeypatch):
    # The step schedule of [reference] (h3's step_schedule) stood in for: the metrics are those of the
    # run's own recorded x against that schedule, from the rows as they are flushed chunk by chunk.
    schedule = (((0.5, 2.0), (0.4, 1.0)), ((), ()), ((1.0,), (-0.5,)), ((), ()))
    monkeypatch.setattr(ReferenceConfig, "step_schedule", lambda self, n: schedule, raising=False)
    from cosim.run.runner import execute, run_folder
    from cosim.storage.run_folder import read_npz

    scen = sc.Scenario().replace(run__duration=70.0, run__record_every=7)      # > one chunk of 2^16 steps
    streamed = run_folder(scen, 1, tmp_path / "r")
    memory, rec, *_ = execute(scen, 1)
    assert streamed["loop"] == memory["loop"] == "fused"
    ts = read_npz(tmp_path / "r" / "timeseries.npz")
    want = step_response_metrics(ts["t"], ts["x"], schedule)
    assert want[1] is None and want[3] is None and want[0]["step_time"] == 2.0
    assert same(streamed["step_response"], want) and same(memory["step_response"], want)
    assert same(json.loads((tmp_path / "r" / "summary.json").read_text())["step_response"], want)
    assert streamed["overshoot"] == max(want[0]["overshoot"], want[2]["overshoot"])
