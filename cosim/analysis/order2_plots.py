"""The figure a second-order run adds (``[plant] order = 2``, docs/method.md §3.1): the filtered error.

``filtered_error.png``: per position, ``r = ė + α e`` (the quantity the update law adapts on) with the
position error ``e = q − qd`` beside it; ``states.png`` already shows ``q``, ``q̇`` against ``qd``,
``q̇d`` and ``control.png`` the forces or torques τ.
"""

from __future__ import annotations

from pathlib import Path

from cosim.analysis.figures import T_LABEL, colour, figure, save
from cosim.storage.run_folder import label


def filtered_error_figure(run, path: Path, title: str) -> Path | None:
    """``filtered_error.png`` of one run (a :class:`cosim.storage.run_folder.Run`); None for order 1 (no ``r``)."""
    ts = run.ts
    if "r" not in ts or not ts["r"].size:
        return None
    n = ts["r"].shape[1]
    fig, axes = figure("states", n)
    for i, ax in enumerate(axes):
        ax.plot(ts["t"], ts["r"][:, i], color=colour(run.controller), lw=1.1,
                label=f"{label(run.controller)}: $r = \\dot e + \\alpha e$")
        ax.plot(ts["t"], ts["e"][:, i], color="k", ls="--", lw=0.9, label="$e = q - q_d$")
        ax.axhline(0.0, color="0.5", lw=0.6)
        ax.set_ylabel(f"$r_{{{i + 1}}}$, $e_{{{i + 1}}}$")
    fig.legend(*axes[0].get_legend_handles_labels(), loc="outside lower center", ncol=2, fontsize="small")
    axes[-1].set_xlabel(T_LABEL)
    axes[0].set_title(title)
    return save(fig, path)
