"""``compare`` with every linear rival: each runs in the fused compiled loop and reports its margins."""

import json

from cosim.config import scenario as sc
from cosim.studies.compare import compare

KINDS = ["lbkan", "lbdnn", "lblstm", "lqr", "lqi", "pid", "place", "gain_scheduled"]


def test_compare_runs_every_rival_in_a_compiled_loop(tmp_path):
    short = sc.Scenario().replace(run__duration=1.0, run__steady_from=0.5)
    res = compare(short, KINDS, 1, 0, 1, tmp_path)
    assert [r["controller"] for r in res.table] == KINDS
    for kind in KINDS:
        s = json.loads((tmp_path / "runs" / kind / "seed0" / "summary.json").read_text())
        assert (s["loop"], s["loop_reason"], s["status"]) == ("fused", "", "truncated"), kind
        if kind not in KINDS[:3]:
            assert set(s["margins"]) == {"gain_margin", "phase_margin"} and len(s["margins"]["phase_margin"]) == 4
        else:
            assert "margins" not in s
