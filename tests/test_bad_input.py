"""Issue 14's reproductions through the CLI: one line and exit 2 (or 1 for results not written), no traceback.

Scenario values are covered in tests/test_scenario.py; here: paths, init files,
outputs, write errors, the init file against the run, θ̂(0) outside the ball,
n/a for undefined metrics, the compile time, the FMU hints, the help texts.
"""

import argparse
import json
import shutil
from collections import namedtuple
from pathlib import Path

import numpy as np
import pytest

from cosim import cli
from cosim.config import scenario as sc
from cosim.storage import chunks
from cosim.storage.init_files import SearchResult, save_init
from cosim.run.build import architecture, build_network

ROOT = Path(__file__).resolve().parent.parent
FMU_SCENARIO = ROOT / "scenarios" / "four_state_fmi2_cs.toml"


def run_cli(capsys, *argv):
    code = cli.main(list(map(str, argv)))
    out, err = capsys.readouterr()
    assert "Traceback" not in err
    return code, out, err


def one_error(err: str) -> str:
    lines = [line for line in err.splitlines() if not line.startswith("lbkan-fmu: warning:")]
    assert len(lines) == 1, err
    return lines[0]


def init_file(path: Path, kind="lbkan", seed=10**6, theta=None, **entries) -> Path:
    scen = sc.Scenario()
    net, _ = build_network(scen, kind)
    theta = np.full(net.num_params, 0.01) if theta is None else theta
    save_init(path, SearchResult(theta, 1.0, 0, np.ones(3), kind, architecture(scen, kind), "h", seed, 3, 1.0, 0.1))
    if entries:        # rewrite some entries with other types
        with np.load(path) as z:
            data = {k: z[k] for k in z.files}
        data.update(entries)
        np.savez(path, **data)
    return path


@pytest.mark.parametrize("make,fragment", [
    (lambda p: np.save(p / "x.npy", np.zeros(3)) or p / "x.npy", "a single array, expected the .npz"),
    (lambda p: init_file(p / "v.npz", version=np.str_("1")), "version array('1'"),
    (lambda p: init_file(p / "v2.npz", version=np.array([1, 1])), "version array([1, 1])"),
    (lambda p: init_file(p / "a.npz", architecture=np.str_("[1, 2]")), "architecture is JSON list"),
    (lambda p: init_file(p / "a2.npz", architecture=np.str_("{bad json")), "damaged initialisation file"),
    (lambda p: p, "not an lbkan-fmu initialisation file (a folder"),
])
def test_bad_init_files(tmp_path, capsys, make, fragment):
    path = make(tmp_path)
    code, _, err = run_cli(capsys, "run", "--duration", "0.01", "--init", path, "--out", tmp_path / "out")
    assert code == 2 and fragment in one_error(err)


def test_an_init_file_for_another_network_is_an_error(tmp_path, capsys):
    f = init_file(tmp_path / "dnn.npz", "lbdnn")
    code, _, err = run_cli(capsys, "run", "--duration", "0.01", "--init", f, "--out", tmp_path / "o")
    assert code == 2 and "initialises lbdnn, but the run's controllers are lbkan" in one_error(err)
    code, _, err = run_cli(capsys, "compare", "--duration", "0.01", "--runs", "1", "--controllers", "lbkan,lqr",
                           "--init", f, "--out", tmp_path / "c")
    assert code == 2 and "initialises lbdnn, but the run's controllers are lbkan, lqr" in one_error(err)


def test_the_search_seed_is_never_an_evaluation_seed(tmp_path, capsys):
    f = init_file(tmp_path / "kan.npz", seed=4)
    code, _, err = run_cli(capsys, "run", "--duration", "0.01", "--seed", "4", "--init", f, "--out", tmp_path / "o")
    assert code == 2 and "search seed 4 is one of the evaluation seeds (4)" in one_error(err)
    code, _, err = run_cli(capsys, "compare", "--duration", "0.01", "--runs", "3", "--seed", "2",
                           "--controllers", "lbkan", "--init", f, "--out", tmp_path / "c")
    assert code == 2 and "search seed 4 is one of the evaluation seeds (2..4)" in one_error(err)
    code, _, _ = run_cli(capsys, "run", "--duration", "0.01", "--seed", "5", "--init", f, "--out", tmp_path / "o")
    assert code == 0


@pytest.mark.parametrize("argv", [
    ["run", "--duration", "0.01"],
    ["run", FMU_SCENARIO, "--duration", "0.01"],        # the FMU need not exist: the output is checked first
    ["compare", "--duration", "0.01", "--runs", "1", "--controllers", "lbkan"],
    ["fmu", "build", "faulty_fmi2"],
])
def test_out_naming_an_existing_file(tmp_path, capsys, argv):
    f = tmp_path / "a_file"
    f.write_text("keep me")
    code, _, err = run_cli(capsys, *argv, "--out", f)
    assert code == 2
    assert one_error(err) == f"lbkan-fmu: error: {f}: exists and is not a folder (expected an output folder)"
    assert f.read_text() == "keep me"


def test_init_search_out_naming_a_folder(tmp_path, capsys):
    code, _, err = run_cli(capsys, "init-search", "--controller", "lbdnn", "--candidates", "2", "--horizon", "0.01",
                           "--out", tmp_path)
    assert code == 2 and one_error(err) == f"lbkan-fmu: error: {tmp_path}: is a folder (expected a file to write)"


def test_disk_full_while_writing_the_series(tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(chunks.ChunkWriter, "_open", lambda self, path: open("/dev/full", "wb"))
    code, _, err = run_cli(capsys, "run", "--duration", "0.5", "--out", tmp_path / "o")
    assert code == 1
    assert one_error(err).startswith(f"lbkan-fmu: run failed: {tmp_path / 'o'}: cannot write the time series (")
    assert not (tmp_path / "o" / ".parts").exists()


def test_a_run_the_disk_cannot_hold_is_refused_with_the_estimate(tmp_path, capsys, monkeypatch):
    usage = namedtuple("usage", "total used free")
    monkeypatch.setattr(shutil, "disk_usage", lambda p: usage(2**40, 0, 50 * 2**30))
    code, _, err = run_cli(capsys, "run", "--duration", "5e6", "--out", tmp_path / "o")
    # 5·10^9 steps, every 10th kept: 5·10^8 rows of 30 doubles (the disturbance d among them, 111.8 GiB),
    # and a θ̂ snapshot (576 parameters, the node ranges) every 10 s: 5·10^5 of them, 2.2 GiB.
    assert code == 2 and "would write about 114.0 GiB" in one_error(err) and "50.0 GiB free" in err
    assert not (tmp_path / "o" / "summary.json").exists()


def test_a_duration_time_cannot_resolve_names_the_duration(capsys, tmp_path):
    code, _, err = run_cli(capsys, "run", "--duration", "1e11", "--out", tmp_path / "o")
    assert code == 2 and "run.duration: too large for the step 0.001" in one_error(err)


def test_a_long_duration_is_refused_only_for_the_disk(tmp_path, capsys, monkeypatch):
    usage = namedtuple("usage", "total used free")
    monkeypatch.setattr(shutil, "disk_usage", lambda p: usage(2**40, 0, 50 * 2**30))
    code, _, err = run_cli(capsys, "run", "--duration", "1e7", "--out", tmp_path / "o")
    assert code == 2 and "would write about" in one_error(err) and "50.0 GiB free" in err


def test_theta0_outside_the_ball_is_projected_and_said_once(tmp_path, capsys, caplog):
    far = init_file(tmp_path / "far.npz", theta=np.full(576, 1.0))          # norm 24 > theta_bar 5
    code, out, err = run_cli(capsys, "run", "--duration", "2", "--init", far, "--out", tmp_path / "o")
    assert code == 0
    warnings = [r.getMessage() for r in caplog.records if "projected onto the ball" in r.getMessage()]
    assert len(warnings) == 1 and "has norm 24 > theta_bar 5" in warnings[0]
    summary = json.loads((tmp_path / "o" / "summary.json").read_text())
    assert summary["theta_norm_max"] <= 5.0 and summary["rms_e"] < 10


def test_undefined_metrics_print_as_n_a(tmp_path, capsys):
    code, out, _ = run_cli(capsys, "run", "--duration", "1", "--out", tmp_path / "o")   # shorter than steady_from
    assert code == 0 and "nan" not in out
    assert "(t >= 10 s: n/a)" in out
    code, out, _ = run_cli(capsys, "compare", "--duration", "1", "--runs", "1", "--controllers", "lbkan,none",
                           "--out", tmp_path / "c")
    assert code == 0 and "nan" not in out and "n/a" in out
    assert "than none" not in out          # no '% lower than' with a controller that makes no estimate


def test_compile_time_is_kept_apart(tmp_path, capsys):
    code, _, _ = run_cli(capsys, "run", "--duration", "0.5", "--out", tmp_path / "o")
    s = json.loads((tmp_path / "o" / "summary.json").read_text())
    assert code == 0 and s["compile_s"] >= 0 and isinstance(s["compiled"], bool)
    assert s["steps_per_s"] == pytest.approx(s["steps"] / s["wall_s"])


def test_a_missing_project_fmu_names_the_build_command(tmp_path, capsys):
    scen = tmp_path / "s.toml"
    scen.write_text(FMU_SCENARIO.read_text())
    code, _, err = run_cli(capsys, "run", scen, "--duration", "0.01", "--out", tmp_path / "o")
    fmu = (tmp_path / ".." / "fmus-build" / "four_state_fmi2.fmu").resolve()
    assert code == 2
    assert one_error(err).endswith(f"build it with `lbkan-fmu fmu build --out {fmu.parent} four_state_fmi2`")


def test_fmu_states_must_be_outputs_or_locals(tmp_path, capsys, built):
    scen = tmp_path / "s.toml"
    scen.write_text(FMU_SCENARIO.read_text().replace('"../fmus-build/four_state_fmi2.fmu"',
                                                     json.dumps(str(built["four_state_fmi2"])))
                    .replace('states = ["x1", "x2", "x3", "x4"]', 'states = ["x1", "x2", "x3", "d_amp"]'))
    code, _, err = run_cli(capsys, "run", scen, "--duration", "0.01", "--out", tmp_path / "o")
    assert code == 2 and "states: 'd_amp' has causality 'parameter'; states must be outputs or locals" in err


def test_every_option_with_a_default_says_it():
    def walk(parser, name):
        for a in parser._actions:
            if isinstance(a, argparse._SubParsersAction):
                for n, sub in a.choices.items():
                    yield from walk(sub, f"{name} {n}")
            elif a.option_strings and a.dest != "help" and not a.required and a.nargs != 0:
                yield name, a

    missing = [f"{name} {a.option_strings[0]}" for name, a in walk(cli.build_parser(), "lbkan-fmu")
               if "default" not in (a.help or "")]
    assert not missing, missing


def test_a_steady_window_beyond_any_run_is_n_a_not_a_crash(tmp_path, capsys):
    # Found by the property test: steady_from = 1.8e16 s made the steady step index overflow int64.
    path = tmp_path / "s.toml"
    path.write_text("[run]\nsteady_from = 1.844675393717107e+16\nduration = 0.01\n")
    code, out, err = run_cli(capsys, "run", path, "--out", tmp_path / "o")
    assert code == 0 and "Traceback" not in err
    assert "(t >= 1.84468e+16 s: n/a)" in out
