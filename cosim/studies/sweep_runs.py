"""The worker side of a batch: one run of a sweep (or a compare) from its spec, and its table row.

:func:`run_spec` runs in a worker process (the local pool of
:mod:`cosim.run.pool` or a Dask worker): it builds the run's scenario from
the base and the axis values it uses (cached, since thousands of runs share
a few points), runs it and, with ``keep = "all"``, writes its folder under a
temporary name renamed when complete, so that a folder under its final name
is always whole.  What comes back is the run's row of ``runs.csv``.
"""

from __future__ import annotations

import json
import math
import shutil
from pathlib import Path

from cosim.config import scenario as sc
from cosim.config.sweep_keys import with_params
from lbkan_fmu import registry
from cosim.storage.names import RUNS
from cosim.storage.sweep_files import SWEEP_METRICS
from cosim.run.isolate import ProgressObserver
from cosim.run.build import setup
from cosim.run.runner import execute
from cosim.run.runner import run_folder as run_folder_of

KEEP = ("all", "summary")


def _execute(scenario, kind, seed, out, progress):
    if out is not None:             # streamed into its folder: bounded memory, and a crash keeps its chunks
        return run_folder_of(scenario, seed, out, kind, progress)
    fmu = scenario.plant.kind == "fmu"
    observers = [ProgressObserver(progress)] if progress is not None and fmu else []
    summary, _, _, _ = execute(scenario, seed, kind=kind, observers=observers)
    return summary


def check_task(scenario: sc.Scenario, kinds, seed: int, progress=None) -> None:
    """Build (and free) every controller once, so that configuration errors surface before the batch."""
    for kind in kinds:
        setup(scenario, seed, kind).plant.close()


def warm_up(scenario: sc.Scenario, kinds) -> None:
    """Load every kernel and module the runs need into this process before forking.

    The workers are forked from it and inherit the loaded machine code, so
    each run starts at once instead of loading the JIT cache (and importing
    python-control) again.  A one-step run on the built-in plant; for FMU
    plants only the imports, so that no FMU code runs in the parent.
    """
    one_step = scenario.replace(run__duration=scenario.run.step)
    for kind in kinds:
        if scenario.plant.kind == "four_state":
            execute(one_step, 0, kind=kind)
        elif registry.has_role(kind, registry.LINEAR):
            import lbkan_fmu.linear  # noqa: F401


def run_folder(out: Path, run_id: str) -> Path:
    return Path(out) / RUNS / run_id


def temporary(folder: Path) -> Path:
    """The name a run folder is written under until it is complete."""
    return folder.with_name(f".{folder.name}.tmp")


def row(spec: tuple, summary: dict) -> dict:
    """The ``runs.csv`` row of a run: id, controller, seed, axis values, metrics, status, timing."""
    index, rid, kind, seed, params = spec
    out = {"id": rid, "controller": kind, "seed": seed, **dict(params)}
    for m in SWEEP_METRICS:
        v = summary.get(m)
        out[m] = v if isinstance(v, (int, float)) else math.nan
    for k in ("status", "message", "steps", "t_end", "wall_s"):
        out[k] = summary.get(k)
    return out


#: The base scenario of the runs in this worker and the scenarios of its points (a few, for many runs).
_CACHE: dict = {"base": None, "points": {}}


def _scenario(base: sc.Scenario, kind: str, params) -> sc.Scenario:
    if _CACHE["base"] is not base and _CACHE["base"] != base:
        _CACHE["base"], _CACHE["points"] = base, {}
    key = (kind, json.dumps(params))
    if key not in _CACHE["points"]:
        _CACHE["points"][key] = with_params(base, kind, params)
    return _CACHE["points"][key]


def run_spec(shared: tuple, spec: tuple, progress=None) -> dict:
    """One run of a sweep from ``spec = (index, id, controller, seed, params)``; its row.

    ``shared = (base scenario, output folder, keep)``, handed to each worker once.
    """
    base, out, keep = shared
    index, rid, kind, seed, params = spec
    scenario = _scenario(base, kind, params)
    if keep == "summary":
        return row(spec, _execute(scenario, kind, seed, None, progress))
    final = run_folder(out, rid)
    tmp = temporary(final)
    shutil.rmtree(tmp, ignore_errors=True)
    summary = _execute(scenario, kind, seed, tmp, progress)
    shutil.rmtree(final, ignore_errors=True)
    tmp.rename(final)
    return row(spec, summary)


def failed_message(result) -> str:
    """Why a run whose process did not return a summary failed."""
    if result.status == "crashed":
        return f"the process crashed ({result.signal_name}) {result.where}"
    return result.message.strip().splitlines()[-1] if result.message else result.status


def failed_row(spec: tuple, result) -> dict:
    return row(spec, {"status": "failed", "message": failed_message(result)})
