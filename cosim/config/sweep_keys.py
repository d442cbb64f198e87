"""Sweep axes as scenario keys: which exist, which controller reads which, a point's scenario, a run's id.

The pieces :mod:`cosim.config.sweep` (the axes' parsing) and
:mod:`cosim.config.sweep_plan` (the planner) share.
"""

from __future__ import annotations

import dataclasses
import difflib
import hashlib
import json
from typing import NamedTuple

from cosim.config import scenario as sc
from cosim.errors import ConfigError
from lbkan_fmu import registry

#: Controller sub-tables: an axis under ``controller.<name>`` is read by controller ``name`` only.
CONTROLLER_TABLES = registry.tables()
MODES = ("product", "zip")


class RunSpec(NamedTuple):
    """One run of a sweep: ``params`` are the axis values it uses, resolved (``(key, value)`` pairs).

    A named tuple, not a dataclass: a plan holds up to millions of them (built in a third of the time).
    """

    index: int
    id: str
    controller: str
    seed: int
    params: tuple


def leaf_keys(obj, prefix: str = "") -> list[str]:
    """The dotted keys of every leaf field of the dataclass ``obj`` (``"plant.x0"`` ...), TOML-written ones only."""
    if dataclasses.is_dataclass(obj):
        keys = []
        for f in dataclasses.fields(obj):
            if f.metadata.get("toml", True):
                keys += leaf_keys(getattr(obj, f.name), f"{prefix}{f.name}.")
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
            close = difflib.get_close_matches(key, leaf_keys(base), n=1, cutoff=0.6)
            hint = f"; did you mean {close[0]!r}?" if close else ""
            raise ConfigError(f"sweep axis {key!r}: no such scenario key{hint}")
        obj = getattr(obj, part)
    if dataclasses.is_dataclass(obj):
        raise ConfigError(f"sweep axis {key!r}: a whole table, expected one of its keys "
                          f"(e.g. {leaf_keys(obj, key + '.')[0]!r})")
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
        for i, part in enumerate(path):
            sub = table.get(part)
            if sub is not None and not isinstance(sub, dict):       # another axis set the table to a value
                raise ConfigError(f"--set {key}: {'.'.join(path[:i + 1])} is {sub!r} at this point, not a table "
                                  f"(an axis and a key inside it cannot both be swept)")
            table[part] = dict(sub or {})
            table = table[part]
        table[last] = value
    return sc.from_dict(data, source=base.source)


def run_id(kind: str, seed: int, params) -> str:
    """``<controller>/seed<N>`` and, when the run uses axes, a hash of their resolved values."""
    if not params:
        return f"{kind}/seed{seed}"
    digest = hashlib.sha1(json.dumps(sorted(params), sort_keys=True).encode()).hexdigest()[:10]
    return f"{kind}/seed{seed}-{digest}"
