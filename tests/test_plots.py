"""Figures of run and compare folders (cosim.analysis.plots) and the KAN decomposition (cosim.analysis.decomposition)."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest
from matplotlib.image import imread

from cosim.config import scenario as sc
from cosim.analysis.decomposition import edge_curves, figure_size, kan_run, node_values, plot_decomposition
from cosim.analysis.figures import DPI, SIZES
from cosim.analysis.plots import plot_folder
from lbkan_fmu.errors import ConfigError

SCENARIO = sc.Scenario().replace(run__duration=3.0, run__snapshot_every=1.0)
KINDS = ["lbkan", "lbdnn", "lblstm", "lqr"]


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory) -> Path:
    from cosim.run.runner import execute, write_results

    folder = tmp_path_factory.mktemp("plots") / "run"
    summary, rec, _, _ = execute(SCENARIO, 0)
    write_results(folder, SCENARIO, summary, rec)
    return folder


@pytest.fixture(scope="module")
def compare_dir(tmp_path_factory) -> Path:
    from cosim.studies.compare import compare

    folder = tmp_path_factory.mktemp("plots") / "compare"
    compare(SCENARIO, KINDS, 2, 0, 2, folder)
    return folder


def check_png(path: Path, size_in) -> None:
    """A PNG of the figure size in pixels, with more than a few colours."""
    assert path.is_file(), path
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", path
    img = imread(path)
    w, h = round(size_in[0] * DPI), round(size_in[1] * DPI)
    assert img.shape[:2] == (h, w), (path.name, img.shape)
    rgb = img[..., :3].reshape(-1, 3)
    assert rgb.std(axis=0).max() > 0.02, f"{path.name} is (nearly) a single colour"
    assert len(np.unique((rgb[::7] * 255).astype(np.uint8), axis=0)) > 10, path.name


def size_of(name: str, kan=None):
    stem = name.removesuffix(".png")
    if stem.startswith("decomposition"):
        return figure_size(kan)
    return SIZES[stem.split("_seed")[0]]


def test_run_folder_plots(run_dir, tmp_path):
    out = tmp_path / "figs"
    paths = plot_folder(run_dir, out)
    names = {p.name for p in paths}
    assert {"error_norm.png", "approx_error.png", "states.png", "control.png", "theta_norm.png"} <= names
    decomposition = sorted(n for n in names if n.startswith("decomposition_t"))
    assert decomposition == ["decomposition_t1.png", "decomposition_t2.999.png"]   # early = middle, final
    assert all(p.parent == out for p in paths)
    kan, _ = kan_run(run_dir)
    for p in paths:
        check_png(p, size_of(p.name, kan))


def test_compare_folder_plots(compare_dir, tmp_path):
    paths = plot_folder(compare_dir)             # default: <folder>/plots
    names = {p.name for p in paths}
    assert all(p.parent == compare_dir / "plots" for p in paths)
    assert {"error_norm.png", "approx_error.png", "theta_norm.png", "metrics.png"} <= names
    tagged = [n for n in names if n.startswith("error_norm_seed")]
    assert len(tagged) == 1
    tag = tagged[0].removeprefix("error_norm_").removesuffix(".png")
    assert {f"approx_error_{tag}.png", f"states_{tag}.png", f"control_{tag}.png"} <= names
    assert any(n.startswith(f"decomposition_lbkan_{tag}_t") for n in names)
    # The representative run's decomposition at the snapshots its own folder's plot shows
    # (an early, a middle and the final one; README), not only the final one.
    own = {p.name.removeprefix("decomposition_")
           for p in plot_decomposition(compare_dir / "runs" / "lbkan" / tag, tmp_path)}
    shown = {n.removeprefix(f"decomposition_lbkan_{tag}_") for n in names if n.startswith("decomposition_lbkan")}
    assert shown == own and len(own) >= 2
    kan, _ = kan_run(compare_dir / "runs" / "lbkan" / "seed0")
    for p in paths:
        check_png(p, size_of(p.name, kan))


def test_failed_runs_are_left_out(compare_dir, tmp_path):
    folder = tmp_path / "compare"
    shutil.copytree(compare_dir, folder, ignore=shutil.ignore_patterns("plots"))
    doc = json.loads((folder / "summary.json").read_text())
    for entry in doc["runs"]:                 # as batch.compare records a run whose process crashed
        if entry["controller"] == "lbdnn" and entry["seed"] == 1:
            entry.update(status="failed", message="the process crashed (SIGSEGV) at t = 0.5 s")
            run = folder / "runs" / "lbdnn" / "seed1"
            shutil.rmtree(run)
            run.mkdir()
            (run / "summary.json").write_text(json.dumps({"controller": "lbdnn", "seed": 1, "status": "failed"}))
    (folder / "summary.json").write_text(json.dumps(doc))
    paths = plot_folder(folder, tmp_path / "out")
    assert {"error_norm.png", "approx_error.png"} <= {p.name for p in paths}
    for p in paths:
        if not p.name.startswith("decomposition"):
            check_png(p, size_of(p.name))


def test_edge_curves_are_the_kan_edge_functions(run_dir):
    kan, snaps = kan_run(run_dir)
    theta, lo, hi = snaps["theta"][-1], snaps["eta_min"][-1], snaps["eta_max"][-1]
    curves = edge_curves(kan, theta, lo, hi, points=37)
    assert len(curves) == sum(kan.widths[l] * kan.widths[l + 1] for l in range(kan.n_layers))
    offsets = np.cumsum([0, *kan.widths[:-2]])
    for c in curves:
        l, j, i = c["l"], c["j"], c["i"]
        assert c["eta"].shape == c["phi"].shape == (37,)
        np.testing.assert_allclose(c["phi"], kan.edge_function(theta, l, j, i, c["eta"]), rtol=0, atol=1e-14)
        assert c["eta"][0] == lo[offsets[l] + i] and c["eta"][-1] == pytest.approx(hi[offsets[l] + i])
        assert c["magnitude"] == pytest.approx(np.std(c["phi"]))
        assert c["seen"] and c["grid_range"] == kan.grid_ranges[l]
    for l in range(kan.n_layers):
        assert max(c["magnitude_rel"] for c in curves if c["l"] == l) == pytest.approx(1.0)


def test_node_values_are_the_forward_pass(run_dir):
    kan, snaps = kan_run(run_dir)
    X = np.load(run_dir / "timeseries.npz")["x"]
    theta = snaps["theta"][-1]
    values = node_values(kan, theta, X[::29])
    assert [v.shape[1] for v in values] == list(kan.widths)
    np.testing.assert_allclose(values[-1], [kan.forward(x, theta) for x in X[::29]], atol=1e-12)
    # the recorded states lie within the recorded ranges of the input nodes
    n = kan.widths[0]
    assert np.all(X >= snaps["eta_min"][-1][:n] - 1e-12) and np.all(X <= snaps["eta_max"][-1][:n] + 1e-12)


def test_decomposition_at_chosen_times(run_dir, tmp_path):
    paths = plot_decomposition(run_dir, tmp_path, times=[0.0, 1.1, 100.0])
    assert [p.name for p in paths] == ["decomposition_t0.png", "decomposition_t1.png", "decomposition_t2.999.png"]
    kan, _ = kan_run(run_dir)
    for p in paths:
        check_png(p, figure_size(kan))


def test_unseen_node_range_falls_back_to_the_grid(run_dir):
    kan, snaps = kan_run(run_dir)
    lo, hi = snaps["eta_min"][-1].copy(), snaps["eta_max"][-1].copy()
    lo[0], hi[0] = np.inf, -np.inf               # node never visited (as written before the first step)
    curves = edge_curves(kan, snaps["theta"][-1], lo, hi)
    first = [c for c in curves if c["l"] == 0 and c["i"] == 0]
    assert all(not c["seen"] and c["range"] == kan.grid_ranges[0] for c in first)


def test_missing_files_are_config_errors(run_dir, compare_dir, tmp_path):
    with pytest.raises(ConfigError, match="no such folder"):
        plot_folder(tmp_path / "nowhere")
    empty = tmp_path / "empty"
    empty.mkdir()
    with pytest.raises(ConfigError, match=r"empty: no timeseries\.npz"):
        plot_folder(empty)
    # a run folder without its time series (as a crashed run of a batch leaves it)
    partial = tmp_path / "partial"
    partial.mkdir()
    shutil.copy(run_dir / "summary.json", partial)
    with pytest.raises(ConfigError, match=r"partial: no timeseries\.npz \(is this a run folder"):
        plot_folder(partial)
    # the decomposition needs snapshots.npz …
    no_snap = tmp_path / "no_snap"
    shutil.copytree(run_dir, no_snap, ignore=shutil.ignore_patterns("plots", "snapshots.npz"))
    with pytest.raises(ConfigError, match=r"no_snap: no snapshots\.npz"):
        plot_decomposition(no_snap, tmp_path)
    # … and node ranges in it
    old = tmp_path / "old"
    shutil.copytree(run_dir, old, ignore=shutil.ignore_patterns("plots", "snapshots.npz"))
    s = np.load(run_dir / "snapshots.npz")
    np.savez(old / "snapshots.npz", t=s["t"], theta=s["theta"])
    with pytest.raises(ConfigError, match=r"snapshots\.npz: no array eta_min, eta_max"):
        plot_decomposition(old, tmp_path)
    # … of an Lb-KAN run
    with pytest.raises(ConfigError, match=r"controller is 'lbdnn'.*lbkan"):
        plot_decomposition(compare_dir / "runs" / "lbdnn" / "seed0", tmp_path)
    with pytest.raises(ConfigError, match=r"compare folder.*runs/lbkan/seed0"):
        plot_decomposition(compare_dir, tmp_path)
    # a broken file is named too
    broken = tmp_path / "broken"
    shutil.copytree(run_dir, broken, ignore=shutil.ignore_patterns("plots"))
    (broken / "timeseries.npz").write_bytes(b"not a zip")
    with pytest.raises(ConfigError, match=r"timeseries\.npz: cannot read"):
        plot_folder(broken)


def test_cli_plot_and_explain_exit_codes(tmp_path):
    import subprocess
    import sys

    run = lambda *a: subprocess.run([sys.executable, "-m", "cosim.cli", *a], capture_output=True, text=True)
    res = run("plot", str(tmp_path))
    assert res.returncode == 2 and "timeseries.npz" in res.stderr and "Traceback" not in res.stderr
    res = run("explain", str(tmp_path))
    assert res.returncode == 2 and "Traceback" not in res.stderr
