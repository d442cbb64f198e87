"""The figures of a sweep folder, drawn from its ``runs.csv`` (so also with ``--keep summary``).

For every numeric axis and every metric: the metric against the axis per
controller that reads it — the mean over the runs at each value, a band
from the 10th to the 90th percentile and the median dashed — and, for a
controller that does not read the axis (Lb-DNN under a Lb-KAN gain), its
mean over all its runs as a flat line to compare with.  Other axes a
controller reads are pooled, and its legend entry says over which values.
Axes are named by :func:`cosim.analysis.axis_labels.axis_label`; the legend
sits outside the plot.  For two numeric axes, a heat map of each metric's
mean per controller, each cell showing its value and run count, the colour
bar labelled.  Failed runs and undefined metrics are left out (the title
counts the runs drawn per controller, and those left out).
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from cosim.analysis.axis_labels import axis_label
from cosim.analysis.figures import colour, new_figure, save
from cosim.errors import ConfigError
from cosim.storage.run_folder import label, read_json
from cosim.storage.sweep_files import MANIFEST, read_runs

#: Metrics drawn (those of the paper's Table I and their steady-state parts).
DRAWN = ("rms_e", "rms_f", "rms_e_ss", "rms_f_ss")
NAMES = {"rms_e": "RMS ‖e‖", "rms_f": "RMS ‖f − Φ̂‖", "rms_e_ss": "RMS ‖e‖ (steady)",
         "rms_f_ss": "RMS ‖f − Φ̂‖ (steady)"}


def is_sweep(folder: Path) -> bool:
    """A folder written by ``sweep`` with at least one axis besides seeds and controllers."""
    path = Path(folder) / MANIFEST
    if not path.is_file():
        return False
    try:
        return bool(json.loads(path.read_text(encoding="utf-8")).get("axes"))
    except (OSError, ValueError, AttributeError):
        return False


def _number(text: str):
    try:
        v = float(text)
    except (TypeError, ValueError):
        return None
    return v if math.isfinite(v) else None


def _table(rows, axis: str, metric: str) -> dict:
    """``{controller: {axis value: [metric values]}}`` over the completed runs."""
    out: dict = {}
    for r in rows:
        if r.get("status") == "failed":
            continue
        x, y = _number(r.get(axis)), _number(r.get(metric))
        if y is None:
            continue
        out.setdefault(r["controller"], {}).setdefault(x, []).append(y)
    return out


def _fmt(v: float) -> str:
    return f"{v:.3g}"


def pooled(rows, kind: str, axes, drawn) -> str:
    """What a line of ``kind`` pools: the other axes it reads with more than one value, e.g.
    ``"pooled over grid size G (Lb-KAN) = 3, 5"`` (empty when none)."""
    parts = []
    for a in axes:
        if a in drawn:
            continue
        values = sorted({v for r in rows if r["controller"] == kind and (v := _number(r.get(a))) is not None})
        if len(values) > 1:
            parts.append(f"{axis_label(a)} = {', '.join(f'{v:g}' for v in values)}")
    return f"pooled over {'; '.join(parts)}" if parts else ""


def run_counts(rows, table: dict) -> str:
    """The title's count: runs drawn per controller, and those left out (failed or metric undefined)."""
    parts = []
    for kind, pts in table.items():
        drawn = sum(len(v) for v in pts.values())
        total = sum(1 for r in rows if r["controller"] == kind)
        parts.append(f"{label(kind)} {drawn} run{'s' * (drawn != 1)}"
                     + (f" ({total - drawn} left out)" if total > drawn else ""))
    return ", ".join(parts)


def line_figure(rows, axis: str, metric: str, axes=()):
    """The figure of ``metric`` against ``axis`` (a :class:`matplotlib.figure.Figure`; None: nothing to draw).

    ``axes``: every axis of the sweep, to say what each line pools.  The
    legend is outside the plot, right of it, so it covers no line.
    """
    table = _table(rows, axis, metric)
    if not table:
        return None
    fig = new_figure((10.0, 4.5))
    ax = fig.subplots()
    ax.grid(True, alpha=0.3)
    lo_x = min((x for pts in table.values() for x in pts if x is not None), default=0.0)
    hi_x = max((x for pts in table.values() for x in pts if x is not None), default=1.0)
    for kind, pts in table.items():
        c = colour(kind)
        note = pooled(rows, kind, axes, {axis})
        note = f", {note}" if note else ""
        if list(pts) == [None]:                  # does not read this axis: its level as a reference
            ax.hlines(np.mean(pts[None]), lo_x, hi_x, colors=c, linestyles=":",
                      label=f"{label(kind)} mean, not swept{note}")
            continue
        xs = sorted(x for x in pts if x is not None)
        vals = [np.asarray(pts[x]) for x in xs]
        ax.plot(xs, [v.mean() for v in vals], "o-", color=c, label=f"{label(kind)} mean{note}")
        ax.plot(xs, [np.median(v) for v in vals], "--", color=c, alpha=0.8, label=f"{label(kind)} median")
        ax.fill_between(xs, [np.percentile(v, 10) for v in vals], [np.percentile(v, 90) for v in vals],
                        color=c, alpha=0.15, lw=0, label=f"{label(kind)} 10th–90th percentile")
    swept = sorted({x for pts in table.values() for x in pts if x is not None})
    if 1 < len(swept) <= 12:                     # the swept values themselves (no 3.25 for a grid size)
        ax.set_xticks(swept, [f"{x:g}" for x in swept])
    name = NAMES.get(metric, metric)
    ax.set_xlabel(axis_label(axis))
    ax.set_ylabel(name)
    ax.set_title(f"{name} against {axis_label(axis)}\n({run_counts(rows, table)})", fontsize=10)
    ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.02, 1.0), borderaxespad=0.0)
    return fig


def heat_figure(rows, a: str, b: str, metric: str):
    """The heat maps of ``metric``'s mean over axes ``a`` × ``b``, one per controller, each cell labelled
    with its value (and run count) and the colour bar with the quantity (None: nothing to draw)."""
    grids = {}
    for r in rows:
        x, y, v = _number(r.get(a)), _number(r.get(b)), _number(r.get(metric))
        if r.get("status") == "failed" or None in (x, y, v):
            continue
        grids.setdefault(r["controller"], {}).setdefault((x, y), []).append(v)
    if not grids:
        return None
    name = NAMES.get(metric, metric)
    fig = new_figure((5.5 * len(grids), 4.8))
    for ax, (kind, cells) in zip(fig.subplots(1, len(grids), squeeze=False).ravel(), grids.items()):
        xs, ys = sorted({k[0] for k in cells}), sorted({k[1] for k in cells})
        z = np.full((len(ys), len(xs)), np.nan)
        n = np.zeros(z.shape, dtype=int)
        for (x, y), vals in cells.items():
            z[ys.index(y), xs.index(x)] = np.mean(vals)
            n[ys.index(y), xs.index(x)] = len(vals)
        im = ax.imshow(z, origin="lower", aspect="auto", cmap="viridis")
        lo, hi = np.nanmin(z), np.nanmax(z)
        for (row, col), v in np.ndenumerate(z):
            if not np.isfinite(v):
                ax.text(col, row, "no runs", ha="center", va="center", fontsize=8, color="0.4")
                continue
            dark = hi == lo or (v - lo) / (hi - lo) < 0.6     # viridis: dark below ~60 % of the range
            ax.text(col, row, f"{_fmt(v)}\n({n[row, col]} runs)", ha="center", va="center", fontsize=9,
                    color="white" if dark else "black")
        ax.set_xticks(range(len(xs)), [f"{x:g}" for x in xs])
        ax.set_yticks(range(len(ys)), [f"{y:g}" for y in ys])
        ax.set_xlabel(axis_label(a))
        ax.set_ylabel(axis_label(b))
        ax.set_title(f"{label(kind)}: mean {name} ({int(n.sum())} runs)", fontsize=10)
        fig.colorbar(im, ax=ax, label=f"mean {name}")
    return fig


def _slug(key: str) -> str:
    return key.replace(".", "_")


def plot_sweep(folder: Path, out: Path) -> list[Path]:
    """Every figure of a sweep folder (see the module docstring); the PNG paths."""
    folder = Path(folder)
    axes = list(read_json(folder / MANIFEST).get("axes") or {})
    rows = read_runs(folder)
    if not rows:
        raise ConfigError(f"{folder}/runs.csv: no runs yet")
    numeric = [a for a in axes if any(_number(r.get(a)) is not None for r in rows)
               and all(_number(r.get(a)) is not None for r in rows if r.get(a))]
    if not numeric:
        raise ConfigError(f"{folder}: no numeric sweep axis to draw against (axes: {', '.join(axes)})")
    out.mkdir(parents=True, exist_ok=True)
    written = []
    for axis in numeric:
        for m in DRAWN:
            fig = line_figure(rows, axis, m, axes)
            written += [save(fig, out / f"sweep_{m}_vs_{_slug(axis)}.png")] if fig else []
    if len(numeric) >= 2:
        a, b = numeric[:2]
        for m in DRAWN:
            fig = heat_figure(rows, a, b, m)
            written += [save(fig, out / f"sweep_{m}_{_slug(a)}_x_{_slug(b)}.png")] if fig else []
    return written
