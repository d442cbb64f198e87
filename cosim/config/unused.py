"""Settings a scenario gives that the run it describes does not read.

A key that is valid but unused (an FMU's ``inputs`` on the built-in plant,
the built-in plant's disturbance on an FMU) is most often a mistake: the user
believes it changes the run.  :func:`unused_settings` lists them so that the
CLI can warn, naming each key.  Only values that differ from the defaults
count; and the CLI runs (and writes as the resolved ``scenario.toml``)
:func:`without_unused` of the scenario, so that file re-runs without a warning.
"""

from __future__ import annotations

import dataclasses

from cosim.config.scenario import PlantConfig, Scenario

#: ``[plant]`` keys the built-in plant reads; every other key is for FMU plants.
BUILTIN_PLANT_KEYS = frozenset({"kind", "a", "b", "integrator", "n_substeps", "d_amp", "d_freq", "x0", "x0_low", "x0_high",
                                "input_matrix", "input_scale", "input_offset", "u_min", "u_max", "adapt_saturated",
                                "order", "arm"})
#: ``[plant]`` keys only the built-in plant reads (an FMU has its own dynamics).
BUILTIN_ONLY_KEYS = frozenset({"d_amp", "d_freq"})
#: ``[plant]`` keys that only a plant the master integrates reads (model exchange, built-in).
SOLVER_KEYS = frozenset({"integrator", "n_substeps"})


def _changed(cfg, default) -> list[str]:
    return [f.name for f in dataclasses.fields(cfg)
            if f.metadata.get("toml", True) and getattr(cfg, f.name) != getattr(default, f.name)]


def unused_settings(scenario: Scenario, interface: str | None = None) -> list[tuple[str, str]]:
    """One message per non-default setting the run does not read.

    Parameters
    ----------
    scenario : Scenario
    interface : {"cs", "me"}, optional
        The FMU interface the run actually uses, when known (``[plant]
        interface = "auto"`` is resolved only when the FMU is opened).

    Returns
    -------
    list of (str, str)
        ``(key, message)`` with the dotted key (``"plant.d_amp"``) and a
        ``"plant.d_amp is set but ..."`` line, in field order.
    """
    p = scenario.plant
    changed = _changed(p, PlantConfig())
    out = []
    for key in changed:
        if p.kind not in ("fmu", "ssp") and key not in BUILTIN_PLANT_KEYS:
            out.append((key, f"plant.{key} is set but plant.kind is \"{p.kind}\": it applies to FMU plants only"))
        elif p.kind in ("fmu", "ssp") and key in BUILTIN_ONLY_KEYS:
            out.append((key, f"plant.{key} is set but applies to the built-in plant only (an FMU has its own dynamics)"))
        elif p.kind == "fmu" and key in SOLVER_KEYS and (interface or p.interface) == "cs":
            out.append((key, f"plant.{key} is set but the FMU runs as co-simulation, which integrates itself "
                             f"(it applies to model exchange)"))
    if p.x0 and not isinstance(p.x0, str):
        out += [(key, f"plant.{key} is set but plant.x0 gives the initial state (no draw is made)")
                for key in ("x0_low", "x0_high") if key in changed]
    return out


def without_unused(scenario: Scenario, interface: str | None = None) -> Scenario:
    """``scenario`` with every :func:`unused_settings` key back at its default: what the run reads.

    The resolved ``scenario.toml`` is written from this, so it re-runs the
    same run without a warning.
    """
    keys = [key for key, _ in unused_settings(scenario, interface)]
    default = PlantConfig()
    return scenario.replace(**{f"plant__{k}": getattr(default, k) for k in keys}) if keys else scenario
