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
