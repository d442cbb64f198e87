"""Issue 26 leftovers: ``run`` prints the ‖θ̂‖ bound of the controller that ran (MRAC's own
``theta_bar``, not ``[controller] theta_bar``), and the disk estimate counts the ``d`` series."""

from __future__ import annotations

import numpy as np
import pytest

from cosim.cli import main
from cosim.storage import chunks

SHORT = '[run]\nduration = 0.05\nrecord_every = 1\nsnapshot_every = 0.05\n'


@pytest.mark.parametrize("kind,table,bound", [
    ("mrac", "[controller.mrac]\ntheta_bar = 7.5\n", "7.5"),     # MRAC's own ball
    ("lbkan", "", "5"),                                         # the networks' [controller] theta_bar
])
def test_run_prints_the_bound_of_the_controller_that_ran(tmp_path, capsys, kind, table, bound):
    p = tmp_path / "s.toml"
    p.write_text(SHORT + f'[controller]\nkind = "{kind}"\n' + table)
    assert main(["run", str(p), "--out", str(tmp_path / "out")]) == 0
    line = next(x for x in capsys.readouterr().out.splitlines() if x.lstrip().startswith("|theta|"))
    assert line.endswith(f"(bound {bound})"), line


def test_estimate_counts_the_d_series():
    assert chunks.estimate_bytes(10, 4, 0, 0, 0, True, has_d=True) == 10 * (2 + 4 * 7) * 8
    assert chunks.estimate_bytes(10, 4, 0, 0, 0, True) == 10 * (2 + 4 * 6) * 8


@pytest.mark.parametrize("disturbance", ['[disturbance]\nkind = "constant"\nlevel = [0.5]\n',
                                         '[disturbance]\nkind = "none"\n'])
def test_estimate_equals_what_a_run_writes(tmp_path, monkeypatch, disturbance):
    """The estimate open_sink checks equals the bytes of the per-row float series the run wrote."""
    seen = []
    real = chunks.estimate_bytes
    monkeypatch.setattr(chunks, "estimate_bytes", lambda *a, **k: seen.append(real(*a, **k)) or seen[-1])
    p = tmp_path / "s.toml"
    p.write_text(SHORT + disturbance + '[controller]\nkind = "lqr"\n')
    out = tmp_path / "out"
    assert main(["run", str(p), "--out", str(out)]) == 0
    with np.load(out / "timeseries.npz") as z, np.load(out / "snapshots.npz") as s:
        rows = z["t"].shape[0]
        per_row = [z[k].nbytes for k in z.files if z[k].dtype == np.float64 and z[k].shape[0] == rows]
        written = sum(per_row) + sum(s[k].nbytes for k in s.files)
        assert "d" in z.files or "constant" not in disturbance
    assert seen == [written]
