"""The figures of a sweep folder, drawn from its ``runs.csv`` (so also with ``--keep summary``).

For every numeric axis and every metric: the metric against the axis per
controller that reads it — the mean over the runs at each value, a band
from the 10th to the 90th percentile and the median dashed — and, for a
controller that does not read the axis (Lb-DNN under a Lb-KAN gain), its
mean over all its runs as a flat line to compare with.  Other axes are
pooled.  For two numeric axes, a heat map of each metric's mean per
controller.  Failed runs and undefined metrics are left out (the count is in
the title).
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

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


def _line_figure(rows, axis: str, metric: str, path: Path) -> Path | None:
    table = _table(rows, axis, metric)
    if not table:
        return None
    fig = new_figure((8.0, 4.5))
    ax = fig.subplots()
    ax.grid(True, alpha=0.3)
    lo_x = min((x for pts in table.values() for x in pts if x is not None), default=0.0)
    hi_x = max((x for pts in table.values() for x in pts if x is not None), default=1.0)
    n = 0
    for kind, pts in table.items():
        c = colour(kind)
        if list(pts) == [None]:                  # does not read this axis: its level as a reference
            vals = pts[None]
            ax.hlines(np.mean(vals), lo_x, hi_x, colors=c, linestyles=":", label=f"{label(kind)} (not swept)")
            n += len(vals)
            continue
        xs = sorted(x for x in pts if x is not None)
        vals = [np.asarray(pts[x]) for x in xs]
        n += sum(len(v) for v in vals)
        ax.plot(xs, [v.mean() for v in vals], "o-", color=c, label=f"{label(kind)} mean")
        ax.plot(xs, [np.median(v) for v in vals], "--", color=c, alpha=0.8, label=f"{label(kind)} median")
        ax.fill_between(xs, [np.percentile(v, 10) for v in vals], [np.percentile(v, 90) for v in vals],
                        color=c, alpha=0.15, lw=0)
    ax.set_xlabel(axis)
    ax.set_ylabel(NAMES.get(metric, metric))
    ax.set_title(f"{NAMES.get(metric, metric)} against {axis} ({n} runs; band: 10th–90th percentile)")
    ax.legend(fontsize=8)
    return save(fig, path)


def _heat_figure(rows, a: str, b: str, metric: str, path: Path) -> Path | None:
    grids = {}
    for r in rows:
        x, y, v = _number(r.get(a)), _number(r.get(b)), _number(r.get(metric))
        if r.get("status") == "failed" or None in (x, y, v):
            continue
        grids.setdefault(r["controller"], {}).setdefault((x, y), []).append(v)
    if not grids:
        return None
    fig = new_figure((5.0 * len(grids), 4.5))
    for ax, (kind, cells) in zip(np.atleast_1d(fig.subplots(1, len(grids), squeeze=False)).ravel(), grids.items()):
        xs, ys = sorted({k[0] for k in cells}), sorted({k[1] for k in cells})
        z = np.full((len(ys), len(xs)), np.nan)
        for (x, y), vals in cells.items():
            z[ys.index(y), xs.index(x)] = np.mean(vals)
        im = ax.imshow(z, origin="lower", aspect="auto", cmap="viridis")
        ax.set_xticks(range(len(xs)), [f"{x:g}" for x in xs])
        ax.set_yticks(range(len(ys)), [f"{y:g}" for y in ys])
        ax.set_xlabel(a)
        ax.set_ylabel(b)
        ax.set_title(f"{label(kind)}: mean {NAMES.get(metric, metric)}")
        fig.colorbar(im, ax=ax)
    return save(fig, path)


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
            p = _line_figure(rows, axis, m, out / f"sweep_{m}_vs_{_slug(axis)}.png")
            written += [p] if p else []
    if len(numeric) >= 2:
        a, b = numeric[:2]
        for m in DRAWN:
            p = _heat_figure(rows, a, b, m, out / f"sweep_{m}_{_slug(a)}_x_{_slug(b)}.png")
            written += [p] if p else []
    return written
