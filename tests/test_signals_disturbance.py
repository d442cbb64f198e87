"""``[disturbance]`` and ``[run] measurement_noise``: closed forms, the noise generator, the seed streams,
the fused loop equal to the generic one, the old d_amp keys, and bad input."""

import json
import math

import numpy as np
import pytest

from cosim.cli import main
from cosim.config import scenario as sc
from cosim.config.disturbance import DisturbanceConfig
from cosim.run.build import streams
from cosim.run.runner import execute
from cosim.run.signal_setup import signal_keys
from lbkan_fmu.errors import ConfigError
from plants import LinearPlant
from plants.disturbance import disturbance_at, disturbance_params, measured_at

T = np.arange(-100, 4000) * 2.5e-3


def _d(dp, n=3):
    out = np.empty((T.size, n))
    for r, t in enumerate(T):
        disturbance_at(dp, float(t), out[r])
    return out


def test_each_kind_equals_its_closed_form():
    n = 3
    np.testing.assert_array_equal(_d(disturbance_params("none", n)), 0.0)
    np.testing.assert_array_equal(_d(disturbance_params("paper", n, amp=0.1, freq=0.5)),
                                  np.repeat((0.1 * np.cos(0.5 * T))[:, None], n, axis=1))
    lv = np.array([0.5, -1.0, 2.0])
    np.testing.assert_array_equal(_d(disturbance_params("constant", n, level=lv)), np.tile(lv, (T.size, 1)))
    np.testing.assert_array_equal(_d(disturbance_params("step", n, level=lv, t_step=3.0)),
                                  np.where((T >= 3.0)[:, None], lv, 0.0))
    amp, w, ph = np.array([0.1, 0.2, 0.3]), np.array([0.5, 2.0, 7.0]), np.array([0.0, 1.0, -2.0])
    np.testing.assert_allclose(_d(disturbance_params("sinusoid", n, amp=amp, freq=w, phase=ph)),
                               amp * np.sin(w * T[:, None] + ph), rtol=0, atol=1e-16)


def test_noise_is_linear_between_gaussian_knots():
    """Knots every Δ = 1/(2 bandwidth); between them d is the straight line; std and independence."""
    bw, std = 5.0, np.array([0.3, 1.0])
    dp = disturbance_params("noise", 2, std=std, spacing=1.0 / (2 * bw), key=12345)
    knots = np.arange(0, 20001) * 0.1
    d = np.empty((knots.size, 2))
    for r, t in enumerate(knots):
        disturbance_at(dp, float(t), d[r])
    z = d / std
    assert abs(z.mean()) < 0.03 and abs(z.std() - 1.0) < 0.02       # 40 000 standard normals
    assert abs(np.corrcoef(z[:-1, 0], z[1:, 0])[0, 1]) < 0.03        # neighbouring knots independent
    assert abs(np.corrcoef(z[:, 0], z[:, 1])[0, 1]) < 0.03           # channels independent
    for t in (0.03, 0.51, 7.77):
        j = math.floor(t / 0.1)
        w = t / 0.1 - j
        mid = np.empty(2)
        disturbance_at(dp, t, mid)
        np.testing.assert_allclose(mid, d[j] + (d[j + 1] - d[j]) * w, rtol=1e-12)
    other = disturbance_params("noise", 2, std=std, spacing=0.1, key=12346)
    e = np.empty(2)
    disturbance_at(other, 0.0, e)
    assert not np.allclose(e, d[0])                                   # another key, other numbers


def test_measurement_noise_is_white_and_per_step():
    sigma = np.array([0.5, 2.0])
    x, out = np.array([1.0, -1.0]), np.empty(2)
    w = np.empty((20000, 2))
    for k in range(20000):
        measured_at(np.uint64(99), sigma, k, x, out)
        w[k] = (out - x) / sigma
    assert abs(w.mean()) < 0.03 and abs(w.std() - 1.0) < 0.02
    assert abs(np.corrcoef(w[:-1, 0], w[1:, 0])[0, 1]) < 0.03
    measured_at(np.uint64(99), sigma, 5, x, out)
    np.testing.assert_array_equal(out, x + sigma * w[5])              # the same step, the same numbers


def test_new_streams_come_after_the_old_ones():
    """The run's three generators are those of SeedSequence(seed).spawn(3): every old draw is the same."""
    for seed in (0, 7):
        old = [np.random.default_rng(s) for s in np.random.SeedSequence(seed).spawn(3)]
        new = streams(seed)
        for a, b in zip(old, new):
            assert np.array_equal(a.random(5), b.random(5))
        k1, k2 = signal_keys(seed)
        assert k1 != k2 and signal_keys(seed) == (k1, k2)


def test_constant_load_on_the_linear_plant_equals_the_closed_form():
    """ẋ = a x + b u + c with u = 0: x(t) = e^{at} x0 + c (e^{at} − 1)/a, RK4 to ~h⁴."""
    a, c = -0.7, 0.4
    plant = LinearPlant([[a]], [[1.0]], x0=[1.0], disturbance=disturbance_params("constant", 1, level=c))
    plant.reset()
    x = None
    for k in range(1000):
        x = plant.step(k * 1e-3, 1e-3, np.zeros(1))[0]
    assert x == pytest.approx(math.exp(a) + c * (math.exp(a) - 1) / a, rel=1e-12)


def _scen(**kw):
    return sc.Scenario().replace(run__duration=0.6, **kw)


@pytest.mark.parametrize("dist", [
    DisturbanceConfig(kind="none"),
    DisturbanceConfig(kind="constant", level=(0.5, -0.2, 0.1, 0.0)),
    DisturbanceConfig(kind="step", level=(0.3,), time=0.2),
    DisturbanceConfig(kind="sinusoid", amplitude=(0.2,), frequency=(3.0, 1.0, 2.0, 5.0), phase=(0.5,)),
    DisturbanceConfig(kind="noise", std=(0.2,), bandwidth=20.0),
], ids=lambda d: d.kind)
def test_fused_equals_generic_and_records_d(dist):
    scen = _scen(disturbance=dist)
    fast, rec_f, _, s = execute(scen, 2, fast=True)
    slow, rec_s, _, _ = execute(scen, 2, fast=False)
    assert (fast["loop"], slow["loop"]) == ("fused", "generic")
    a, b = rec_f.arrays(), rec_s.arrays()
    assert a.keys() == b.keys() and "d" in a
    for key in a:
        np.testing.assert_array_equal(a[key], b[key], err_msg=key)
    want = np.empty_like(a["d"])
    for r, t in enumerate(a["t"]):
        disturbance_at(s.disturbance, float(t), want[r])
    np.testing.assert_array_equal(a["d"], want)


def test_the_default_is_the_paper_and_its_numbers_are_unchanged():
    base = execute(_scen(), 3)[1].arrays()
    explicit = execute(_scen(disturbance=DisturbanceConfig(kind="paper")), 3)[1].arrays()
    for key in base:
        np.testing.assert_array_equal(base[key], explicit[key], err_msg=key)
    np.testing.assert_array_equal(base["d"], np.repeat((0.1 * np.cos(0.5 * base["t"]))[:, None], 4, axis=1))


def test_the_disturbance_changes_the_run():
    a = execute(_scen(), 3)[1].arrays()["x"]
    b = execute(_scen(disturbance=DisturbanceConfig(kind="constant", level=(2.0,))), 3)[1].arrays()["x"]
    assert not np.allclose(a[-1], b[-1], atol=1e-4)


def test_measurement_noise_fused_equals_generic_and_records_the_true_state():
    scen = _scen(run__measurement_noise=(0.05, 0.0, 0.1, 0.2))
    fast, rec_f, _, _ = execute(scen, 1, fast=True)
    slow, rec_s, _, _ = execute(scen, 1, fast=False)
    assert (fast["loop"], slow["loop"]) == ("fused", "generic")
    a, b = rec_f.arrays(), rec_s.arrays()
    for key in a:
        np.testing.assert_array_equal(a[key], b[key], err_msg=key)
    np.testing.assert_array_equal(a["e"], a["x"] - a["xd"])            # the true error, not the measured one
    quiet = execute(_scen(), 1)[1].arrays()
    assert np.array_equal(a["x"][0], quiet["x"][0]) and not np.array_equal(a["x"][-1], quiet["x"][-1])


def test_old_d_amp_is_an_alias_and_with_a_table_an_error(tmp_path, capsys, caplog):
    p = tmp_path / "old.toml"
    p.write_text("[run]\nduration = 0.3\n[plant]\nd_amp = 0.3\nd_freq = 2.0\n")
    s = sc.load(p)
    assert s.applied_disturbance() == DisturbanceConfig(kind="paper", amplitude=(0.3,), frequency=(2.0,))
    new = tmp_path / "new.toml"
    new.write_text('[run]\nduration = 0.3\n[disturbance]\nkind = "paper"\namplitude = [0.3]\nfrequency = [2.0]\n')
    with caplog.at_level("WARNING"):
        old_run = execute(s, 0)[1].arrays()
    assert any("d_amp, d_freq are old names" in r.getMessage() for r in caplog.records)
    new_run = execute(sc.load(new), 0)[1].arrays()
    for key in old_run:
        np.testing.assert_array_equal(old_run[key], new_run[key], err_msg=key)
    both = tmp_path / "both.toml"
    both.write_text("[plant]\nd_amp = 0.3\n[disturbance]\nkind = \"constant\"\n")
    assert main(["run", str(both), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "plant.d_amp" in err and "[disturbance]" in err and "both.toml" in err


@pytest.mark.parametrize("text,fragment", [
    ('[disturbance]\nkind = "gust"\n', "disturbance.kind: expected one of"),
    ('[disturbance]\nkind = "constant"\nlevel = [1.0, 2.0]\n', "disturbance.level: expected 1 or 4 values"),
    ('[disturbance]\nkind = "noise"\nstd = [-1.0]\n', "disturbance.std: expected values >= 0"),
    ('[disturbance]\nkind = "noise"\nbandwidth = 0.0\n', "disturbance.bandwidth: expected a number > 0"),
    ('[run]\nmeasurement_noise = [0.1, 0.2]\n', "run.measurement_noise: expected 1 or 4 values"),
    ('[run]\nmeasurement_noise = -0.1\n', "run.measurement_noise: expected a number >= 0"),
])
def test_bad_tables_are_one_line(tmp_path, text, fragment):
    p = tmp_path / "bad.toml"
    p.write_text(text)
    with pytest.raises(ConfigError) as exc:
        sc.load(p)
    assert fragment in str(exc.value) and "\n" not in str(exc.value)


def test_seeded_noise_is_the_same_across_repeats_and_worker_counts(tmp_path):
    p = tmp_path / "noisy.toml"
    p.write_text('[run]\nduration = 0.5\nmeasurement_noise = 0.05\n[disturbance]\nkind = "noise"\nstd = [0.3]\n')
    summaries = []
    for name, workers in (("w1", "1"), ("w2", "2"), ("again", "2")):
        out = tmp_path / name
        assert main(["compare", str(p), "--runs", "2", "--controllers", "lbkan", "--workers", workers,
                     "--out", str(out)]) == 0
        runs = sorted(out.glob("runs/*/seed*/summary.json"))
        assert len(runs) == 2
        summaries.append({r.parent.name: (json.loads(r.read_text())["rms_e"],
                                          np.load(r.parent / "timeseries.npz")["d"]) for r in runs})
    for other in summaries[1:]:
        assert other.keys() == summaries[0].keys()
        for seed in other:
            assert other[seed][0] == summaries[0][seed][0]
            np.testing.assert_array_equal(other[seed][1], summaries[0][seed][1])
    a, b = sorted(summaries[0])
    assert summaries[0][a][0] != summaries[0][b][0]         # two seeds, two noises
