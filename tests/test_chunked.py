"""The chunked writer: a run streamed to disk gives the very series the in-memory recorder keeps."""

import numpy as np
import pytest

from cosim.config import scenario as sc
from cosim.loop import stop
from cosim.loop.fused import try_fused
from cosim.loop.master import simulate
from cosim.loop.observers import Recorder
from cosim.loop.recording import RecordingPlan
from cosim.storage.chunks import ChunkWriter, check_space, estimate_bytes
from cosim.storage.names import SNAPSHOTS, TIMESERIES
from cosim.run.build import setup
from cosim.run.runner import execute, write_results
from lbkan_fmu.errors import ConfigError


def _recorder(scen, s, sink=None, chunk_steps=1 << 16):
    r = scen.run
    declared = s.controller.sample
    plan = RecordingPlan(r.n_steps, r.record_every, scen.plant.n, r.step, r.steady_from,
                         snapshot_every=max(1, round(r.snapshot_every / r.step)), n_params=declared.theta.size,
                         n_nodes=declared.node_ranges.shape[1], chunk_steps=chunk_steps)
    return Recorder(plan, drift=s.plant.drift, sink=sink)


def _load(path):
    with np.load(path, allow_pickle=False) as z:
        return {k: z[k] for k in z.files}


def _same(a: dict, b: dict):
    assert sorted(a) == sorted(b)
    for k in a:
        assert a[k].shape == b[k].shape, k
        np.testing.assert_array_equal(a[k], b[k], err_msg=k)


@pytest.mark.parametrize("loop", ["fused", "generic"])
@pytest.mark.parametrize("every,chunk", [(1, 97), (7, 333), (10, 500)])
def test_chunked_series_equal_the_in_memory_recorder(tmp_path, loop, every, chunk):
    scen = sc.Scenario().replace(run__duration=2.0, run__record_every=every, run__snapshot_every=0.25,
                                 run__steady_from=0.5)
    r = scen.run
    results = []
    for sink in (None, ChunkWriter(tmp_path)):
        s = setup(scen, 3)
        rec = _recorder(scen, s, sink, chunk)
        if loop == "fused":
            out = try_fused(s.plant, s.controller, s.reference, r.t0, r.step, r.n_steps, [rec], s.x0)
        else:
            out = simulate(s.plant, s.controller, s.reference, r.t0, r.step, r.n_steps, [rec], s.x0)
        assert out.status == "truncated"
        results.append((rec, out))
    (mem, _), (streamed, _) = results
    assert streamed.t.shape[0] < mem.t.shape[0]          # it did hold only a chunk
    assert streamed.metrics() == mem.metrics()
    streamed.sink.close()
    _same(_load(tmp_path / TIMESERIES), mem.arrays())
    _same(_load(tmp_path / SNAPSHOTS), mem.snapshots())
    assert not (tmp_path / ".parts").exists()


def test_execute_streamed_equals_in_memory_past_one_chunk(tmp_path):
    # 70 000 steps: more than one chunk of stop.CHUNK_STEPS, rows at every step.
    assert 70_000 > stop.CHUNK_STEPS
    scen = sc.Scenario().replace(run__duration=70.0, run__record_every=1, run__snapshot_every=1.0)
    summary_m, rec_m, _, _ = execute(scen, 0)
    summary_s, rec_s, _, _ = execute(scen, 0, out=tmp_path)
    write_results(tmp_path, scen, summary_s, rec_s)
    for key in ("rms_e", "rms_f", "rms_e_ss", "rms_f_ss", "theta_norm_max", "theta_norm_final", "steps"):
        assert summary_s[key] == summary_m[key], key
    _same(_load(tmp_path / TIMESERIES), rec_m.arrays())
    _same(_load(tmp_path / SNAPSHOTS), rec_m.snapshots())


@pytest.mark.filterwarnings("ignore::RuntimeWarning")      # the overflow on the way to inf
@pytest.mark.parametrize("loop", ["fused", "generic"])
def test_a_failed_run_streams_what_it_reached(tmp_path, loop):
    # k_e h > 2: the error recursion is unstable, the run fails many chunks of 9 steps in.
    scen = sc.Scenario().replace(run__duration=5.0, run__record_every=3, controller__k_e=2600.0,
                                 run__snapshot_every=0.005)
    r = scen.run
    recs = []
    for sink in (None, ChunkWriter(tmp_path)):
        s = setup(scen, 0)
        rec = _recorder(scen, s, sink, chunk_steps=9)
        run = try_fused if loop == "fused" else simulate
        out = run(s.plant, s.controller, s.reference, r.t0, r.step, r.n_steps, [rec], s.x0)
        assert out.status == "failed" and 30 < out.steps < r.n_steps
        recs.append((rec, out.steps))
    (mem, steps), (streamed, steps_s) = recs
    assert steps_s == steps
    streamed.sink.close()
    _same(_load(tmp_path / TIMESERIES), mem.arrays())
    _same(_load(tmp_path / SNAPSHOTS), mem.snapshots())


def test_estimate_and_refusal(tmp_path, monkeypatch):
    # 10^7 rows of 26 doubles: 2.08 GB, the size the README gives for --duration 10000 --decimate 1.
    assert estimate_bytes(10**7, 4, 0, 0, 0) == 10**7 * 26 * 8
    import shutil
    from collections import namedtuple

    usage = namedtuple("usage", "total used free")
    monkeypatch.setattr(shutil, "disk_usage", lambda p: usage(10**9, 0, 10**6))
    with pytest.raises(ConfigError, match=r"would write about 1\.9 GiB .*the disk has 976\.6 KiB free"):
        check_space(tmp_path / "new" / "folder", 2 * 10**9)
    check_space(tmp_path, 10**5)
