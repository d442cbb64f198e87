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

import dataclasses
import difflib
import hashlib
import json
import tomllib
from typing import NamedTuple

from cosim.config import scenario as sc
from cosim.errors import ConfigError

#: Controller sub-tables: an axis under ``controller.<name>`` is read by controller ``name`` only.
CONTROLLER_TABLES = ("lbkan", "lbdnn", "lblstm", "lqr")
MODES = ("product", "zip")
#: Keys a ``[sweep]`` table may hold besides its axes.
OPTIONS = ("mode", "controllers", "runs")


class RunSpec(NamedTuple):
    """One run of a sweep: ``params`` are the axis values it uses, resolved (``(key, value)`` pairs).

    A named tuple, not a dataclass: a plan holds up to millions of them (built in a third of the time).
    """

    index: int
    id: str
    controller: str
    seed: int
    params: tuple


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


def _leaf_keys(obj, prefix: str = "") -> list[str]:
    if dataclasses.is_dataclass(obj):
        keys = []
        for f in dataclasses.fields(obj):
            if f.metadata.get("toml", True):
                keys += _leaf_keys(getattr(obj, f.name), f"{prefix}{f.name}.")
        return keys
    return [prefix[:-1]]


def check_key(base: sc.Scenario, key: str) -> None:
    """``key`` names a scenario field (or an entry of a mapping field such as ``plant.start_values``)."""
    obj = base
    for i, part in enumerate(key.split(".")):
        if isinstance(obj, dict):
            return                          # a mapping field: any entry (the loader checks the value)
        names = [f.name for f in dataclasses.fields(obj) if f.metadata.get("toml", True)] \
            if dataclasses.is_dataclass(obj) else []
        if part not in names:
            close = difflib.get_close_matches(key, _leaf_keys(base), n=1, cutoff=0.6)
            hint = f"; did you mean {close[0]!r}?" if close else ""
            raise ConfigError(f"sweep axis {key!r}: no such scenario key{hint}")
        obj = getattr(obj, part)
    if dataclasses.is_dataclass(obj):
        raise ConfigError(f"sweep axis {key!r}: a whole table, expected one of its keys "
                          f"(e.g. {_leaf_keys(obj, key + '.')[0]!r})")
    if key in ("controller.kind",):
        raise ConfigError("sweep axis 'controller.kind': give the controllers with --controllers instead")


def reads(kind: str, key: str) -> bool:
    """Controller ``kind``'s runs use axis ``key``."""
    parts = key.split(".")
    return not (parts[0] == "controller" and len(parts) > 2 and parts[1] in CONTROLLER_TABLES and parts[1] != kind)


def with_params(base: sc.Scenario, kind: str, params) -> sc.Scenario:
    """``base`` for controller ``kind`` with the axis values ``params`` set, validated like a file."""
    data = sc.to_dict(base)
    data["controller"]["kind"] = kind
    for key, value in params:
        *path, last = key.split(".")
        table = data
        for part in path:
            table[part] = dict(table.get(part) or {})
            table = table[part]
        table[last] = value
    return sc.from_dict(data, source=base.source)


def run_id(kind: str, seed: int, params) -> str:
    """``<controller>/seed<N>`` and, when the run uses axes, a hash of their resolved values."""
    if not params:
        return f"{kind}/seed{seed}"
    digest = hashlib.sha1(json.dumps(sorted(params), sort_keys=True).encode()).hexdigest()[:10]
    return f"{kind}/seed{seed}-{digest}"


def __getattr__(name: str):
    """The planner, :mod:`cosim.config.sweep_plan` (which imports this module), as if it were here."""
    if name in ("plan", "SEED_AXIS", "check_seed_axis"):
        from cosim.config import sweep_plan

        return getattr(sweep_plan, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
