"""Scenario files: the shipped paper scenario, strict validation, round trip."""

from pathlib import Path

import pytest

from cosim.config import scenario as sc
from lbkan_fmu.errors import ConfigError

ROOT = Path(__file__).resolve().parent.parent


def test_shipped_paper_file_equals_the_embedded_default():
    assert sc.load(ROOT / "scenarios" / "paper.toml") == sc.Scenario()


def test_paper_settings():
    s = sc.Scenario()
    assert (s.run.duration, s.run.step, s.run.n_steps) == (100.0, 0.001, 100_000)
    assert (s.controller.k_e, s.controller.k_s, s.controller.theta_bar) == (11.0, 0.01, 5.0)
    assert s.controller.lbkan.widths == (4, 6, 4, 4) and s.controller.lbkan.gamma == 4.2
    assert (s.plant.x0_low, s.plant.x0_high, s.plant.d_amp, s.plant.d_freq) == (-8.0, 8.0, 0.1, 0.5)


def test_round_trip_through_toml(tmp_path):
    s = sc.Scenario().replace(run__seed=7, controller__k_e=3.0)
    path = tmp_path / "s.toml"
    path.write_text(sc.dumps(s))
    assert sc.load(path) == s


def write(tmp_path, text):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    return path


@pytest.mark.parametrize("text,fragment", [
    ("[run]\nstepp = 0.01\n", "run.stepp: unknown key (did you mean 'step'?)"),
    ("[runn]\n", "runn: unknown key"),
    ("[run]\nstep = -0.001\n", "run.step: expected a number > 0, got -0.001"),
    ("[run]\nstep = \"fast\"\n", "run.step: expected a number, got 'fast'"),
    ("[run]\nrecord_every = 1.5\n", "run.record_every: expected an integer"),
    ("[run]\nseed = -1\n", "run.seed: expected an integer >= 0"),
    ("[plant]\nintegrator = \"rk45\"\n", "plant.integrator: expected \"euler\" or \"rk4\""),
    ("[plant]\nx0 = [1, 2]\n", "plant.x0: expected 4 values"),
    ("[controller.lbkan]\nwidths = [4, 6, 3]\ngrid_ranges = [[-8, 8], [-2, 2]]\n",
     "controller.lbkan.widths: first and last width must equal the plant's state dimension 4"),
    ("[controller.lbkan]\nwidths = [3, 6, 4]\ngrid_ranges = [[-8, 8], [-2, 2]]\n", "widths"),
    ("[controller.lbkan]\ngrid_ranges = [[-8, 8]]\n", "controller.lbkan.grid_ranges: expected one [low, high] per layer"),
    ("[controller]\nk_e = 0\n", "controller.k_e: expected a number > 0"),
    ("[reference]\namplitude = [2, 1]\n", "reference.amplitude"),
    ("[reference]\nphase = 1.0\n", "reference.phase: expected an array of 2 values"),
    ("[run\n", "not valid TOML"),
    # Non-finite, huge and overflowing values are refused before any work (issue 14).
    ("[plant]\nx0_low = -inf\nx0_high = inf\n", "plant.x0_low: expected a finite number, got -inf"),
    ("[plant]\nx0_low = -1e308\nx0_high = 1e308\n", "plant.x0_low: expected a range of finite width"),
    ("[plant]\nd_amp = nan\n", "plant.d_amp: expected a finite number, got nan"),
    ("[plant]\nn_substeps = 1000000000\n", "plant.n_substeps: expected an integer in [1, 10000]"),
    ("[controller]\ninit_low = -inf\n", "controller.init_low: expected a finite number"),
    ("[controller]\ntheta_bar = inf\n", "controller.theta_bar: expected a finite number"),
    ("[controller]\nk_e = inf\n", "controller.k_e: expected a finite number"),
    ("[controller.lbkan]\ngamma = inf\n", "controller.lbkan.gamma: expected a finite number"),
    ("[controller.lbkan]\ngrid_size = 100000000\n", "controller.lbkan.grid_size: expected an integer in [1, 10000]"),
    ("[controller.lbkan]\nwidths = [4, 100000000, 4]\ngrid_ranges = [[-8, 8], [-2, 2]]\n", "controller.lbkan.widths"),
    ("[controller.lbkan]\nwidths = [4, 4000, 4000, 4]\n", "controller.lbkan.grid_size: widths [4, 4000, 4000, 4]"),
    ("[controller.lblstm]\nunits = 100000000\n", "controller.lblstm.units"),
    ("[reference]\namplitude = [0.5, inf]\n", "reference.amplitude: expected a finite number"),
    ("[reference]\noffset = nan\n", "reference.offset: expected a finite number"),
    ("[run]\nsteady_from = inf\n", "run.steady_from: expected a finite number"),
    ("[run]\nsnapshot_every = inf\n", "run.snapshot_every: expected a finite number"),
    ("[run]\nsnapshot_every = 1e-9\n", "run.snapshot_every: expected a number >= the step"),
    ("[run]\nt0 = 1e300\n", "run.t0: too large for the step"),
])
def test_bad_scenarios_are_one_line_errors_naming_file_and_key(tmp_path, text, fragment):
    path = write(tmp_path, text)
    with pytest.raises(ConfigError) as info:
        sc.load(path)
    message = str(info.value)
    assert message.startswith(str(path) + ": ")
    assert fragment in message
    assert "\n" not in message


def test_missing_and_unreadable_files(tmp_path):
    with pytest.raises(ConfigError, match="not found"):
        sc.load(tmp_path / "nope.toml")
    with pytest.raises(ConfigError, match="cannot read"):
        sc.load(tmp_path)                       # a folder
    binary = tmp_path / "bin.toml"
    binary.write_bytes(b"\xff\xfe\x00garbage")
    with pytest.raises(ConfigError, match="cannot read"):
        sc.load(binary)


@pytest.mark.parametrize("override,fragment", [
    ({"run__duration": 0.0001}, "run.duration: must be at least one step"),
    ({"run__duration": float("inf")}, "run.duration: expected a finite number"),
    ({"run__record_every": 0}, "run.record_every: expected an integer >= 1"),
    ({"controller__kind": "nope"}, "controller.kind: expected one of"),
])
def test_overrides_go_through_the_same_checks_as_files(override, fragment):
    with pytest.raises(ConfigError) as info:
        sc.Scenario().replace(**override)
    assert str(info.value).startswith("<paper default>: ") and fragment in str(info.value)
