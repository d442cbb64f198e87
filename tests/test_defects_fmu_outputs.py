"""Issue 29 items 19-21: what a plant's observed outputs and its integer inputs record.

19: a non-finite observed output fails the run, naming it, unless ``[plant] observe_nonfinite = "allow"``.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from tests.fmu_access import reference_fmus

ROOT = Path(__file__).resolve().parents[1]
REFERENCE = reference_fmus("fmi2", "fmi3")
FMU_DIR = REFERENCE.folder or Path("/nonexistent")
pytestmark = REFERENCE.skipif()


def cli_run(tmp_path: Path, plant: str, name: str = "s", duration: float = 1.0, step: float = 0.1,
            controller: str = ""):
    """``lbkan-fmu run`` of an observe-only scenario with the ``[plant]`` lines ``plant`` and the further
    ``[controller]`` lines ``controller``; ``(result, out)``."""
    scen = tmp_path / f"{name}.toml"
    scen.write_text(f"[run]\nduration = {duration}\nstep = {step}\nrecord_every = 1\nsteady_from = 0.2\n\n"
                    f"[plant]\nkind = \"fmu\"\ninterface = \"cs\"\nx0 = \"fmu\"\n{plant}\n\n[controller]\nkind = \"none\"\n{controller}\n")
    out = tmp_path / f"out-{name}"
    res = subprocess.run([sys.executable, "-m", "cosim.cli", "run", str(scen), "--fmu-dir", str(FMU_DIR),
                          "--out", str(out)], capture_output=True, text=True, cwd=ROOT, timeout=300,
                         env={k: v for k, v in os.environ.items() if k != "LBKAN_FMU_DIR"})
    return res, out


FEEDTHROUGH_NAN = ('fmu = "fmi3/Feedthrough.fmu"\nobserve = ["Float64_continuous_output"]\n{extra}\n'
                   '[plant.start_values]\nFloat64_continuous_input = nan\n')


def test_nonfinite_observed_output_fails_the_run(tmp_path):
    res, out = cli_run(tmp_path, FEEDTHROUGH_NAN.format(extra=""))
    assert res.returncode == 1, (res.returncode, res.stdout, res.stderr)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "failed"
    assert summary["message"].startswith("non-finite observed output Float64_continuous_output = nan at t=0"), summary
    assert "observe_nonfinite" in summary["message"]
    assert "FAILED" in res.stdout and "Float64_continuous_output" in res.stdout


def test_nonfinite_observed_output_allowed_is_recorded(tmp_path):
    res, out = cli_run(tmp_path, FEEDTHROUGH_NAN.format(extra='observe_nonfinite = "allow"'))
    assert res.returncode == 0, res.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "truncated" and summary["steps"] == 10
    with np.load(out / "timeseries.npz") as z:
        series = z["observe.Float64_continuous_output"]
    assert series.shape == (10,) and np.isnan(series).all()


def test_observe_nonfinite_is_checked(tmp_path):
    res, _ = cli_run(tmp_path, 'fmu = "fmi3/Feedthrough.fmu"\nobserve_nonfinite = "ignore"')
    assert res.returncode == 2
    line = res.stderr.strip()
    assert "\n" not in line and "observe_nonfinite" in line and "expected \"fail\" or \"allow\"" in line, line


# ---------------------------------------------------------------- 20: integer inputs

def test_round_half_away_is_exact():
    from plants.fmu.ports import integer_range, round_half_away

    v = np.array([2.5, -2.5, 0.49999999999999994, -0.5, 1.4999999999999998, 4503599627370495.5, 0.0])
    assert round_half_away(v).tolist() == [3.0, -3.0, 0.0, -1.0, 1.0, 4503599627370496.0, 0.0]
    lo, hi = integer_range(np.uint64)
    assert lo == 0.0 and hi == 2.0**64 - 2048 and int(hi) <= 2**64 - 1


INTEGERS = ('fmu = "fmi3/Feedthrough.fmu"\n'
            'inputs = ["Int8_input", "UInt8_input", "UInt64_input", "Int16_input", "Int32_input"]\n'
            'observe = ["Int8_output", "UInt8_output", "UInt64_output", "Int16_output", "Int32_output"]\n')
U_CONST = "u_const = [300.0, -1.0, 1.8446744073709552e19, 2.5, -2.5]"


def test_integer_inputs_are_rounded_saturated_said_and_recorded_as_sent(tmp_path):
    res, out = cli_run(tmp_path, INTEGERS, duration=0.5, controller=U_CONST)
    assert res.returncode == 0, res.stderr
    with np.load(out / "timeseries.npz") as z:
        got = {k: z[k][-1] for k in z.files if k.startswith("observe.")}
        u = z["u"][-1]
    assert got == {"observe.Int8_output": 127, "observe.UInt8_output": 0,
                   "observe.UInt64_output": 2**64 - 2048, "observe.Int16_output": 3, "observe.Int32_output": -3}
    assert u.tolist() == [127.0, 0.0, 2.0**64 - 2048, 3.0, -3.0]       # what the FMU got, not u_const
    log = (out / "fmu.log").read_text()
    assert "input Int8_input: u = 300 is outside the Int8 range [-128, 127]: 127 sent (saturated" in log
    assert "input UInt8_input: u = -1 is outside the UInt8 range [0, 255]: 0 sent" in log
    assert log.count("input Int8_input: u = 300") <= 2      # once per run (the logger's line and the plant's)
    assert "Int16_input" not in log                        # rounding is not a saturation


# ---------------------------------------------------------------- 21: String outputs, observe of an input

@pytest.mark.parametrize("version", ["fmi2", "fmi3"])
def test_string_outputs_as_text_in_the_log_and_strings_csv(tmp_path, version):
    observe = '["String_output"]' if version == "fmi2" else '["String_output", "Binary_output"]'
    res, out = cli_run(tmp_path, f'fmu = "{version}/Feedthrough.fmu"\nobserve = {observe}', duration=0.3)
    assert res.returncode == 0, res.stderr
    log = (out / "fmu.log").read_text()
    assert "t=0: String_output = 'Set me!'" in log, log
    assert "536574206d6521" not in log                    # not as hex
    rows = (out / "strings.csv").read_text().splitlines()
    assert rows[0] == "t,name,value" and "0.0,String_output,Set me!" in rows[1:], rows
    if version == "fmi3":
        assert "0.0,Binary_output,666f6f" in rows[1:], rows


def test_as_text():
    from plants.fmu.ports import as_text

    assert as_text("String", "Set me!".encode()) == "Set me!"
    assert as_text("String", "h\u00e9".encode()) == "h\u00e9"
    assert as_text("String", b"\xff") == "\ufffd"
    assert as_text("Binary", b"foo") == "666f6f"


def test_observe_of_an_input_is_refused(tmp_path):
    res, _ = cli_run(tmp_path, 'fmu = "fmi3/Feedthrough.fmu"\nobserve = ["Float64_continuous_input"]')
    assert res.returncode == 2, (res.returncode, res.stderr)
    line = res.stderr.strip()
    assert "\n" not in line, line
    assert "observe: 'Float64_continuous_input' is an input" in line, line
