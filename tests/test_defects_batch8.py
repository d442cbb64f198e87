"""Issue 29, item 8: a run stopped by ``--timeout-per-run`` says the time it reached, or that it had not
stepped yet — never ``t = nan``."""

import json
import math
import re

import numpy as np

from cosim.cli import main


def test_the_message_names_the_time_reached_or_before_the_first_step():
    from cosim.run.pool import timed_out

    assert timed_out(2.0, 1.25).message == "timed out after 2 s (t = 1.25 s reached)"
    assert timed_out(0.001, math.nan).message == "timed out after 0.001 s (before the first step)"
    assert timed_out(0.5, -math.inf).message == "timed out after 0.5 s (in the first chunk of steps)"


class _Slot:
    value = math.nan


def test_a_loop_without_per_step_reports_tells_its_time_per_chunk_written(tmp_path):
    from cosim.storage import chunks

    slot = _Slot()
    chunks.report_progress_to(slot)
    try:
        sink = chunks.open_sink(tmp_path / "r", 100, 1, 100, 4, True, 8, 2)
        assert slot.value == -math.inf                    # stepping, no time written yet
        sink.append({"t": np.array([0.0, 0.001, 0.002])}, {})
        assert slot.value == 0.002
        slot.value = 0.004                                # a per-step report ahead of the chunk stays
        sink.append({"t": np.array([0.003])}, {})
        assert slot.value == 0.004
        sink.discard()
    finally:
        chunks.report_progress_to(None)


def test_compare_with_a_tiny_timeout_never_says_nan(tmp_path, capsys):
    out = tmp_path / "c"
    # 200 000 s: the compiled LQR loop (~0.3 µs a step) finishes 100 s before the pool's first 0.2-s look.
    code = main(["compare", "--runs", "1", "--controllers", "lqr", "--workers", "1", "--timeout-per-run", "0.001",
                 "--duration", "200000", "--out", str(out)])
    printed = capsys.readouterr().out
    assert code == 1
    (run,) = json.loads((out / "summary.json").read_text())["runs"]
    assert run["status"] == "failed"
    assert re.fullmatch(r"timed out after 0\.001 s \((t = [0-9.e+-]+ s reached|before the first step|"
                        r"in the first chunk of steps)\)", run["message"]), run["message"]
    assert "nan" not in printed
