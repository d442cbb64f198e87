"""``[reference]`` test signals: closed forms at the sample times, the CSV rule, the step schedule, bad input,
and the fused loop equal to the generic one for every kind."""

import math

import numpy as np
import pytest

from cosim.cli import main
from cosim.config import scenario as sc
from cosim.config.reference import ReferenceConfig
from cosim.loop.reference import Signal, Sinusoid, reference_for
from cosim.run.runner import execute
from lbkan_fmu.errors import ConfigError

N = 4
T = np.arange(0, 4001) * 1e-3 * 3.0 - 1.0       # sample times from −1 s to 11 s, ends and knots among them


def _eval(cfg, n=N, names=()):
    ref = reference_for(cfg, n, np.random.default_rng(0), names)
    xs, ds = [], []
    for t in T:
        xd, xd_dot = ref(t)
        xs.append(xd.copy())
        ds.append(xd_dot.copy())
    return ref, np.array(xs), np.array(ds)


def test_step_default_is_a_unit_step_at_one_second():
    cfg = ReferenceConfig(kind="step")
    assert cfg.step_schedule(2) == (((1.0,), (1.0,)), ((1.0,), (1.0,)))
    _, xd, xd_dot = _eval(cfg)
    np.testing.assert_array_equal(xd, np.where(T >= 1.0, 1.0, 0.0)[:, None] * np.ones(N))
    assert not xd_dot.any()


def test_step_per_channel_schedule_equals_its_closed_form():
    cfg = ReferenceConfig(kind="step", offset=0.25, times=((0.5, 2.0), (1.0,), (3.0, 4.0, 9.0), (0.0,)),
                          levels=((1.0, -0.5), (2.0,), (0.1, 0.2, 0.3), (-1.0,)))
    sched = cfg.step_schedule(N)
    assert sched[2] == ((3.0, 4.0, 9.0), (0.1, 0.2, 0.3))
    _, xd, xd_dot = _eval(cfg)
    for i, (times, levels) in enumerate(sched):
        expected = [0.25 + ([lv for tj, lv in zip(times, levels) if tj <= t] or [None])[-1]
                    if any(tj <= t for tj in times) else 0.25 for t in T]
        np.testing.assert_array_equal(xd[:, i], expected)
    assert not xd_dot.any()
    assert ReferenceConfig(kind="sinusoid").step_schedule(N) == ()


def test_ramp_square_multisine_equal_their_closed_forms():
    _, xd, xd_dot = _eval(ReferenceConfig(kind="ramp", slopes=(0.5, -1.0, 0.0, 2.0), start=2.0, offset=0.1))
    slopes = np.array([0.5, -1.0, 0.0, 2.0])
    on = (T >= 2.0)[:, None]
    np.testing.assert_allclose(xd, np.where(on, 0.1 + slopes * (T[:, None] - 2.0), 0.1), rtol=0, atol=1e-15)
    np.testing.assert_array_equal(xd_dot, np.where(on, slopes, 0.0))

    _, xd, xd_dot = _eval(ReferenceConfig(kind="square", square_amplitude=(2.0,), period=4.0, duty=0.25, start=1.0))
    phase = np.mod(T - 1.0, 4.0)
    expected = np.where(T < 1.0, 0.0, np.where(phase < 1.0, 2.0, -2.0))
    np.testing.assert_array_equal(xd, expected[:, None] * np.ones(N))
    assert not xd_dot.any()

    amps, freqs, phases = (1.0, 0.3), (0.5, 3.0), (0.2, -1.0)
    _, xd, xd_dot = _eval(ReferenceConfig(kind="multisine", amplitudes=amps, frequencies=freqs, phases=phases,
                                          offset=-0.5))
    want = -0.5 + sum(a * np.sin(w * T + p) for a, w, p in zip(amps, freqs, phases))
    want_dot = sum(a * w * np.cos(w * T + p) for a, w, p in zip(amps, freqs, phases))
    np.testing.assert_allclose(xd, want[:, None] * np.ones(N), rtol=0, atol=1e-14)
    np.testing.assert_allclose(xd_dot, want_dot[:, None] * np.ones(N), rtol=0, atol=1e-14)


def test_multisine_derivative_is_the_finite_difference_of_xd():
    cfg = ReferenceConfig(kind="multisine", amplitudes=(1.0, 0.3), frequencies=(0.5, 3.0), phases=(0.2, -1.0))
    ref = reference_for(cfg, 1, None)
    eps = 1e-6
    for t in (0.3, 2.0, 7.7):
        fd = (ref(t + eps)[0][0] - ref(t - eps)[0][0]) / (2 * eps)
        assert ref(t)[1][0] == pytest.approx(fd, rel=1e-8)


def _csv(tmp_path, text, name="ref.csv"):
    p = tmp_path / name
    p.write_text(text)
    return p


def test_csv_is_interpolated_linearly_and_held_beyond_the_ends(tmp_path):
    ts, v1, v2 = [0.0, 1.0, 3.0, 6.0], [0.0, 2.0, 1.0, 1.0], [1.0, -1.0, 0.5, 4.0]
    rows = "\n".join(f"{t}, {a}, {b}" for t, a, b in zip(ts, v1, v2))
    p = _csv(tmp_path, "t, xd1, xd2\n" + rows + "\n")
    _, xd, xd_dot = _eval(ReferenceConfig(kind="file", file=str(p), offset=0.5), n=2)
    np.testing.assert_allclose(xd[:, 0], 0.5 + np.interp(T, ts, v1), rtol=0, atol=1e-15)
    np.testing.assert_allclose(xd[:, 1], 0.5 + np.interp(T, ts, v2), rtol=0, atol=1e-15)
    # ẋd: the slope of the segment [t_j, t_{j+1}) holding t, 0 beyond the ends (held).
    j = np.searchsorted(ts, T, side="right") - 1
    inside = (T >= 0.0) & (T < 6.0)
    for col, v in ((0, v1), (1, v2)):
        slopes = np.diff(v) / np.diff(ts)
        want = np.where(inside, slopes[np.clip(j, 0, 2)], 0.0)
        np.testing.assert_allclose(xd_dot[:, col], want, rtol=1e-15, atol=0)
    # At a knot the right-hand segment's slope is taken: at t = 1 s, (1 − 2) / 2.
    ref = reference_for(ReferenceConfig(kind="file", file=str(p)), 2, None)
    assert ref(1.0)[1][0] == -0.5 and ref(1.0)[0][0] == 2.0


def test_csv_derivative_columns_and_state_names(tmp_path):
    p = _csv(tmp_path, "t,x1,x2,x1_dot,x2_dot\n0,0,0,5,6\n2,2,4,7,8\n")
    ref = reference_for(ReferenceConfig(kind="file", file=str(p)), 2, None, ("x1", "x2"))
    xd, xd_dot = ref(0.5)
    np.testing.assert_allclose(xd, [0.5, 1.0])
    np.testing.assert_allclose(xd_dot, [5.5, 6.5])          # the given columns interpolated, not the slope
    assert ref(3.0)[1].tolist() == [0.0, 0.0] and ref(3.0)[0].tolist() == [2.0, 4.0]


def _scen_file(tmp_path, csv_text, extra=""):
    _csv(tmp_path, csv_text)
    p = tmp_path / "s.toml"
    p.write_text(f'[run]\nduration = 0.5\n[reference]\nkind = "file"\nfile = "ref.csv"\n{extra}')
    return p


@pytest.mark.parametrize("csv_text,fragment", [
    ("t,xd1,xd2,xd3,xdd4\n0,1,2,3,4\n", "row 1, column 5: unknown column 'xdd4'"),
    ("t,xd1,xd2,xd3,xd4\n0,1,2,3,4\n1,1,2,3,4\n1,1,2,3,4\n", "row 4, column 't': expected t strictly increasing"),
    ("t,xd1,xd2,xd3,xd4\n0,1,2,abc,4\n", "row 2, column 'xd3': expected a finite number, got 'abc'"),
    ("t,xd1,xd2,xd3\n0,1,2,3\n", "row 1: expected a column for every channel (4), 'xd4' missing"),
    ("time,xd1,xd2,xd3,xd4\n0,1,2,3,4\n", "row 1, column 1: expected the header to start with \"t\""),
])
def test_bad_csv_is_one_line_exit_2(tmp_path, capsys, csv_text, fragment):
    p = _scen_file(tmp_path, csv_text)
    with pytest.raises(ConfigError) as exc:
        sc.load(p)
    msg = str(exc.value)
    assert fragment in msg and str(tmp_path / "ref.csv") in msg and "reference.file" in msg and "\n" not in msg
    assert main(["run", str(p), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip()
    assert fragment in err and len(err.splitlines()) == 1


def test_missing_csv_is_one_line(tmp_path):
    p = tmp_path / "s.toml"
    p.write_text('[reference]\nkind = "file"\nfile = "nope.csv"\n')
    with pytest.raises(ConfigError, match=r"reference\.file: .*nope\.csv: reference CSV file not found"):
        sc.load(p)


@pytest.mark.parametrize("table,fragment", [
    ('kind = "step"\ntimes = [2.0, 1.0]\nlevels = [1.0, 2.0]\n', "reference.times: expected strictly increasing"),
    ('kind = "step"\ntimes = [1.0]\nlevels = [1.0, 2.0]\n', "reference.levels: expected as many levels as times"),
    ('kind = "step"\ntimes = [[1.0], [2.0]]\nlevels = [1.0]\n', "reference.times: expected one list for all "
                                                                 "channels or one per channel (4), got 2"),
    ('kind = "ramp"\nslopes = [1.0, 2.0]\n', "reference.slopes: expected 1 or 4 values"),
    ('kind = "square"\nduty = 1.0\n', "reference.duty: expected a number in (0, 1)"),
    ('kind = "multisine"\namplitudes = [1.0, 2.0]\n', "reference.amplitudes: expected as many"),
    ('kind = "chirp"\n', "reference.kind: expected one of"),
])
def test_bad_reference_tables_are_one_line(tmp_path, table, fragment):
    p = tmp_path / "s.toml"
    p.write_text("[reference]\n" + table)
    with pytest.raises(ConfigError) as exc:
        sc.load(p)
    assert fragment in str(exc.value) and "\n" not in str(exc.value)


def test_sinusoid_is_unchanged_and_draws_as_before():
    """The default kind still draws (a, b, c) from the reference stream, in the same order."""
    rng_a, rng_b = np.random.default_rng(7), np.random.default_rng(7)
    ref = reference_for(ReferenceConfig(), N, rng_a)
    old = Sinusoid.draw(ReferenceConfig(), N, rng_b)
    assert isinstance(ref, Sinusoid) and ref.summary() == {"a": old.a.tolist(), "b": old.b.tolist(),
                                                           "c": old.c.tolist()}
    for t in (0.0, 1.234, 77.0):
        assert np.array_equal(ref(t)[0], old(t)[0]) and np.array_equal(ref(t)[1], old(t)[1])


def _kinds(tmp_path):
    p = _csv(tmp_path, "t,xd1,xd2,xd3,xd4\n0,0,0,0,0\n0.4,1,-1,0.5,2\n1.5,0,0.2,0.1,-1\n")
    return {
        "step": ReferenceConfig(kind="step", times=(0.3, 1.1), levels=(0.5, -0.2), offset=0.1),
        "ramp": ReferenceConfig(kind="ramp", slopes=(0.4,), start=0.2),
        "square": ReferenceConfig(kind="square", square_amplitude=(0.5, 0.2, 0.3, 0.1), period=0.7, duty=0.3),
        "multisine": ReferenceConfig(kind="multisine", amplitudes=(0.5, 0.2), frequencies=(1.0, 5.0),
                                     phases=(0.0, 1.0)),
        "file": ReferenceConfig(kind="file", file=str(p)),
    }


@pytest.mark.parametrize("kind", ["step", "ramp", "square", "multisine", "file"])
def test_fused_equals_generic_for_every_kind(tmp_path, kind):
    scen = sc.Scenario().replace(run__duration=1.5, reference=_kinds(tmp_path)[kind])
    fast, rec_f, out_f, _ = execute(scen, 3, fast=True)
    slow, rec_s, out_s, s = execute(scen, 3, fast=False)
    assert isinstance(s.reference, Signal) and fast["reference"] == {"kind": kind}
    assert (fast["loop"], slow["loop"]) == ("fused", "generic")
    a, b = rec_f.arrays(), rec_s.arrays()
    for key in a:
        np.testing.assert_array_equal(a[key], b[key], err_msg=key)
    assert fast["rms_e"] == slow["rms_e"] and math.isfinite(fast["rms_e"])
