"""Issue 29, sweep items: the seed axis (3), unused axes (4), malformed --set (5)."""

import subprocess
import sys

import pytest

from cosim.config import scenario as sc
from cosim.config.sweep import plan
from cosim.errors import ConfigError
from cosim.studies.sweep import Options, sweep

BASE = sc.Scenario().replace(run__duration=0.05, run__steady_from=0.02)


def cli(*args, **kw):
    return subprocess.run([sys.executable, "-m", "cosim.cli", "sweep", *args], capture_output=True, text=True, **kw)


def one_error_line(res) -> str:
    lines = [ln for ln in res.stderr.strip().splitlines() if not ln.startswith("lbkan-fmu: warning:")]
    assert res.returncode == 2 and len(lines) == 1 and "Traceback" not in res.stderr, res.stderr
    return lines[0]


# -- 3: a run.seed axis gives the seeds; with --runs > 1 it is refused ---------------------------------------

def test_a_seed_axis_gives_each_runs_seed(tmp_path):
    specs = plan(BASE, {"run.seed": [1, 2]}, "product", ["lbkan"], [0])
    assert [s.seed for s in specs] == [1, 2]
    res = sweep(BASE, {"run.seed": [1, 2]}, "product", ["lbkan"], [0], tmp_path / "s", Options(workers=1))
    assert [r["seed"] for r in res.rows] == [1, 2]
    assert res.rows[0]["rms_e"] != res.rows[1]["rms_e"]      # two draws, not one run labelled twice


def test_a_seed_axis_with_several_seeds_per_point_is_refused(tmp_path):
    with pytest.raises(ConfigError, match="'run.seed' gives each run's seed; it cannot be combined with 2 seeds"):
        plan(BASE, {"run.seed": [1, 2]}, "product", ["lbkan"], [0, 1])
    line = one_error_line(cli("--duration", "0.05", "--set", "run.seed=1,2", "--runs", "2",
                              "--out", str(tmp_path / "o")))
    assert "run.seed" in line and "--runs 2" in line
    line = one_error_line(cli("--duration", "0.05", "--set", "run.seed=1,2", "--seed", "4",
                              "--out", str(tmp_path / "o")))
    assert "--seed and the sweep axis run.seed are alternatives" in line
    assert not (tmp_path / "o").exists()


# -- 4: an axis the plant does not read is warned about (as run warns) and does not multiply the runs -------

def test_an_unused_plant_axis_is_warned_about_and_collapses(caplog):
    with caplog.at_level("WARNING", logger="cosim.config.sweep"):
        specs = plan(BASE, {"plant.start_values.mass": [1, 2], "controller.k_e": [5, 11]}, "product",
                     ["lbkan"], [0])
    assert [dict(s.params) for s in specs] == [{"controller.k_e": 5.0}, {"controller.k_e": 11.0}]
    lines = [r.getMessage() for r in caplog.records]
    assert len(lines) == 1, lines
    assert "sweep axis plant.start_values.mass: plant.start_values is set but plant.kind is \"four_state\"" \
        in lines[0] and "left out of the runs" in lines[0]
    # On an FMU plant the same axis is read: two runs.
    fmu = sc.from_dict({"plant": {"kind": "fmu", "fmu": "p.fmu", "inputs": ["u"], "states": ["x"]}})
    assert len(plan(fmu, {"plant.start_values.mass": [1, 2]}, "product", ["lbkan"], [0])) == 2


def test_the_cli_warns_for_an_unused_axis_as_run_does(tmp_path):
    res = cli("--duration", "0.05", "--set", "plant.start_values.mass=1,2", "--workers", "1",
              "--out", str(tmp_path / "o"))
    assert res.returncode == 0, res.stderr
    warn = [ln for ln in res.stderr.splitlines() if ln.startswith("lbkan-fmu: warning:")]
    assert len(warn) == 1 and "sweep axis plant.start_values.mass: plant.start_values is set but" in warn[0], \
        res.stderr
    assert len((tmp_path / "o" / "runs.csv").read_text().strip().splitlines()) == 1 + 1


# -- 5: an empty value and a key given twice are one-line errors --------------------------------------------

@pytest.mark.parametrize("text,fragment", [
    ("controller.lbkan.gamma=1,,2", "value 2 is empty"),
    ("controller.lbkan.gamma=1,2,", "an empty value"),
    ("controller.lbkan.gamma=,1", "an empty value"),
])
def test_an_empty_value_is_refused(text, fragment, tmp_path):
    from cosim.config.sweep import parse_set

    with pytest.raises(ConfigError, match=fragment):
        parse_set(text)
    line = one_error_line(cli("--duration", "0.05", "--set", text, "--out", str(tmp_path / "o")))
    assert "controller.lbkan.gamma" in line and fragment in line


def test_a_key_given_twice_is_refused(tmp_path):
    line = one_error_line(cli("--duration", "0.05", "--set", "controller.lbkan.gamma=1,2", "--set",
                              "controller.lbkan.gamma=3,4", "--out", str(tmp_path / "o")))
    assert "--set controller.lbkan.gamma is given twice" in line and "'controller.lbkan.gamma=3,4'" in line
    assert not (tmp_path / "o").exists()


def test_an_axis_and_a_key_inside_it_are_refused(tmp_path):
    """Found by the property test: a table axis set to a value, and an axis of a key inside it."""
    line = one_error_line(cli("--dry-run", "--duration", "0.01", "--set=plant.start_values=00",
                              "--set=plant.start_values.mass=1", "--out", str(tmp_path / "o")))
    assert "--set plant.start_values.mass: plant.start_values is '00' at this point, not a table" in line, line


# -- 11: sweep prints the summary table, as compare does; only the best rows when there are many -----------

def test_sweep_prints_its_summary_table(tmp_path):
    res = cli("--duration", "0.05", "--set", "controller.lbkan.gamma=2,4.2", "--controllers", "lbkan,lqr",
              "--runs", "2", "--workers", "1", "--out", str(tmp_path / "o"))
    assert res.returncode == 0, res.stderr
    lines = res.stdout.splitlines()
    head = next(i for i, ln in enumerate(lines) if ln.startswith("controller"))
    assert lines[head].split()[:4] == ["controller", "controller.lbkan.gamma", "runs", "rms_e"]
    assert set(lines[head + 1].replace(" ", "")) == {"-"}
    body = [ln.split() for ln in lines[head + 2:head + 5]]
    assert [r[:3] for r in body] == [["lbkan", "2", "2/2"], ["lbkan", "4.2", "2/2"], ["lqr", "2/2", body[2][2]]]
    assert all("±" in " ".join(r) for r in body)


def test_a_large_summary_shows_the_best_rows_only():
    from cosim.studies.sweep_cli import format_groups

    groups = [{"controller": "lbkan", "controller.k_e": float(k), "runs": 1, "count": 1,
               **{f"{m}_{s}": (30.0 - k if m == "rms_e_ss" else 1.0) if s == "mean" else float("nan")
                  for m in ("rms_e", "rms_f", "rms_e_ss", "rms_f_ss") for s in ("mean", "std")}}
              for k in range(1, 31)]
    text = format_groups(groups, ["controller.k_e"], 10.0, top=5).splitlines()
    assert len(text) == 2 + 5 + 1
    assert [r.split()[1] for r in text[2:7]] == ["30", "29", "28", "27", "26"]
    assert text[-1] == "... the 5 of lowest rms_e (t≥10s) of 30 groups shown; all in summary.csv"
