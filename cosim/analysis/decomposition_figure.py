"""Drawing the KAN's functional decomposition (:mod:`cosim.analysis.decomposition` holds the data).

One block of panels per layer, left to right as the signal flows; block l
is an ``n_{l+1} × n_l`` matrix (column i: input node i, row j: output node
j).  Every panel has readable tick labels: its y axis the least and largest
φ of the edge (two ticks, each panel on its own scale, since the shapes are
the point and the magnitudes differ by orders), its x axis the range of
inputs the edge saw — the same for every panel of a column (they all read
input node i), so labelled once, under the column's bottom panel.  See
:func:`draw` and the figure's own footnote for the rest of the legend.
"""

from __future__ import annotations

import numpy as np

from cosim.analysis.figures import DPI, new_figure
from lbkan_fmu.networks.kan import KAN

PANEL_W, PANEL_H = 1.3, 0.95        # inches per edge panel: room for its tick labels at TICK_FONT
TICK_FONT = 6.5                     # points; the panels' tick labels
GAP = 1.0                           # width of the column between two layer blocks, in panels
LAYER_COLOURS = ("#1f77b4", "#9467bd", "#d62728", "#2ca02c", "#ff7f0e", "#8c564b")


def node_name(kan: KAN, l: int, i: int, inputs=None) -> str:
    """Paper notation: layer-1 inputs are the states x_i (or ``inputs[i]``: ζ's names), the last layer's
    outputs Φ̂_j."""
    if l == 0:
        return inputs[i] if inputs is not None else f"$x_{{{i + 1}}}$"
    if l == kan.n_layers:
        return rf"$\hat{{\Phi}}_{{{i + 1}}}$"
    return rf"$\eta_{{{l + 1},{i + 1}}}$"


def figure_size(kan: KAN) -> tuple[float, float]:
    """Inches of the decomposition figure of ``kan`` (the PNG is ``DPI`` times this)."""
    cols = sum(kan.widths[:-1]) + (kan.n_layers - 1) * GAP + 0.6
    rows = max(kan.widths[1:]) + 1.9
    w, h = max(6.0, cols * PANEL_W), rows * PANEL_H
    return (round(w * DPI) / DPI, round(h * DPI) / DPI)      # whole pixels


def tick(v: float) -> str:
    """A tick label: two significant digits, no ``-0``."""
    text = f"{v:.2g}"
    return "0" if text in ("-0", "0") else text


def draw(kan: KAN, edges: list[dict], title: str, inputs=None):
    """The figure (a :class:`matplotlib.figure.Figure`) of one snapshot's ``edges`` (``edge_curves``); the
    first layer's nodes named ``inputs`` (:func:`cosim.analysis.zeta_names.input_names`) when given."""
    fig = new_figure(figure_size(kan), layout=None)
    L = kan.n_layers
    max_rows = max(kan.widths[1:])
    ratios, starts = [], []          # columns: the layer blocks, separated by gap columns
    for l in range(L):
        if l:
            ratios.append(GAP)
        starts.append(len(ratios))
        ratios += [1.0] * kan.widths[l]
    W, H = fig.get_figwidth(), fig.get_figheight()
    gs = fig.add_gridspec(max_rows + 1, len(ratios), width_ratios=ratios, height_ratios=[0.35] + [1.0] * max_rows,
                          left=0.75 / W, right=1 - 0.3 / W, top=1 - 0.75 / H, bottom=0.75 / H,
                          wspace=0.45, hspace=0.42)
    by_key = {(e["l"], e["j"], e["i"]): e for e in edges}
    for l in range(L):
        n_in, n_out = kan.widths[l], kan.widths[l + 1]
        top = (max_rows - n_out) // 2 + 1
        colour = LAYER_COLOURS[l % len(LAYER_COLOURS)]
        head = fig.add_subplot(gs[0, starts[l]:starts[l] + n_in])
        head.axis("off")
        a, b = kan.grid_ranges[l]
        head.text(0.5, 1.0, f"layer {l + 1}: {n_in} → {n_out}   (grid [{a:g}, {b:g}])", ha="center", va="bottom",
                  fontsize=9, weight="bold", color=colour, transform=head.transAxes)
        for i in range(n_in):
            head.text((i + 0.5) / n_in, 0.05, node_name(kan, l, i, inputs), ha="center", va="bottom", fontsize=8,
                      transform=head.transAxes)
        for j in range(n_out):
            for i in range(n_in):
                ax = fig.add_subplot(gs[top + j, starts[l] + i])
                panel(ax, by_key[(l, j, i)], colour, x_labels=j == n_out - 1)
                if i == 0:
                    ax.set_ylabel(node_name(kan, l + 1, j), fontsize=8, rotation=0, ha="right", va="center",
                                  labelpad=3)
    fig.suptitle(title, fontsize=11, y=1 - 0.1 / H, va="top")
    fig.text(0.5, 0.06 / H, "Panel (row j, column i): the edge function φ from input node i to output node j over "
             "the inputs it saw (x ticks under each column's bottom panel: that input's seen range, the same for "
             "the whole column; y ticks: the edge's least and largest φ); opacity and width ∝ its magnitude (std "
             "of φ there, relative to the layer's largest).  Bar under each curve: the grid range (grey) and the "
             "seen inputs within it (colour); grey background: inside the grid range, white: outside.",
             ha="center", va="bottom", fontsize=7, alpha=0.85, wrap=True)
    return fig


def panel(ax, edge, colour, x_labels: bool):
    """One edge: its curve, ticks (x labelled when ``x_labels``), grid-range background and range bar."""
    from matplotlib.patches import Rectangle

    a, b = edge["grid_range"]
    lo, hi = edge["range"]
    rel = edge["magnitude_rel"]
    phi = edge["phi"]
    if hi > lo:
        width = hi - lo
        x0, x1 = lo - 0.04 * width, hi + 0.04 * width
        ax.plot(edge["eta"], phi, color=colour, lw=0.7 + 1.6 * rel, alpha=0.25 + 0.75 * rel, zorder=2)
        xt = [lo, hi]
    else:                             # a single input value: a point in the middle
        width = max(abs(lo), 1.0) * 0.1
        x0, x1 = lo - width, lo + width
        ax.plot([lo], [phi[0]], "o", ms=2.5, color=colour, alpha=0.8, zorder=2)
        xt = [lo]
    ax.axvspan(max(a, x0), min(b, x1), color="0.94", lw=0, zorder=0)
    ymin, ymax = float(np.min(phi)), float(np.max(phi))
    span = ymax - ymin
    pad = max(0.1 * span, 1e-3 * max(1.0, abs(ymax)), 1e-9)
    ax.set_ylim(ymin - pad - 0.16 * (span + 2 * pad), ymax + pad)      # room for the range bar below
    ax.set_xlim(x0, x1)
    yt = [ymin, ymax] if tick(ymin) != tick(ymax) else [ymax]
    ax.set_yticks(yt, [tick(v) for v in yt])
    ax.set_xticks(xt, [tick(v) for v in xt] if x_labels else [""] * len(xt))
    ax.tick_params(length=2, pad=1.5, labelsize=TICK_FONT, width=0.4, colors="0.3")
    ax.minorticks_off()
    for side in ax.spines.values():
        side.set_linewidth(0.4)
        side.set_color("0.6")
    # range bar (axes coordinates): the union of grid and seen range mapped to [0.06, 0.94]
    u0, u1 = min(a, lo), max(b, hi)
    frac = lambda v: 0.06 + 0.88 * (v - u0) / (u1 - u0)
    ax.add_patch(Rectangle((frac(a), 0.04), frac(b) - frac(a), 0.05, transform=ax.transAxes, color="0.75", lw=0,
                           zorder=3))
    s0, s1 = frac(lo), frac(hi)
    ax.add_patch(Rectangle((s0, 0.03), max(s1 - s0, 0.012), 0.07, transform=ax.transAxes, color=colour, lw=0,
                           alpha=0.9, zorder=4))
    if not edge["seen"]:
        ax.text(0.5, 0.5, "not seen", ha="center", va="center", fontsize=6, color="0.4", transform=ax.transAxes)
