"""A run of an SSP system plant (``[plant] kind = "ssp"``) drawn per component: ``component_<name>.png``.

The scenario's ``[plant]`` names every signal ``component.variable`` (issue 28); each
component gets one figure with a panel per kind of signal it has in the run: the inputs the
controller drives into it (``u``), the states read from it (``x``, with ``x_d``), its drift
outputs (``f``) and its observed outputs (``observe.<label>``), each curve labelled with its
variable.  A name is split at its first dot (the rule of the plant's names: a top-level
component, or the sub-system holding it); a system connector (no dot) is drawn under ``system``.
"""

from __future__ import annotations

import re
import tomllib
from pathlib import Path

import numpy as np

from cosim.analysis.figures import T_LABEL, new_figure, save
from cosim.storage.names import SCENARIO

#: The name of the figure of a system's own connectors.
SYSTEM = "system"
_KINDS = (("inputs", "u", "driven inputs u"), ("states", "x", "states x"), ("drift", "f", "drift f(x)"),
          ("observe", None, "observed outputs"))


def split_name(name: str) -> tuple[str, str]:
    """``(component, variable)`` of a plant name: split at the first dot; a connector is :data:`SYSTEM`'s."""
    head, dot, rest = name.partition(".")
    return (head, rest) if dot else (SYSTEM, name)


def component_signals(plant: dict) -> dict[str, list[tuple[str, str, int, str]]]:
    """``{component: [(kind, series key, column, variable)]}`` of an ``ssp`` scenario's ``[plant]`` table,
    components in the order of their first name (the key ``observe.<label>`` has column −1)."""
    out: dict[str, list] = {}
    for kind, key, _ in _KINDS:
        for i, name in enumerate(plant.get(kind) or ()):
            comp, var = split_name(str(name))
            out.setdefault(comp, []).append((kind, key or f"observe.{name}", i if key else -1, var))
    return out


def _file_name(comp: str) -> str:
    return "component_" + re.sub(r"[^\w.-]", "_", comp) + ".png"


def plot_components(folder: Path, ts, out: Path, title: str) -> list[Path]:
    """The per-component figures of the run in ``folder`` (series ``ts``) into ``out``; none unless its
    scenario's plant is an SSP system."""
    try:
        plant = tomllib.loads((Path(folder) / SCENARIO).read_text(encoding="utf-8")).get("plant", {})
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError):
        return []
    if plant.get("kind") != "ssp":
        return []
    t = np.asarray(ts["t"])
    written = []
    for comp, signals in component_signals(plant).items():
        kinds = [k for k, _, _ in _KINDS if any(s[0] == k and s[1] in ts for s in signals)]
        if not kinds:
            continue
        fig = new_figure((8.0, 1.0 + 2.2 * len(kinds)))
        axes = fig.subplots(len(kinds), 1, sharex=True, squeeze=False).ravel()
        for ax, kind in zip(axes, kinds):
            ax.grid(True, which="major", alpha=0.3)
            for _, key, col, var in (s for s in signals if s[0] == kind and s[1] in ts):
                v = np.asarray(ts[key])
                v = v[:, col] if col >= 0 else v.reshape(len(t), -1)[:, 0]
                line, = ax.plot(t, v, lw=1.0, label=var)
                if kind == "states" and "xd" in ts:
                    ax.plot(t, np.asarray(ts["xd"])[:, col], color=line.get_color(), ls="--", lw=0.8)
            ax.set_ylabel(dict((k, label) for k, _, label in _KINDS)[kind])
            ax.legend(loc="upper right", fontsize="x-small", ncol=4)
        axes[0].set_title(f"Component {comp} — {title}" + ("\n(dashed: desired $x_d$)" if "states" in kinds else ""))
        axes[-1].set_xlabel(T_LABEL)
        written.append(save(fig, out / _file_name(comp)))
    return written
