"""Issue 29 item 27: a scenario nested 600 deep (arrays, inline tables, dotted keys) is a one-line error naming
the file, for run and for sweep (whose [sweep] table is read first), not a RecursionError traceback."""

import subprocess
import sys

import pytest

DEPTH = 600


def cli(*args):
    return subprocess.run([sys.executable, "-m", "cosim.cli", *args], capture_output=True, text=True)


@pytest.mark.parametrize("name,text,fragment", [
    ("arrays", "[plant]\nx0 = " + "[" * DEPTH + "]" * DEPTH + "\n", "nested too deeply"),
    ("tables", "[plant]\nstart_values = " + "{a = " * DEPTH + "1" + "}" * DEPTH + "\n", "nested too deeply"),
    ("keys", "[plant.start_values]\n" + ".".join(["a"] * DEPTH) + " = 1\n", "plant.start_values: expected a table"),
    ("sweep", "[sweep]\nx = [" + "[" * DEPTH + "]" * DEPTH + "]\n", "nested too deeply"),
])
@pytest.mark.parametrize("command", ["run", "sweep"])
def test_a_deeply_nested_scenario_is_a_one_line_error(name, text, fragment, command, tmp_path):
    f = tmp_path / f"{name}.toml"
    f.write_text(text)
    res = cli(command, str(f), "--duration", "0.01", "--out", str(tmp_path / "o"))
    lines = res.stderr.strip().splitlines()
    assert res.returncode == 2 and len(lines) == 1 and "Traceback" not in res.stderr, res.stderr[-2000:]
    assert lines[0].startswith(f"lbkan-fmu: error: {f}: ") and fragment in lines[0]
    assert len(lines[0]) < 400                  # the value abridged, not hundreds of levels printed
