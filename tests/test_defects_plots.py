"""Issue 29, item 33: the figures read well — checked on the matplotlib Figure objects, not on pixels.

The decomposition's panels have tick labels (y: the edge's least and
largest φ; x: the input's seen range under each column), none overlapping
another or another panel.  The sweep figures name their axes in words
(``controller.lbkan.gamma`` → "Γ (Lb-KAN)"), keep the legend off the plot,
count the runs per controller in the title, say what a line pools; the heat
maps write each cell's value and label the colour bar.
"""

from __future__ import annotations

import csv
import json
from itertools import combinations

import numpy as np
import pytest

from cosim.analysis.axis_labels import axis_label
from cosim.analysis.decomposition import edge_curves, kan_run
from cosim.analysis.decomposition_figure import draw, tick
from cosim.analysis.sweep_figures import heat_figure, line_figure, plot_sweep
from cosim.config import scenario as sc

GAMMA, GRID = "controller.lbkan.gamma", "controller.lbkan.grid_size"
AXES = [GAMMA, GRID]


# ----------------------------------------------------------------- the decomposition

@pytest.fixture(scope="module")
def snapshot(tmp_path_factory):
    """The final snapshot (t = 12.345 s: the last step's) of a short Lb-KAN run of the paper scenario:
    (folder, kan, edges, figure)."""
    from cosim.run.runner import execute, write_results

    scen = sc.Scenario().replace(run__duration=12.346, run__snapshot_every=5.0)
    folder = tmp_path_factory.mktemp("decomp") / "run"
    summary, rec, _, _ = execute(scen, 0)
    write_results(folder, scen, summary, rec)
    kan, snaps = kan_run(folder)
    edges = edge_curves(kan, snaps["theta"][-1], snaps["eta_min"][-1], snaps["eta_max"][-1])
    return folder, kan, edges, draw(kan, edges, "test")


def panels(fig):
    """The edge panels, in the order of ``edge_curves`` (the layer headings have no axis)."""
    return [ax for ax in fig.axes if ax.axison]


def texts(labels):
    return [t.get_text() for t in labels]


def test_every_panel_has_its_phi_range_as_y_tick_labels(snapshot):
    _, kan, edges, fig = snapshot
    axes = panels(fig)
    assert len(axes) == len(edges) == 64
    for ax, e in zip(axes, edges):
        lo, hi = float(np.min(e["phi"])), float(np.max(e["phi"]))
        assert texts(ax.get_yticklabels()) == ([tick(lo), tick(hi)] if tick(lo) != tick(hi) else [tick(hi)])
        assert np.allclose(ax.get_yticks(), [lo, hi] if tick(lo) != tick(hi) else [hi])
        assert all(t.get_fontsize() >= 6 for t in ax.get_yticklabels())


def test_each_column_has_its_input_range_as_x_tick_labels_under_its_bottom_panel(snapshot):
    _, kan, edges, fig = snapshot
    for ax, e in zip(panels(fig), edges):
        lo, hi = e["range"]
        bottom = e["j"] == kan.widths[e["l"] + 1] - 1
        assert np.allclose(ax.get_xticks(), [lo, hi])
        assert texts(ax.get_xticklabels()) == ([tick(lo), tick(hi)] if bottom else ["", ""])
        assert tick(lo) != tick(hi)


def test_tick_labels_overlap_nothing_and_stay_in_the_figure(snapshot):
    _, kan, edges, fig = snapshot
    fig.canvas.draw()
    r = fig.canvas.get_renderer()
    axes = panels(fig)
    boxes = []                              # (owner, bbox) of every tick label and row name
    for k, ax in enumerate(axes):
        for t in ax.get_xticklabels() + ax.get_yticklabels() + [ax.yaxis.label]:
            if t.get_text():
                boxes.append((k, t.get_window_extent(r)))
    frame = fig.bbox
    for k, b in boxes:
        assert frame.x0 <= b.x0 and b.x1 <= frame.x1 and frame.y0 <= b.y0 and b.y1 <= frame.y1, (k, b)
        for m, ax in enumerate(axes):
            assert m == k or not b.overlaps(ax.get_window_extent(r)), (k, m)
    for (k, a), (m, b) in combinations(boxes, 2):
        assert not a.overlaps(b), (k, m, a, b)


def test_the_title_and_explain_give_the_snapshot_time_the_file_name_gives(snapshot, tmp_path, monkeypatch):
    """The file ``decomposition_t12.345.png`` said "t = 12.35 s" (and t99.999 said "t = 100 s")."""
    import cosim.analysis.decomposition as dec
    from cosim.analysis.explain import _header

    titles = []
    monkeypatch.setattr(dec, "draw_decomposition", lambda kan, th, lo, hi, title, path, points, inputs=None: titles.append(title)
                        or path)
    folder = snapshot[0]
    paths = dec.plot_decomposition(folder, tmp_path, times=[12.345])
    assert [p.name for p in paths] == ["decomposition_t12.345.png"]
    assert "θ̂ at t = 12.345 s" in titles[0], titles
    head = _header({"widths": [4, 6, 4, 4], "seed": 3, "t": 99.999, "theta_norm": 3.98, "samples": 10000,
                    "counts": {"edges": 64, "fit": 49, "constant": 10, "pruned": 10, "spline": 5},
                    "r2_threshold": 0.99, "prune": 0.02})
    assert head[0].startswith("Lb-KAN [4, 6, 4, 4], seed 3: θ̂ at t = 99.999 s (‖θ̂‖ = 3.98)")


# ----------------------------------------------------------------- the sweep

def rows(failed=0):
    """runs.csv rows of a sweep over Γ × grid size (Lb-KAN, 2 seeds) with Lb-DNN reading neither."""
    out = []
    for g in (2.0, 4.2, 10.0):
        for n in (3, 5):
            for seed in (0, 1):
                out.append({"controller": "lbkan", "seed": str(seed), GAMMA: str(g), GRID: str(n),
                            "rms_e": str(1.0 + 0.1 * g + 0.01 * n + 0.001 * seed), "rms_f": "2.0",
                            "rms_e_ss": "", "rms_f_ss": "", "status": "ok"})
    for seed in (0, 1):
        out.append({"controller": "lbdnn", "seed": str(seed), GAMMA: "", GRID: "", "rms_e": str(1.5 + seed),
                    "rms_f": "3.0", "rms_e_ss": "", "rms_f_ss": "", "status": "ok"})
    for r in out[:failed]:
        r.update(status="failed", rms_e="")
    return out


def test_axis_names_come_from_one_table_with_a_fallback():
    assert axis_label(GAMMA) == "Γ (Lb-KAN)"
    assert axis_label("controller.lbdnn.gamma") == "Γ (Lb-DNN)"
    assert axis_label(GRID) == "grid size G (Lb-KAN)"
    assert axis_label("controller.lbdnn.widths") == "widths (Lb-DNN)"       # not in the table
    assert axis_label("plant.start_values.mass") == "plant.start_values.mass"


def test_line_figure_names_axes_counts_runs_per_controller_and_says_what_it_pools():
    fig = line_figure(rows(failed=1), GAMMA, "rms_e", AXES)
    ax = fig.axes[0]
    assert ax.get_xlabel() == "Γ (Lb-KAN)" and ax.get_ylabel() == "RMS ‖e‖"
    title = ax.get_title()
    assert "Lb-KAN 11 runs (1 left out)" in title and "Lb-DNN 2 runs" in title and "13 runs" not in title
    legend = texts(ax.get_legend().get_texts())
    assert "Lb-KAN mean, pooled over grid size G (Lb-KAN) = 3, 5" in legend
    assert "Lb-DNN mean, not swept" in legend
    other = line_figure(rows(), GRID, "rms_e", AXES).axes[0]
    assert other.get_xlabel() == "grid size G (Lb-KAN)"
    assert texts(other.get_xticklabels()) == ["3", "5"] and texts(ax.get_xticklabels()) == ["2", "4.2", "10"]
    assert "Lb-KAN mean, pooled over Γ (Lb-KAN) = 2, 4.2, 10" in texts(other.get_legend().get_texts())
    alone = [r for r in rows() if r[GRID] in ("", "3")]                  # one grid size: nothing pooled
    assert "Lb-KAN mean" in texts(line_figure(alone, GAMMA, "rms_e", AXES).axes[0].get_legend().get_texts())


def test_the_legend_is_off_the_plot_and_in_the_figure():
    fig = line_figure(rows(), GAMMA, "rms_e", AXES)
    fig.canvas.draw()
    r = fig.canvas.get_renderer()
    ax = fig.axes[0]
    box = ax.get_legend().get_window_extent(r)
    assert not box.overlaps(ax.get_window_extent(r))
    assert fig.bbox.x0 <= box.x0 and box.x1 <= fig.bbox.x1 and fig.bbox.y0 <= box.y0 and box.y1 <= fig.bbox.y1


def test_heat_map_cells_hold_their_values_and_the_colour_bar_is_labelled():
    data = rows()
    fig = heat_figure(data, GAMMA, GRID, "rms_e")
    ax = fig.axes[0]
    assert ax.get_xlabel() == "Γ (Lb-KAN)" and ax.get_ylabel() == "grid size G (Lb-KAN)"
    assert ax.images[0].colorbar.ax.get_ylabel() == "mean RMS ‖e‖"
    cells = {(round(t.get_position()[0]), round(t.get_position()[1])): t.get_text() for t in ax.texts}
    assert len(cells) == 6
    for col, g in enumerate((2.0, 4.2, 10.0)):
        for row, n in enumerate((3, 5)):
            mean = np.mean([float(r["rms_e"]) for r in data if r[GAMMA] == str(g) and r[GRID] == str(n)])
            assert cells[col, row] == f"{mean:.3g}\n(2 runs)"
    assert ax.get_title() == "Lb-KAN: mean RMS ‖e‖ (12 runs)"


def test_plot_sweep_draws_the_labelled_figures_from_a_folder(tmp_path):
    data = rows()
    with open(tmp_path / "runs.csv", "w", newline="", encoding="utf-8") as fh:
        w = csv.DictWriter(fh, fieldnames=list(data[0]))
        w.writeheader()
        w.writerows(data)
    (tmp_path / "manifest.json").write_text(json.dumps({"axes": {GAMMA: [2, 4.2, 10], GRID: [3, 5]}}))
    names = sorted(p.name for p in plot_sweep(tmp_path, tmp_path / "plots"))
    assert names == sorted(["sweep_rms_e_vs_controller_lbkan_gamma.png", "sweep_rms_f_vs_controller_lbkan_gamma.png",
                            "sweep_rms_e_vs_controller_lbkan_grid_size.png",
                            "sweep_rms_f_vs_controller_lbkan_grid_size.png",
                            "sweep_rms_e_controller_lbkan_gamma_x_controller_lbkan_grid_size.png",
                            "sweep_rms_f_controller_lbkan_gamma_x_controller_lbkan_grid_size.png"])
