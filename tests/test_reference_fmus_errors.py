"""Bad input against real exports, through the CLI: one line naming the key, exit 2 (SPEC §8)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from tests.fmu_access import reference_fmus

ROOT = Path(__file__).resolve().parents[1]
REFERENCE = reference_fmus()
FMU_DIR = REFERENCE.folder
SCEN = ROOT / "scenarios" / "reference-fmus"
pytestmark = REFERENCE.skipif()


def run_with(tmp_path, base: str, extra: str) -> subprocess.CompletedProcess:
    """``lbkan-fmu run`` of the scenario ``base`` with ``extra`` TOML lines appended to its [plant] table."""
    text = (SCEN / f"{base}.toml").read_text()
    head, sep, tail = text.partition("[plant]\n")
    keys = {line.split("=")[0].strip() for line in extra.splitlines()}
    tail = "\n".join(line for line in tail.splitlines() if line.split("=")[0].strip() not in keys)
    path = tmp_path / f"{base}.toml"
    path.write_text(head + sep + extra + "\n" + tail)
    return subprocess.run([sys.executable, "-m", "cosim.cli", "run", str(path), "--fmu-dir", str(FMU_DIR),
                           "--out", str(tmp_path / "out")], capture_output=True, text=True, cwd=ROOT,
                          env={k: v for k, v in os.environ.items() if k != "LBKAN_FMU_DIR"}, timeout=300)


@pytest.mark.parametrize("base, extra, needles", [
    ("statespace_fmi3_observe", 'drift = ["y[4]", "y[1]", "y[2]"]', ("drift", "'y[4]' is out of range", "3")),
    ("statespace_fmi3_observe", 'observe = ["x[1,2]"]', ("observe", "'x[1,2]' is out of range")),
    ("vanderpol_fmi3_cs", 'observe = ["x2"]', ("no variable 'x2'", "observe")),
    ("vanderpol_fmi2_me", 'states = ["x0", "x1"]\nx0 = [1.0, 2.0]\nx0_parameters = ["mu"]',
     ("x0_parameters", "1 values", "expected one per state (2)")),
])
def test_bad_input_is_one_line_exit_2(tmp_path, base, extra, needles):
    res = run_with(tmp_path, base, extra)
    assert res.returncode == 2, (res.returncode, res.stderr)
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1, res.stderr
    for needle in needles:
        assert needle in lines[0], (needle, lines[0])


def test_fmu_dir_missing_is_named(tmp_path):
    res = subprocess.run([sys.executable, "-m", "cosim.cli", "run", str(SCEN / "stair_fmi2.toml"), "--fmu-dir",
                          str(tmp_path / "nowhere")], capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert res.returncode == 2 and "nowhere" in res.stderr and "--fmu-dir" in res.stderr


def _print_from_c(log_file, progress=None):
    """In the run's child: build an FMU plant with a log file, then print from C to stdout and stderr."""
    import ctypes

    from cosim.config.plant import PlantConfig
    from cosim.run.plant_setup import build_plant

    plant = build_plant(PlantConfig(kind="fmu", fmu=str(FMU_DIR / "fmi2" / "Dahlquist.fmu"), x0="fmu"),
                        log_file=log_file)
    libc = ctypes.CDLL(None)
    libc.printf(b"printed by C\n")
    libc.fflush(None)
    os.write(2, b"written to fd 2\n")
    plant.close()
    return "done"


def test_fmu_output_goes_to_the_log_not_the_terminal(tmp_path, capfd):
    from cosim.run.isolate import run_one

    log = tmp_path / "fmu.log"
    res = run_one(_print_from_c, (log,))
    assert res.status == "ok", res.message
    out, err = capfd.readouterr()
    assert "printed by C" not in out + err and "fd 2" not in out + err
    text = log.read_text()
    assert "printed by C" in text and "written to fd 2" in text
