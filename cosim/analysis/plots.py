"""Figures of a run folder or a batch (compare / reproduce) folder, as PNG files.

``plot_folder(folder, out=None)`` looks at what the folder holds and draws:

* a **run folder** (``summary.json``, ``timeseries.npz``, ``scenario.toml``
  as ``lbkan-fmu run`` writes them): ``error_norm.png`` (‖e(t)‖, the paper's
  Fig. 2), ``approx_error.png`` (‖f(x) − Φ̂(t)‖, Fig. 3, when the plant
  reports its drift), ``states.png`` (each x_i against x_{d,i}),
  ``control.png`` (u(t)), ``theta_norm.png`` (‖θ̂(t)‖ and the projection
  bound) and, for an Lb-KAN run with ``snapshots.npz``, the functional
  decomposition (Fig. 4, :mod:`cosim.analysis.decomposition`) at an early, a middle
  and the final snapshot;
* a **batch folder** (``summary.json`` with a ``runs`` list and
  ``runs/<controller>/seed<N>/`` run folders): ``error_norm.png`` and
  ``approx_error.png`` with the mean over the completed runs of each
  controller and a min–max band, on a common time grid; ``theta_norm.png``
  likewise; ``metrics.png`` (the summary table as bars, mean ± std);
  and for one *representative* seed (the one whose first controller's
  ``rms_f`` is the median, as the paper shows "one representative run"):
  ``error_norm_seed<N>.png``, ``approx_error_seed<N>.png``,
  ``states_seed<N>.png``, ``control_seed<N>.png`` with every controller on
  the same axes, and the decomposition of its Lb-KAN run.

Reading the folders is :mod:`cosim.storage`; this module draws.

Choices: norms are drawn on a log scale (the first second's transient is two
orders of magnitude above the steady part), each as a thin instantaneous
trace under a bold centred moving RMS over 1 % of the record (1 s of the
paper's 100 s), which keeps four controllers apart where the raw norms
cross every few seconds; batch means and min–max bands are of that moving
RMS, and the y range starts just below the lines (a single run's dip at a
zero crossing does not set the scale).  u(t) is on a symmetric-log scale
whose linear part covers the inputs after the first tenth of the run.  The
dotted vertical line is ``steady_from``, the start of the steady metrics.  Colours are fixed per
controller (:data:`cosim.analysis.figures.COLOURS`) in every figure.  Failed runs are left out of
the means and named in the legend and title.  Figures are drawn on
:class:`matplotlib.figure.Figure` objects with the Agg canvas, never through
pyplot, so no display and no global state is involved; every figure is
``SIZES[name]`` inches at ``DPI`` (:mod:`cosim.analysis.figures`).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from cosim.analysis.figures import (E_LABEL, F_LABEL, T_LABEL, colour, figure, fmt, moving_rms, positive, save,
                                     steady_line, symlog_axis, symlog_threshold, window)
from cosim.analysis.order2_plots import filtered_error_figure
from cosim.analysis.ssp_plots import plot_components
from cosim.storage.batch import batch_runs, controller_order, is_batch
from cosim.storage.names import SNAPSHOTS, SUMMARY, TIMESERIES
from cosim.storage.run_folder import Run, check_dir, is_run, label, scenario_values
from lbkan_fmu import registry
from lbkan_fmu.errors import ConfigError


def _norm_figure(name: str, path: Path, title: str, ylabel: str, curves: list[dict], t0, steady, t_end,
                 legend_title: str | None = None) -> Path:
    """A log-scale norm plot: per curve an optional band, an optional thin raw trace and a bold line."""
    fig, (ax,) = figure(name)
    floor = []
    for c in curves:
        if c.get("lo") is not None:
            ax.fill_between(c["t"], positive(c["lo"]), positive(c["hi"]), color=c["colour"], alpha=0.18, lw=0)
        if c.get("raw") is not None:
            ax.plot(c["t"], positive(c["raw"]), color=c["colour"], lw=0.5, alpha=0.35)
        line = positive(c["line"])
        ax.plot(c["t"], line, color=c["colour"], lw=1.5, label=c["label"])
        if np.isfinite(line).any():
            floor.append(np.nanpercentile(line, 1))
    steady_line(ax, t0, steady, t_end)
    ax.set(yscale="log", xlabel=T_LABEL, ylabel=ylabel, title=title)
    if floor:                                   # dips of single runs (zero crossings) must not set the scale
        ax.set_ylim(bottom=0.5 * min(floor))
    handles = ax.get_legend_handles_labels()[0]
    fig.legend(loc="outside lower center", ncol=2 if len(handles) > 2 else len(handles), fontsize="small",
               title=legend_title, title_fontsize="small")
    return save(fig, path)



# --------------------------------------------------------------------------- run folder
def plot_run(folder: Path, out: Path) -> list[Path]:
    """The figures of one run folder (see the module docstring)."""
    run = Run(folder)
    ts = run.ts
    t = ts["t"]
    sv = scenario_values(folder)
    t0, steady = sv.get("t0") or 0.0, sv.get("steady_from")
    status = "" if run.status in ("truncated", "unknown") else f" [{run.status}]"
    title_run = f"{run.name()}{status}"
    written = []

    s = run.summary
    n_w, w = window(t)
    how = f"thin: instantaneous; bold: moving RMS over {w:.3g} s"
    for key, norm, name, ylabel, what in (("rms_e", run.e_norm, "error_norm", E_LABEL, "Tracking error norm"),
                                          ("rms_f", run.f_norm, "approx_error", F_LABEL,
                                           "Function approximation error")):
        if key == "rms_f" and not run.has_estimate:
            continue
        v = norm()
        curve = {"t": t, "raw": v, "line": moving_rms(v, n_w), "colour": colour(run.controller),
                 "label": f"{label(run.controller)}: rms {fmt(s.get(key))} (steady part {fmt(s.get(key + '_ss'))})"}
        written.append(_norm_figure(name, out / f"{name}.png", f"{what} — {title_run}", ylabel, [curve], t0, steady,
                                    t[-1] if t.size else t0, how))

    written.append(_states_figure([run], out / "states.png", f"States and desired trajectory — {title_run}"))
    written.append(_control_figure([run], out / "control.png", f"Control input — {title_run}"))
    r_figure = filtered_error_figure(run, out / "filtered_error.png", f"Filtered error — {title_run}")
    written += [r_figure] if r_figure else []      # a second-order run's r and e
    written += plot_components(folder, ts, out, title_run)      # an SSP system's signals, per component

    if "theta_norm" in ts and np.any(ts["theta_norm"]):
        fig, (ax,) = figure("theta_norm")
        ax.plot(t, ts["theta_norm"], color=colour(run.controller), lw=1.2, label=label(run.controller))
        if sv.get("theta_bar"):
            ax.axhline(sv["theta_bar"], color="k", ls="--", lw=0.9, label=r"bound $\bar{\theta}$")
        ax.set(xlabel=T_LABEL, ylabel=r"$\Vert\hat{\theta}(t)\Vert$", title=f"Parameter norm — {title_run}")
        ax.set_ylim(bottom=0)
        ax.legend(loc="lower right")
        written.append(save(fig, out / "theta_norm.png"))

    if run.controller == registry.KAN and (Path(folder) / SNAPSHOTS).is_file():
        from cosim.analysis.decomposition import plot_decomposition

        written += plot_decomposition(folder, out)
    return written


def _states_figure(runs, path: Path, title: str) -> Path:
    ref = runs[0].ts
    n = ref["x"].shape[1]
    fig, axes = figure("states", n)
    for i, ax in enumerate(axes):
        for run in runs:
            ax.plot(run.ts["t"], run.ts["x"][:, i], color=colour(run.controller), lw=1.1, label=label(run.controller))
        ax.plot(ref["t"], ref["xd"][:, i], color="k", ls="--", lw=1.0, label="desired $x_d$")
        ax.set_ylabel(f"$x_{{{i + 1}}}$")
    fig.legend(*axes[0].get_legend_handles_labels(), loc="outside lower center", ncol=len(runs) + 1,
               fontsize="small")
    axes[-1].set_xlabel(T_LABEL)
    axes[0].set_title(title)
    return save(fig, path)


def _control_figure(runs, path: Path, title: str) -> Path:
    ref = runs[0].ts
    n = ref["u"].shape[1]
    fig, axes = figure("control", n)
    for i, ax in enumerate(axes):
        thr = max(symlog_threshold(run.ts["t"], run.ts["u"][:, i]) for run in runs)
        for run in runs:
            ax.plot(run.ts["t"], run.ts["u"][:, i], color=colour(run.controller), lw=1.0, label=label(run.controller))
        symlog_axis(ax, thr, max(float(np.nanmax(np.abs(run.ts["u"][:, i]))) for run in runs))
        ax.set_ylabel(f"$u_{{{i + 1}}}$")
    fig.legend(*axes[0].get_legend_handles_labels(), loc="outside lower center", ncol=len(runs), fontsize="small")
    axes[-1].set_xlabel(T_LABEL)
    axes[0].set_title(f"{title}\n(y: symmetric log scale, linear up to the largest |u| after the first tenth of the run)",
                      fontsize="medium")
    return save(fig, path)


# --------------------------------------------------------------------------- batch folder
def common_grid(runs) -> np.ndarray:
    """The longest time vector among ``runs`` (all runs of a batch share the step and decimation)."""
    return max((r.ts["t"] for r in runs), key=lambda t: (t[-1] - t[0]) if t.size else -np.inf)


def on_grid(t_grid: np.ndarray, t: np.ndarray, v: np.ndarray) -> np.ndarray:
    """``v(t)`` on ``t_grid``, NaN outside the run's time span (a run that ended early)."""
    if t.size == 0:
        return np.full(t_grid.shape, np.nan)
    if t.shape == t_grid.shape and np.array_equal(t, t_grid):
        return np.asarray(v, dtype=float)
    out = np.interp(t_grid, t, v)
    out[(t_grid < t[0]) | (t_grid > t[-1] + 1e-12)] = np.nan
    return out


def band(runs, values, t_grid):
    """Mean, min and max of ``values(run)`` over ``runs`` on ``t_grid`` (NaN-aware)."""
    import warnings

    stack = np.vstack([on_grid(t_grid, r.ts["t"], values(r)) for r in runs])
    with warnings.catch_warnings():              # columns where every run has ended are NaN, silently
        warnings.simplefilter("ignore", RuntimeWarning)
        return np.nanmean(stack, axis=0), np.nanmin(stack, axis=0), np.nanmax(stack, axis=0)


def representative_seed(runs):
    """The seed whose first controller's ``rms_f`` (else ``rms_e``) is the median among seeds
    where every controller completed (else among those where the first one did)."""
    kinds = controller_order(runs)
    first = kinds[0]
    ok = {}
    for r in runs:
        ok.setdefault(r.seed, {})[r.controller] = r
    complete = [s for s, d in ok.items() if all(k in d and not d[k].failed for k in kinds)]
    candidates = complete or [s for s, d in ok.items() if first in d and not d[first].failed]
    if not candidates:
        return None

    def metric(seed):
        s = ok[seed][first].summary
        for key in ("rms_f", "rms_e"):
            v = s.get(key)
            if v is not None and math.isfinite(v):
                return v
        return 0.0

    ranked = sorted(candidates, key=lambda s: (metric(s), s))
    return ranked[(len(ranked) - 1) // 2]


def plot_batch(folder: Path, out: Path) -> list[Path]:
    """The figures of a compare/reproduce folder (see the module docstring)."""
    runs = batch_runs(folder)
    kinds = controller_order(runs)
    by_kind = {k: [r for r in runs if r.controller == k] for k in kinds}
    usable = {k: [r for r in rs if not r.failed and (r.folder / TIMESERIES).is_file()] for k, rs in by_kind.items()}
    skipped = {k: len(by_kind[k]) - len(usable[k]) for k in kinds}
    if not any(usable.values()):
        raise ConfigError(f"{folder}: no completed run with a timeseries.npz under runs/ (every run failed?)")
    sv = scenario_values(folder)
    t0, steady = sv.get("t0") or 0.0, sv.get("steady_from")
    n_skipped = sum(skipped.values())
    note = f" ({n_skipped} failed run{'s' if n_skipped != 1 else ''} left out)" if n_skipped else ""
    all_ok = [r for rs in usable.values() for r in rs]
    t_grid = common_grid(all_ok)
    written = []

    def legend_label(kind, key):
        rs = usable[kind]
        vals = [r.summary.get(key) for r in rs]
        vals = [v for v in vals if v is not None and math.isfinite(v)]
        mean = f", mean rms {np.mean(vals):.3g}" if vals else ""
        fail = f", {skipped[kind]} failed" if skipped[kind] else ""
        zero = "; no estimate, Φ̂ = 0" if key == "rms_f" and all(not np.any(r.ts["phi_hat"]) for r in rs) else ""
        return f"{label(kind)} (n={len(rs)}{fail}{mean}{zero})"

    n_w, w = window(t_grid)

    def mean_band(kind_list, values, key, name, ylabel, title):
        curves = []
        for kind in kind_list:
            rs = usable[kind]
            if not rs:
                continue
            mean, lo, hi = band(rs, lambda r: moving_rms(values(r), n_w), t_grid)
            curves.append({"t": t_grid, "line": mean, "lo": lo, "hi": hi, "colour": colour(kind),
                           "label": legend_label(kind, key)})
        failed = [k for k in kind_list if not usable[k]]
        more = f"; all runs failed: {', '.join(label(k) for k in failed)}" if failed else ""
        return _norm_figure(name, out / f"{name}.png", title + note, ylabel, curves, t0, steady, t_grid[-1],
                            f"moving RMS over {w:.3g} s: mean over runs, band min–max{more}")

    def theta_band(kind_list):
        fig, (ax,) = figure("theta_norm")
        for kind in kind_list:
            mean, lo, hi = band(usable[kind], lambda r: r.ts["theta_norm"], t_grid)
            ax.fill_between(t_grid, lo, hi, color=colour(kind), alpha=0.18, lw=0)
            ax.plot(t_grid, mean, color=colour(kind), lw=1.3, label=f"{label(kind)} (n={len(usable[kind])})")
        if sv.get("theta_bar"):
            ax.axhline(sv["theta_bar"], color="k", ls="--", lw=0.9, label=r"projection bound $\bar{\theta}$")
        ax.set(xlabel=T_LABEL, ylabel=r"$\Vert\hat{\theta}(t)\Vert$", title="Parameter norm" + note)
        ax.set_ylim(bottom=0)
        fig.legend(loc="outside lower center", ncol=3, fontsize="small", title="mean over runs, band min–max",
                   title_fontsize="small")
        return save(fig, out / "theta_norm.png")

    written.append(mean_band(kinds, Run.e_norm, "rms_e", "error_norm", E_LABEL, "Tracking error norm"))
    est = [k for k in kinds if usable[k] and all(r.has_estimate for r in usable[k])]
    if est:
        written.append(mean_band(est, Run.f_norm, "rms_f", "approx_error", F_LABEL, "Function approximation error"))
    adaptive = [k for k in kinds if usable[k] and any(np.any(r.ts.get("theta_norm", 0)) for r in usable[k])]
    if adaptive:
        written.append(theta_band(adaptive))
    written.append(_metrics_figure(folder, kinds, usable, skipped, out / "metrics.png", note))

    seed = representative_seed(runs)
    if seed is not None:
        rep = [r for k in kinds for r in usable[k] if r.seed == seed]
        tag = f"seed{seed}"
        desc = f"representative run (seed {seed}, median {label(kinds[0])} rms)"
        how = f"thin: instantaneous; bold: moving RMS over {w:.3g} s"
        for key, norm, name, ylabel, what in (("rms_e", Run.e_norm, "error_norm", E_LABEL, "Tracking error norm"),
                                              ("rms_f", Run.f_norm, "approx_error", F_LABEL,
                                               "Function approximation error")):
            members = [r for r in rep if key == "rms_e" or r.has_estimate]
            if not members:
                continue
            curves = [{"t": r.ts["t"], "raw": norm(r), "line": moving_rms(norm(r), n_w), "colour": colour(r.controller),
                       "label": f"{label(r.controller)}: rms {fmt(r.summary.get(key))}"} for r in members]
            written.append(_norm_figure(name, out / f"{name}_{tag}.png", f"{what} — {desc}", ylabel, curves, t0,
                                        steady, t_grid[-1], how))
        written.append(_states_figure(rep, out / f"states_{tag}.png", f"States — {desc}"))
        written.append(_control_figure(rep, out / f"control_{tag}.png", f"Control input — {desc}"))
        kan = [r for r in rep if r.controller == registry.KAN and (r.folder / SNAPSHOTS).is_file()]
        if kan:
            from cosim.analysis.decomposition import plot_decomposition

            # An early, a middle and the final snapshot, as for a run folder.
            written += plot_decomposition(kan[0].folder, out, prefix=f"decomposition_lbkan_{tag}")
    return [p for p in written if p is not None]


def _metrics_figure(folder, kinds, usable, skipped, path: Path, note: str) -> Path:
    fig, axes = figure("metrics", 1, 2, sharex=False)
    groups = [("rms_e", "rms_e_ss", r"rms $\Vert e\Vert$"), ("rms_f", "rms_f_ss", r"rms $\Vert f-\hat{\Phi}\Vert$")]
    sv = scenario_values(folder)
    steady = sv.get("steady_from")
    width = 0.8 / max(1, len(kinds))

    def values(kind, k):
        vals = [r.summary.get(k) for r in usable[kind]]
        return np.array([v for v in vals if v is not None and math.isfinite(v)])

    for ax, (key, key_ss, ylabel) in zip(axes, groups):
        ax.grid(False)
        ax.grid(True, axis="y", alpha=0.3)
        keys = [k for k in (key, key_ss) if any(values(kind, k).size for kind in kinds)]
        names = {key: "whole run", key_ss: f"t ≥ {steady:g} s" if steady is not None else "steady part"}
        for c, kind in enumerate(kinds):
            for g, k in enumerate(keys):
                vals = values(kind, k)
                if not vals.size:
                    continue
                ax.bar(g + (c - (len(kinds) - 1) / 2) * width, vals.mean(), width * 0.95,
                       yerr=vals.std(ddof=1) if vals.size > 1 else None, capsize=3, color=colour(kind),
                       label=label(kind) if g == 0 else None)
        ax.set_xticks(range(len(keys)), [names[k] for k in keys])
        ax.set_xlim(-0.6, max(len(keys), 1) - 0.4)
        ax.set_ylabel(ylabel)
        if not keys:
            ax.text(0.5, 0.5, "no values", ha="center", va="center", transform=ax.transAxes)
    axes[0].legend(fontsize="small")
    fig.suptitle(f"Metrics per controller, mean ± std over completed runs{note}")
    return save(fig, path)


# --------------------------------------------------------------------------- entry point
def plot_folder(folder: Path, out: Path | None = None) -> list[Path]:
    """Draw every figure for a run folder or a compare/reproduce folder; return the PNG paths.

    ``out`` defaults to ``folder/plots``.  A folder that is neither is a
    :class:`ConfigError` naming the file that is missing.
    """
    folder = check_dir(folder)
    out = Path(out) if out is not None else folder / "plots"
    if is_run(folder):
        return plot_run(folder, out)
    from cosim.analysis.sweep_figures import is_sweep, plot_sweep

    if is_sweep(folder):
        return plot_sweep(folder, out)
    if is_batch(folder):
        return plot_batch(folder, out)
    if (folder / SUMMARY).is_file():
        raise ConfigError(f"{folder}: no timeseries.npz (is this a run folder? a failed run writes only summary.json)")
    raise ConfigError(f"{folder}: no timeseries.npz and no runs/ (is this a run or compare folder?)")
