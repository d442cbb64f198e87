"""Sweep axes: which scenario fields vary, over which values, and the runs they make.

An axis is a dotted scenario key (``controller.lbkan.gamma``, ``run.step``,
``plant.start_values.mass``) with a list of values, given by a ``[sweep]``
table of the scenario file or by ``--set KEY=V1,V2,...`` (TOML values).  Axes
combine as a product (default) or zipped; seeds and controllers are axes too.
A ``controller.<network>.*`` axis is read only by that controller: a run of
another controller does not carry it, so it does not multiply that
controller's runs.  Every run's id comes from what it uses (:func:`run_id`),
so it is the same whichever other axes the sweep has.
"""

from __future__ import annotations

import tomllib

from cosim.errors import ConfigError

#: Keys a ``[sweep]`` table may hold besides its axes.
OPTIONS = ("mode", "controllers", "runs")


def parse_values(key: str, text: str) -> list:
    """The values of ``--set KEY=TEXT``: a TOML array (``[[4,6],[4,8]]``) or comma-separated TOML values.

    A word that is not a TOML value is taken as a string (``rk4,euler``).  An
    empty value (``1,,2``, ``1,2,``) is a one-line error, not dropped.
    """
    text = text.strip()
    if text and not text.startswith("[") and (text.endswith(",") or text.startswith(",")):
        raise ConfigError(f"--set {key}={text}: an empty value (a comma too many); expected V1,V2,...")
    for candidate in ((text,) if text.startswith("[") else ()) + (f"[{text}]",):
        try:
            return tomllib.loads(f"v = {candidate}")["v"]
        except tomllib.TOMLDecodeError:
            pass
    values = []
    for i, word in enumerate(w.strip() for w in text.split(",")):
        if not word:
            raise ConfigError(f"--set {key}={text}: value {i + 1} is empty (a comma too many); expected V1,V2,...")
        try:
            values.append(tomllib.loads(f"v = {word}")["v"])
        except tomllib.TOMLDecodeError:
            values.append(word)
    return values


def parse_set(text: str) -> tuple[str, list]:
    """``KEY=V1,V2,...`` as ``(key, values)``; a one-line ConfigError when malformed."""
    key, eq, values = text.partition("=")
    key = key.strip()
    if not eq or not key:
        raise ConfigError(f"--set {text!r}: expected KEY=V1,V2,... (e.g. controller.lbkan.gamma=2,4.2,10)")
    return key, parse_values(key, values)


def _flatten(table: dict, prefix: str = "") -> dict:
    out = {}
    for k, v in table.items():
        if isinstance(v, dict):
            out.update(_flatten(v, f"{prefix}{k}."))
        else:
            out[f"{prefix}{k}"] = v
    return out


def sweep_table(table: dict, source: str) -> tuple[dict, dict]:
    """A ``[sweep]`` table as ``(axes, options)``; its axes are lists of values."""
    if not isinstance(table, dict):
        raise ConfigError(f"{source}: sweep: expected a table")
    options = {k: table[k] for k in OPTIONS if k in table}
    axes = _flatten({k: v for k, v in table.items() if k not in OPTIONS})
    for key, values in axes.items():
        if not isinstance(values, list):
            raise ConfigError(f"{source}: sweep.{key}: expected a list of values, got {values!r}")
    return axes, options


# What the planner needs (cosim.config.sweep_keys) and the planner, here with the axes' parsing.
from cosim.config.sweep_keys import (CONTROLLER_TABLES, MODES, RunSpec, leaf_keys, check_key,  # noqa: E402,F401
                                     reads, run_id, with_params)
from cosim.config.sweep_plan import SEED_AXIS, check_seed_axis, plan  # noqa: E402,F401
