"""The plan of a sweep: every run once, each point checked by the loader, in microseconds per point.

Checking a point means building its scenario as a file would be loaded
(:func:`cosim.config.sweep.with_params`), a fraction of a millisecond each: a
sweep of 10⁶ points cannot afford it per point.  The checks do not need it:
a dataclass's ``__post_init__`` reads only its own fields, and the checks
across tables (:class:`cosim.config.scenario.Scenario`, the loader's
``_follow_plant``, :func:`cosim.config.unused.unused_settings`) read only the
keys of :data:`SCENARIO_READS`.  So the axes fall into *groups* — axes of one
table, joined when one of them is in :data:`SCENARIO_READS` — and a point is
valid exactly when every group's part of it is: each group's combinations
are checked once (the product of its own axes, not of all), and the points
are assembled from them.  A point of ``controller.lbkan.gamma`` × ``controller.k_e``
× ``run.step`` of 100 values each costs three checks of 100, not 10⁶.

An axis that a run does not read — another controller's table, or a setting
the plant ignores (``plant.start_values`` on the built-in plant: the warning
``run`` gives, :mod:`cosim.config.unused`) — is left out of that run, so
that it does not multiply identical runs; the second kind is logged once per
axis as a warning.
"""

from __future__ import annotations

import dataclasses
import gc
import hashlib
import itertools
import json
import logging
import math
from operator import itemgetter
from typing import NamedTuple

from cosim.config import scenario as sc
from cosim.config.sweep_keys import MODES, RunSpec, check_key, reads, with_params
from cosim.config.unused import unused_settings
from cosim.errors import ConfigError

_log = logging.getLogger("cosim.config.sweep")

#: What the checks across tables read (keep in step with ``Scenario.__post_init__``, ``_follow_plant`` and
#: ``unused_settings``; tests/test_defects_sweep_plan.py records the reads of the first).
SCENARIO_READS = ("plant", "reference.kind", "reference.times", "reference.levels", "reference.slopes",
                  "reference.square_amplitude", "reference.file", "disturbance", "run.measurement_noise",
                  "controller.kind", "controller.fmu", "controller.lbkan.widths", "controller.lbdnn.widths",
                  "controller.lqr", "controller.alpha", "controller.network_input", "controller.computed_torque",
                  "controller.pd_ff")
#: The axis that gives each run's seed (it wins over ``--seed``; more seeds per point with it are refused).
SEED_AXIS = "run.seed"
#: Above this many points the planner reports its progress.
PROGRESS_FROM = 10_000


def check_seed_axis(axes: dict, seeds) -> None:
    """A ``run.seed`` axis gives the seeds: more than one seed per point besides it is refused.

    Without this the runs would take the sweep's seeds and the axis would only
    label them (rows "seed 2" bit-identical to "seed 1").
    """
    if SEED_AXIS in axes and len(seeds) > 1:
        raise ConfigError(f"sweep axis {SEED_AXIS!r} gives each run's seed; it cannot be combined with "
                          f"{len(seeds)} seeds per point (--runs {len(seeds)} or [sweep] runs): drop one of them")


def count_runs(axes: dict, mode: str, kinds, seeds) -> int:
    """The number of runs of the sweep at most, from the axis lengths alone (nothing is built).

    An axis a controller does not read does not multiply its runs; values
    that turn out equal once resolved (``2`` and ``2.0``) are counted twice.
    """
    total = 0
    per_point = 1 if SEED_AXIS in axes else len(seeds)
    for kind in kinds:
        lengths = [len(v) for k, v in axes.items() if reads(kind, k)]
        points = (min(lengths) if lengths else 1) if mode == "zip" else math.prod(lengths)
        total += points * per_point
    return total


def check_size(axes: dict, mode: str, kinds, seeds, max_runs: int | None) -> int:
    """:func:`count_runs`, refused in one line above ``max_runs`` (``--max-runs``)."""
    n = count_runs(axes, mode, kinds, seeds)
    if max_runs is not None and n > max_runs:
        sizes = " x ".join(str(len(v)) for v in axes.values()) or "1"
        raise ConfigError(f"the sweep has {n:,} runs (axes of {sizes} values, {len(seeds)} seeds, "
                          f"{len(kinds)} controllers), more than --max-runs {max_runs:,}; give --max-runs {n} "
                          f"to run it")
    return n


def _owner(base: sc.Scenario, key: str) -> str:
    """The table whose ``__post_init__`` checks ``key`` (``plant`` for ``plant.start_values.mass``)."""
    obj, owner = base, []
    for part in key.split(".")[:-1]:
        nxt = getattr(obj, part, None) if dataclasses.is_dataclass(obj) else None
        if not dataclasses.is_dataclass(nxt):
            break
        obj = nxt
        owner.append(part)
    return ".".join(owner)


def groups(base: sc.Scenario, keys) -> list[list[str]]:
    """The axes checked together (module docstring), each group in axis order, by its first axis."""
    labels = {}
    for key in keys:
        labels[key] = {_owner(base, key)}
        if any(key == r or key.startswith(r + ".") for r in SCENARIO_READS):
            labels[key].add("<scenario>")
    out: list[list[str]] = []
    for key in keys:
        joined = [g for g in out if any(labels[key] & labels[k] for k in g)]
        merged = [k for g in joined for k in g] + [key]
        out = [g for g in out if g not in joined]
        out.append(sorted(merged, key=list(keys).index))
    return sorted(out, key=lambda g: list(keys).index(g[0]))


def resolved(scenario: sc.Scenario, key: str):
    """The value of ``key`` in ``scenario`` as the loader made it (``2`` for gamma becomes ``2.0``)."""
    value = scenario
    for part in key.split("."):
        value = value[part] if isinstance(value, dict) else getattr(value, part)
    return sc.to_dict(value) if dataclasses.is_dataclass(value) else _plain(value)


def _plain(v):
    return [_plain(x) for x in v] if isinstance(v, (tuple, list)) else v


class _Entry(NamedTuple):
    """One checked combination of a group: its ``(key, resolved value)`` pairs (unused axes left out), their
    JSON texts as the run id hashes them, and the id's tail when it is the only group."""

    params: tuple
    texts: tuple
    tail: str


def _tail(texts) -> str:
    """``-<hash>`` of :func:`cosim.config.sweep.run_id` from the pairs' JSON texts, sorted.

    Sorting the texts ``["key", value]`` sorts by key (a key's characters all come after ``"``), so the
    document is ``json.dumps(sorted(params), sort_keys=True)``, the id of a run whatever planned it.
    """
    if not texts:
        return ""
    doc = "[" + ", ".join(sorted(texts)) + "]"
    return "-" + hashlib.sha1(doc.encode()).hexdigest()[:10]


class _Checked:
    """The checked combinations of one group's axes for one controller (:class:`_Entry`).

    :meth:`at` takes the indices of the values in their axes (an int for a
    group of one axis: cheap to hash); combinations of equal values (a zipped
    sweep's repeats) are checked once.
    """

    def __init__(self, base: sc.Scenario, kind: str, keys: list, values: list, warned: set):
        self.base, self.kind, self.keys, self.values, self.warned = base, kind, keys, values, warned
        self.by_index: dict = {}
        self.by_value: dict = {}

    def at(self, index) -> _Entry:
        hit = self.by_index.get(index)
        if hit is None:
            values = tuple(v[i] for v, i in zip(self.values, index if isinstance(index, tuple) else (index,)))
            token = json.dumps(values)
            hit = self.by_value.get(token)
            if hit is None:
                hit = self.by_value[token] = self._check(values)
            self.by_index[index] = hit
        return hit

    def _check(self, values: tuple) -> _Entry:
        given = tuple(zip(self.keys, values))
        try:
            scen = with_params(self.base, self.kind, given)
        except ConfigError as exc:
            text = ", ".join(f"{k}={json.dumps(v)}" for k, v in given)
            raise ConfigError(f"sweep point {text}: {exc}") from None
        unused = {f"plant.{key}": line for key, line in unused_settings(scen)}
        kept = []
        for key, _ in given:
            top = ".".join(key.split(".")[:2])
            if top in unused:
                if key not in self.warned:
                    self.warned.add(key)
                    _log.warning("%s: sweep axis %s: %s; the axis is left out of the runs (they would be "
                                 "identical)", self.base.source, key, unused[top])
                continue
            kept.append((key, resolved(scen, key)))
        texts = tuple(f"[{json.dumps(k)}, {json.dumps(v, sort_keys=True)}]" for k, v in kept)
        return _Entry(tuple(kept), texts, _tail(texts))


def _points(parts, rows):
    """``(params, id tail)`` of every row of value indices, assembled from its groups' entries."""
    if len(parts) == 1:             # the common case: the row's indices are its only group's
        at = parts[0][0].at
        for row in rows:
            e = at(row[0] if len(row) == 1 else row)
            yield e.params, e.tail
        return
    getters = [(checked.at, itemgetter(*pos)) for checked, pos in parts]
    for row in rows:
        params, texts = (), ()
        for at, get in getters:
            e = at(get(row))
            params += e.params
            texts += e.texts
        yield params, _tail(texts)


def _seeds(params, seeds):
    for key, value in params:
        if key == SEED_AXIS:
            return (value,)
    return seeds


def plan(base: sc.Scenario, axes: dict, mode: str, kinds, seeds, max_runs: int | None = None,
         progress=None) -> list[RunSpec]:
    """Every run of the sweep, each once; every point's values checked by the loader first.

    Parameters
    ----------
    axes : dict of str to list
        Scenario keys and their values; ``mode`` ``"product"`` or ``"zip"``.
    kinds, seeds : sequence
        The controllers and the seeds of each point (a ``run.seed`` axis gives them instead).
    max_runs : int, optional
        Refuse, from the axis lengths and before anything is built, a sweep of more runs.
    progress : callable, optional
        ``progress(done, total)`` every 10⁴ points when there are more than :data:`PROGRESS_FROM`.

    Raises
    ------
    ConfigError
        An unknown key (with a suggestion), a value of the wrong type, an empty
        sweep, zipped axes of unequal length, too many runs — one line naming the axis.
    """
    if mode not in MODES:
        raise ConfigError(f"sweep mode {mode!r}: expected one of {', '.join(MODES)}")
    for key in axes:
        check_key(base, key)
    if not kinds or not seeds:
        raise ConfigError("an empty sweep: no controllers or no seeds")
    for key, values in axes.items():
        if not values:
            raise ConfigError(f"sweep axis {key!r}: no values (an empty sweep)")
    if mode == "zip" and len({len(v) for v in axes.values()}) > 1:
        raise ConfigError("zipped sweep axes of unequal length: "
                          + ", ".join(f"{k} has {len(v)}" for k, v in axes.items()))
    check_seed_axis(axes, seeds)
    total = check_size(axes, mode, kinds, seeds, max_runs)
    report = progress if progress is not None and total > PROGRESS_FROM else None
    # Millions of small tuples and no cycles among them: the cyclic collector would only walk them again and again.
    collecting = gc.isenabled()
    gc.disable()
    try:
        specs = _plan_points(base, axes, mode, kinds, seeds, total, report)
    finally:
        if collecting:
            gc.enable()
    if report is not None:
        report(total, total)
    return specs


def _plan_points(base, axes, mode, kinds, seeds, total, report) -> list[RunSpec]:
    """The runs of :func:`plan`, checked and in order (module docstring)."""
    specs, seen, warned = [], set(), set()
    done = 0
    per_point = 1 if SEED_AXIS in axes else len(seeds)
    for kind in kinds:
        keys = [k for k in axes if reads(kind, k)]
        sizes = [len(axes[k]) for k in keys]
        parts = [(_Checked(base, kind, g, [axes[k] for k in g], warned), [keys.index(k) for k in g])
                 for g in groups(base, keys)]
        if mode == "zip":
            rows = (((i,) * len(keys)) for i in range(sizes[0] if sizes else 1))
        else:
            # Every combination of a group occurs in some point: check them all first (errors first).
            for checked, pos in parts:
                for index in itertools.product(*(range(sizes[p]) for p in pos)):
                    checked.at(index[0] if len(pos) == 1 else index)
            rows = itertools.product(*(range(n) for n in sizes))
        for params, tail in _points(parts, rows):
            for seed in (_seeds(params, seeds) if per_point == 1 else seeds):
                rid = f"{kind}/seed{seed}{tail}"
                if rid not in seen:
                    seen.add(rid)
                    specs.append(RunSpec(len(specs), rid, kind, seed, params))
            done += 1
            if report is not None and done % 10_000 == 0:
                report(done * per_point, total)
    return specs
