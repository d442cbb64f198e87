"""Issue 29 item 18: FMI 3.0 structural parameters (StateSpace's m, n, r) are set in Configuration Mode.

The StateSpace FMU of the shared Reference FMUs (a development build) has its own bug there: its
``setUInt64`` checks ``nValues`` after advancing its index, so it refuses every structural value
("Expected nValues >= 2 but was 1").  The run through it shows the call is now made in Configuration
Mode; the run with n = 2 is checked on StateSpace rebuilt from the FMU's own sources with that check
in its place (tests/statespace_build.py: gcc, fmpy's FMI 3.0 headers).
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
from tests.statespace_build import fixed_statespace, needs_rebuild

ROOT = Path(__file__).resolve().parents[1]
REFERENCE = reference_fmus("fmi3/StateSpace.fmu")
FMU_DIR = REFERENCE.folder or Path("/nonexistent")
needs_fmus = REFERENCE.skipif()

N2 = """[run]
duration = 0.5
step = 0.01
record_every = 1
steady_from = 0.2

[plant]
kind = "fmu"
fmu = "fmi3/StateSpace.fmu"
interface = "cs"
inputs = ["u"]
states = ["y"]
x0 = "fmu"
observe = ["x"]

[plant.start_values]
m = 2
n = 2
r = 2
A = [[-1.0, 0.5], [0.0, -2.0]]
B = [[2.0, 0.0], [0.0, -1.0]]
C = [[1.0, 0.0], [0.0, 1.0]]
D = [[0.0, 0.0], [0.0, 0.0]]

[controller]
kind = "none"
u_const = [0.5, -1.0]
"""


def cli_run(tmp_path: Path, fmu_dir: Path):
    scen = tmp_path / "ss2.toml"
    scen.write_text(N2)
    out = tmp_path / "run"
    res = subprocess.run([sys.executable, "-m", "cosim.cli", "run", str(scen), "--fmu-dir", str(fmu_dir),
                          "--out", str(out)], capture_output=True, text=True, cwd=ROOT, timeout=300,
                         env={k: v for k, v in os.environ.items() if k != "LBKAN_FMU_DIR"})
    return res, out


# ---------------------------------------------------------------- the calls, on a recording binding

class _Dll:
    def __init__(self, calls):
        self.calls = calls

    def __getattr__(self, name):
        return lambda c: self.calls.append(name) or 0


class _Binding:
    def __init__(self, read_back):
        self.calls, self.c, self.read_back = [], object(), read_back
        self.dll = _Dll(self.calls)

    def set_values(self, type_name, vrs, values):
        self.calls.append(("set", type_name, tuple(vrs), tuple(values)))
        return 0, f"fmi3Set{type_name}"

    def typed_io(self, op, sel):
        self.calls.append((op, sel.type, sel.vrs))
        buf = list(self.read_back)
        return (lambda: 0), buf, f"fmi3Get{sel.type}"


class _Plant:
    path = Path("StateSpace.fmu")

    def check_setup(self, status, call, t):
        assert status == 0, call


GROUPS = (("Float64", (4, 8), (1.0, 2.0, 3.0, 4.0, 5.0, 6.0), 6, False), ("UInt64", (1, 2, 3), (2, 2, 2), 3, True))


def test_structural_values_are_set_in_configuration_mode_first():
    from plants.fmu.structural import set_start_values

    b = _Binding(read_back=(2, 2, 2))
    set_start_values(_Plant(), b, GROUPS, 0.0)
    assert b.calls == ["fmi3EnterConfigurationMode", ("set", "UInt64", (1,), (2,)), ("set", "UInt64", (2,), (2,)),
                       ("set", "UInt64", (3,), (2,)), "fmi3ExitConfigurationMode", ("get", "UInt64", (1, 2, 3)),
                       ("set", "Float64", (4, 8), (1.0, 2.0, 3.0, 4.0, 5.0, 6.0))]


def test_structural_values_not_taken_are_refused():
    from lbkan_fmu.errors import ConfigError
    from plants.fmu.structural import set_start_values

    with pytest.raises(ConfigError, match=r"read \[3, 2, 2\] after Configuration Mode, not the \[2, 2, 2\] set"):
        set_start_values(_Plant(), _Binding(read_back=(3, 2, 2)), GROUPS, 0.0)


def test_no_configuration_mode_without_structural_values():
    from plants.fmu.structural import set_start_values

    b = _Binding(read_back=())
    set_start_values(_Plant(), b, GROUPS[:1], 0.0)
    assert b.calls == [("set", "Float64", (4, 8), (1.0, 2.0, 3.0, 4.0, 5.0, 6.0))]


# ---------------------------------------------------------------- the Reference FMU

@needs_fmus
def test_distributed_statespace_gets_its_structural_values_in_configuration_mode(tmp_path):
    res, out = cli_run(tmp_path, FMU_DIR)
    s = json.loads((out / "summary.json").read_text())
    # past the mode check: what stops it is the FMU's own nValues bug (module docstring)
    assert "Configuration Mode" not in s["message"], s["message"]
    assert "fmi3SetUInt64 returned Error" in s["message"] and "Expected nValues >= 2 but was 1" in s["message"]


@needs_fmus
@needs_rebuild
def test_statespace_with_n_2_runs_and_matches_numpy_euler(tmp_path):
    fmu_dir = fixed_statespace(tmp_path)
    res, out = cli_run(tmp_path, fmu_dir)
    assert res.returncode == 0, res.stdout + res.stderr
    s = json.loads((out / "summary.json").read_text())
    assert s["status"] == "truncated" and s["steps"] == 50
    with np.load(out / "timeseries.npz") as z:
        x, y, u = z["x"], np.stack([z["observe.x[1]"], z["observe.x[2]"]], axis=1), z["u"]
        assert "observe.x[3]" not in z.files        # the array has the n = 2 elements, not the default 3
    assert x.shape == (50, 2) and u.shape == (50, 2)
    # forward Euler at the FMU's FIXED_SOLVER_STEP = 1e-3 (as for n = 3 in test_reference_fmus), C = I, D = 0
    A, B, uc = np.array([[-1.0, 0.5], [0.0, -2.0]]), np.array([[2.0, 0.0], [0.0, -1.0]]), np.array([0.5, -1.0])
    xs, xm = [], np.zeros(2)
    for _ in range(50):
        xs.append(xm.copy())
        for _ in range(10):
            dx = np.array([sum(A[i, j] * xm[j] for j in range(2)) for i in range(2)])
            dx = np.array([dx[i] + sum(B[i, j] * uc[j] for j in range(2)) for i in range(2)])
            xm = xm + 1e-3 * dx
    assert np.max(np.abs(x - np.array(xs))) <= 1e-12
    assert np.max(np.abs(y - np.array(xs))) <= 1e-12


@needs_fmus
@needs_rebuild
def test_statespace_n_2_reset_configures_again(tmp_path):
    from plants.fmu.plant import FMUPlant, FMUPlantOptions

    fmu = fixed_statespace(tmp_path) / "fmi3" / "StateSpace.fmu"
    sv = {"m": 2, "n": 2, "r": 2, "A": [[-1.0, 0.5], [0.0, -2.0]], "B": [[2.0, 0.0], [0.0, -1.0]],
          "C": [[1.0, 0.0], [0.0, 1.0]], "D": [[0.0, 0.0], [0.0, 0.0]]}
    with FMUPlant(fmu, ["u"], ["y"], options=FMUPlantOptions(kind="cs", start_values=sv)) as plant:
        runs = []
        for _ in range(2):      # fmi3Reset returns to Instantiated: Configuration Mode again
            plant.reset()
            for k in range(5):
                y = plant.step(k * 0.01, 0.01, np.array([0.5, -1.0]))
            runs.append(np.array(y))
        assert runs[0].shape == (2,) and np.array_equal(runs[0], runs[1]) and np.all(runs[0] != 0)
