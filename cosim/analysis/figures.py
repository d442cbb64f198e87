"""Figure helpers shared by every figure of :mod:`cosim.analysis`: canvas, sizes, colours, axes.

Figures are drawn on :class:`matplotlib.figure.Figure` objects with the Agg
canvas (:func:`new_figure`), never through pyplot, so no display and no
global state is involved; every figure kind is ``SIZES[name]`` inches at
:data:`DPI`.  Colours are fixed per controller (:data:`COLOURS`).  Norms are
drawn under a centred moving RMS (:func:`moving_rms`, :func:`window`); u(t)
on a symmetric-log axis (:func:`symlog_threshold`, :func:`symlog_axis`).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

#: Fixed colour of each controller (matplotlib's tab10 blue, red, green, grey).
COLOURS = {"lbkan": "#1f77b4", "lbdnn": "#d62728", "lblstm": "#2ca02c", "lqr": "#7f7f7f"}
_EXTRA_COLOURS = ("#ff7f0e", "#9467bd", "#8c564b", "#e377c2", "#bcbd22", "#17becf")

DPI = 100
#: Figure size (inches) of every figure kind; the PNG is ``DPI`` times this in pixels.
SIZES = {
    "error_norm": (8.0, 4.5),
    "approx_error": (8.0, 4.5),
    "theta_norm": (8.0, 4.5),
    "metrics": (8.0, 4.5),
    "states": (8.0, 8.0),
    "control": (8.0, 8.0),
}

E_LABEL = r"$\Vert e(t)\Vert$"
F_LABEL = r"$\Vert f(x)-\hat{\Phi}(t)\Vert$"
T_LABEL = r"$t$ [s]"


def colour(kind: str) -> str:
    """The colour of controller ``kind`` (fixed for the known ones, stable for others)."""
    if kind in COLOURS:
        return COLOURS[kind]
    return _EXTRA_COLOURS[sum(map(ord, kind)) % len(_EXTRA_COLOURS)]


def new_figure(size, layout: str = "constrained"):
    """A figure on the Agg canvas, independent of pyplot (and of any display or global backend)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=size, dpi=DPI, layout=layout)
    FigureCanvasAgg(fig)
    return fig


def figure(kind: str, nrows: int = 1, ncols: int = 1, sharex: bool = True):
    """A figure of kind ``kind`` (its :data:`SIZES` entry) and its axes, flat, with a light grid."""
    fig = new_figure(SIZES[kind])
    axes = fig.subplots(nrows, ncols, sharex=sharex, squeeze=False).ravel()
    for ax in axes:
        ax.grid(True, which="major", alpha=0.3)
    return fig, axes


def save(fig, path: Path) -> Path:
    """``fig`` as a PNG at :data:`DPI` (the folder created); returns ``path``."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=DPI)
    return path


def positive(v: np.ndarray) -> np.ndarray:
    """Values for a log axis: non-positive ones become NaN (gaps) rather than warnings."""
    v = np.asarray(v, dtype=float)
    return np.where(v > 0, v, np.nan)


def steady_line(ax, t0: float, steady_from: float | None, t_end: float):
    """The dotted vertical line at ``t0 + steady_from``, the start of the steady metrics."""
    if steady_from is not None and t0 + steady_from < t_end:
        ax.axvline(t0 + steady_from, color="k", lw=0.8, ls=":", alpha=0.6,
                   label=f"t = {t0 + steady_from:g} s: start of the steady-state metrics")


#: Width of the moving-RMS window as a fraction of the record.
RMS_WINDOW = 0.01


def moving_rms(v: np.ndarray, n: int) -> np.ndarray:
    """Centred moving RMS of ``v`` over ``n`` samples (fewer at the ends)."""
    v = np.asarray(v, dtype=float)
    if n <= 1 or v.size == 0:
        return np.abs(v)
    c = np.concatenate([[0.0], np.cumsum(np.where(np.isfinite(v), v * v, 0.0))])
    k = np.concatenate([[0], np.cumsum(np.isfinite(v))])
    idx = np.arange(v.size)
    lo, hi = np.maximum(idx - n // 2, 0), np.minimum(idx + (n - n // 2), v.size)
    with np.errstate(invalid="ignore", divide="ignore"):
        out = np.sqrt((c[hi] - c[lo]) / (k[hi] - k[lo]))
    out[~np.isfinite(v)] = np.nan
    return out


def window(t: np.ndarray) -> tuple[int, float]:
    """``(samples, seconds)`` of the moving-RMS window for the time vector ``t``."""
    n = max(1, round(RMS_WINDOW * t.size))
    dt = float(t[1] - t[0]) if t.size > 1 else 0.0
    return n, n * dt


def fmt(v) -> str:
    """Three significant digits, ``n/a`` for None or non-finite."""
    return "n/a" if v is None or not math.isfinite(v) else f"{v:.3g}"


def nice_ceil(v: float) -> float:
    """The smallest of 1, 2, 5 × 10^k that is >= v."""
    if not (v > 0 and math.isfinite(v)):
        return 1.0
    k = math.floor(math.log10(v))
    for m in (1, 2, 5, 10):
        if m * 10 ** k >= v * (1 - 1e-12):
            return float(m * 10 ** k)
    return float(10 ** (k + 1))


def symlog_threshold(t: np.ndarray, u: np.ndarray) -> float:
    """Linear part of the u axis: the largest |u| after the first tenth of the run (the transient)."""
    late = np.abs(u[t >= t[0] + 0.1 * (t[-1] - t[0])]) if t.size > 1 else np.abs(u)
    v = float(np.nanmax(late)) if late.size and np.isfinite(late).any() else 1.0
    return nice_ceil(v)


def symlog_axis(ax, thr: float, vmax: float) -> None:
    """Symmetric-log y axis, linear within ±thr (most of the height), with ticks in both parts."""
    from matplotlib.ticker import NullLocator

    ax.set_yscale("symlog", linthresh=thr, linscale=2.0)
    pos = [thr / 2, thr]
    m = 10 ** math.ceil(math.log10(thr * 1.0001))
    while m <= vmax * 1.0001:
        if m >= 3 * thr:
            pos.append(m)
        m *= 10
    ticks = [-v for v in reversed(pos)] + [0.0] + pos
    ax.set_yticks(ticks, [f"{v:g}" for v in ticks])
    ax.yaxis.set_minor_locator(NullLocator())
