"""Issue 27 item 4: a position loop on the Reference FMU StateSpace (FMI 3.0) as a mass–spring–damper.

``scenarios/statespace_msd.toml``: n = 2 states ``[q; q̇]``, one force input, the structural
parameters set in Configuration Mode; the second-order Lb-KAN tracks a 0.5-amplitude sinusoid with a
steady rms_e ≤ 1e-2.  The shipped StateSpace.fmu refuses structural values (its setUInt64 bug,
tests/test_defects_fmu_structural.py), so the run uses it rebuilt from its own sources.
"""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path

import numpy as np
import pytest

from cosim import cli
from tests.fmu_access import reference_fmus

ROOT = Path(__file__).resolve().parents[1]
REFERENCE = reference_fmus("fmi3/StateSpace.fmu")


def fixed_statespace(folder: Path) -> Path:
    """A folder holding ``fmi3/StateSpace.fmu`` rebuilt with its structural-parameter check fixed."""
    try:        # the shared rebuild (fmus/statespace_fixed.py), where the tree has it
        from fmus.statespace_fixed import build_fixed_statespace
    except ImportError:
        from tests.test_defects_fmu_structural import _fixed_statespace

        return _fixed_statespace(folder)
    build_fixed_statespace(REFERENCE.folder / "fmi3" / "StateSpace.fmu", folder / "fixed")
    return folder / "fixed"


@REFERENCE.skipif()
@pytest.mark.skipif(sys.platform != "linux" or os.uname().machine != "x86_64", reason="rebuilds the x86_64-linux binary")
def test_mass_spring_damper_position_loop_tracks(tmp_path, capsys):
    fmu_dir = fixed_statespace(tmp_path)
    out = tmp_path / "run"
    code = cli.main(["run", str(ROOT / "scenarios" / "statespace_msd.toml"), "--fmu-dir", str(fmu_dir),
                     "--out", str(out)])
    assert code == 0, capsys.readouterr().err
    s = json.loads((out / "summary.json").read_text())
    assert s["status"] == "truncated" and s["steps"] == 10_000
    assert s["rms_e_ss"] <= 1e-2            # the position q against the 0.5-amplitude sinusoid
    with np.load(out / "timeseries.npz") as z:
        x, xd, e, r, u = z["x"], z["xd"], z["e"], z["r"], z["u"]
    assert x.shape[1] == 2 and e.shape[1] == 1 and r.shape == e.shape and u.shape[1] == 1
    assert np.array_equal(e[:, 0], x[:, 0] - xd[:, 0])
    assert np.allclose(r[:, 0], (x[:, 1] - xd[:, 1]) + 5.0 * e[:, 0], rtol=0, atol=1e-15)
    assert np.max(np.abs(xd[:, 0])) == pytest.approx(0.5, abs=1e-3)


@REFERENCE.skipif()
@pytest.mark.skipif(sys.platform != "linux" or os.uname().machine != "x86_64", reason="rebuilds the x86_64-linux binary")
def test_compiled_fmu_loop_equals_the_generic_loop(tmp_path):
    from cosim.config import scenario as sc
    from cosim.run.runner import execute

    scen = sc.load(ROOT / "scenarios" / "statespace_msd.toml", fmu_dir=fixed_statespace(tmp_path))
    scen = scen.replace(run__duration=2.0, run__record_every=7, run__steady_from=1.0)
    fast, rec_c, _, _ = execute(scen, 0)
    slow, rec_g, _, _ = execute(scen, 0, fast=False)
    assert (fast["loop"], slow["loop"]) == ("fmu-compiled", "generic"), fast["loop_reason"]
    for key in ("x", "xd", "u", "e", "r", "phi_hat", "theta_norm"):
        assert np.array_equal(getattr(rec_c, key), getattr(rec_g, key)), key
    for key in ("rms_e", "rms_e_ss", "theta_norm_max", "control_effort", "u_variation"):
        assert fast[key] == slow[key], key
