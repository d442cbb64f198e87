"""Initialisation files of ``lbkan-fmu init-search`` (docs/method.md §6): written, read and checked here.

:class:`SearchResult` is what a search found and what a file holds;
:func:`save_init` writes it (the format), :func:`read_init` reads it back and
:func:`load_init` returns its ``θ̂(0)`` after checking it against the network
it is loaded into — handed its kind, architecture (a JSON-ready dict,
:func:`cosim.run.build.architecture`) and parameter count, so that nothing
here builds a controller.
"""

from __future__ import annotations

import json
import os
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from cosim.errors import ConfigError

#: ``format`` entry of an initialisation file and the layout version written and read here.
FILE_FORMAT, FILE_VERSION = "lbkan-fmu init", 1


@dataclass(frozen=True, eq=False)
class SearchResult:
    """Outcome of :func:`cosim.studies.init_search.search`, and what an initialisation file holds.

    ``theta0`` (p,) the best candidate, ``cost`` its ``J``, ``index`` its row
    in the draw; ``costs`` (C,) every candidate's ``J`` (``inf``: diverged);
    ``kind`` and ``architecture`` (:func:`cosim.run.build.architecture`);
    ``scenario_hash`` and ``scenario_toml`` of the normalised scenario
    (:func:`cosim.studies.init_search.normalised`); ``search_seed``,
    ``candidates``, ``horizon`` (s); ``wall_s`` the search's wall time;
    ``init_range`` ``(init_low, init_high)``; ``step`` the control step (s);
    ``screened``: ``costs`` are screening ``J`` (:mod:`cosim.studies.screening`), the candidates
    ``verified`` (K,) re-scored by the exact loop with exact ``J`` ``verified_costs`` (K,), ``cost``
    the winner's exact ``J``; not ``screened``: every ``J`` exact, ``verified`` empty.
    """

    theta0: np.ndarray
    cost: float
    index: int
    costs: np.ndarray
    kind: str
    architecture: dict
    scenario_hash: str
    search_seed: int
    candidates: int
    horizon: float
    wall_s: float
    init_range: tuple[float, float] = (-0.1, 0.1)
    step: float = 0.001
    scenario_toml: str = ""
    screened: bool = False
    verified: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    verified_costs: np.ndarray = field(default_factory=lambda: np.zeros(0))

    @property
    def num_params(self) -> int:
        return int(self.theta0.size)


def save_init(path, result: SearchResult) -> None:
    """Write ``result`` as an ``.npz`` initialisation file (written whole, then renamed into place).

    Entries, all readable with ``numpy.load(path, allow_pickle=False)`` (text
    as numpy strings): ``format`` = ``"lbkan-fmu init"``, ``version`` = 1,
    ``kind``, ``architecture`` (JSON), ``theta0`` (p,),
    ``costs`` (C,), ``best_index``, ``best_cost``, ``scenario_hash``,
    ``scenario_toml``, ``search_seed``, ``candidates``, ``horizon``, ``step``,
    ``init_range`` (2,), ``wall_s``; ``costs_kind`` (``"screening"`` or ``"exact"``: what ``costs`` are),
    ``verified_index`` (K,), ``verified_costs`` (K,) (the candidates re-scored exactly after screening;
    empty for an exact search; a file without these three is an exact search's).  The name is used as
    given (no ``.npz`` added).
    """
    path = Path(path)
    entries = {
        "format": np.str_(FILE_FORMAT), "version": np.int64(FILE_VERSION), "kind": np.str_(result.kind),
        "architecture": np.str_(json.dumps(result.architecture)), "theta0": np.asarray(result.theta0, float),
        "costs": np.asarray(result.costs, float), "best_index": np.int64(result.index),
        "best_cost": np.float64(result.cost), "scenario_hash": np.str_(result.scenario_hash),
        "scenario_toml": np.str_(result.scenario_toml), "search_seed": np.int64(result.search_seed),
        "candidates": np.int64(result.candidates), "horizon": np.float64(result.horizon),
        "step": np.float64(result.step), "init_range": np.asarray(result.init_range, float),
        "wall_s": np.float64(result.wall_s), "costs_kind": np.str_("screening" if result.screened else "exact"),
        "verified_index": np.asarray(result.verified, np.int64),
        "verified_costs": np.asarray(result.verified_costs, float)}
    part = path.with_name(path.name + ".part")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        with open(part, "wb") as fh:
            np.savez(fh, **entries)
        os.replace(part, path)
    except OSError as exc:
        raise ConfigError(f"{path}: cannot write initialisation file ({exc.strerror or exc})") from None


def read_init(path) -> SearchResult:
    """The :class:`SearchResult` stored by :func:`save_init`; one-line :class:`ConfigError` otherwise."""
    path = Path(path)
    if not path.exists():
        raise ConfigError(f"{path}: initialisation file not found")
    if path.is_dir():
        raise ConfigError(f"{path}: not an lbkan-fmu initialisation file (a folder; expected the .npz "
                          f"that init-search writes)")
    try:
        loaded = np.load(path, allow_pickle=False)
        if isinstance(loaded, np.lib.npyio.NpzFile):
            with loaded as z:
                data = {k: z[k] for k in z.files}
    except (OSError, ValueError, EOFError, zipfile.BadZipFile) as exc:
        raise ConfigError(f"{path}: not an lbkan-fmu initialisation file ({exc.__class__.__name__})") from None
    if not isinstance(loaded, np.lib.npyio.NpzFile):     # a bare .npy array
        raise ConfigError(f"{path}: not an lbkan-fmu initialisation file (a single array, expected the "
                          f".npz that init-search writes)")
    if _text(data.get("format")) != FILE_FORMAT:
        raise ConfigError(f"{path}: not an lbkan-fmu initialisation file (no format entry {FILE_FORMAT!r})")
    version = data.get("version")
    if version is None or version.shape != () or version.dtype.kind not in "iu" or int(version) != FILE_VERSION:
        raise ConfigError(f"{path}: initialisation file version {version!r} is not supported "
                          f"(this lbkan-fmu reads version {FILE_VERSION}, an integer)")
    try:
        result = SearchResult(
            theta0=np.asarray(data["theta0"], dtype=float), cost=float(data["best_cost"]),
            index=int(data["best_index"]), costs=np.asarray(data["costs"], dtype=float), kind=str(data["kind"]),
            architecture=json.loads(str(data["architecture"])), scenario_hash=str(data["scenario_hash"]),
            search_seed=int(data["search_seed"]), candidates=int(data["candidates"]),
            horizon=float(data["horizon"]), wall_s=float(data["wall_s"]),
            init_range=tuple(float(v) for v in data["init_range"]), step=float(data["step"]),
            scenario_toml=str(data["scenario_toml"]), screened=_text(data.get("costs_kind")) == "screening",
            verified=np.asarray(data.get("verified_index", np.zeros(0)), dtype=np.int64),
            verified_costs=np.asarray(data.get("verified_costs", np.zeros(0)), dtype=float))
    except (KeyError, TypeError, ValueError) as exc:
        raise ConfigError(f"{path}: damaged initialisation file ({exc.__class__.__name__}: {exc})") from None
    if "costs_kind" in data and _text(data["costs_kind"]) not in ("screening", "exact"):
        raise ConfigError(f"{path}: damaged initialisation file (costs_kind {data['costs_kind']!r}, expected "
                          f"'screening' or 'exact')")
    if not isinstance(result.architecture, dict):
        raise ConfigError(f"{path}: damaged initialisation file (architecture is JSON "
                          f"{type(result.architecture).__name__}, expected an object)")
    if result.theta0.ndim != 1 or not np.all(np.isfinite(result.theta0)):
        raise ConfigError(f"{path}: damaged initialisation file (theta0 is not a vector of finite numbers)")
    return result


def _text(value) -> str | None:
    """A 0-d numpy string entry as str (None for anything else)."""
    if value is None or value.shape != () or value.dtype.kind not in "US":
        return None
    return str(value)


def _describe(kind: str, arch: dict, other_kind: str, other: dict) -> str:
    """``lbkan [4, 6, 4, 4]``, with the grid when only the grid differs from ``other``."""
    if "units" in arch:             # a recurrent cell (the LSTM): sized by its units, not by widths
        return f"{kind} {arch.get('units')} units (n = {arch.get('n')})"
    extra = [f"{key} {arch.get(key)}" for key in ("grid_size", "spline_order", "grid_ranges")
             if kind == other_kind and arch.get(key) != other.get(key)]
    return f"{kind} {arch.get('widths')}" + (f" ({', '.join(extra)})" if extra else "")


def load_init(path, kind: str, arch: dict, n_params: int) -> np.ndarray:
    """``θ̂(0)`` (p,) from an initialisation file, checked against the network it is for.

    Parameters
    ----------
    path : path-like
    kind : str
        The controller the file is loaded into (``"lbkan"``, ``"lbdnn"``, ``"lblstm"``).
    arch : dict
        Its architecture as the file records it.
    n_params : int
        Its parameter count ``p``.

    Raises
    ------
    ConfigError
        Naming the file when it is missing, is not an initialisation file, or
        was searched for another kind or architecture.
    """
    result = read_init(path)
    want, have, p = arch, result.architecture, int(n_params)
    if result.kind != kind or have != want:
        mine = _describe(kind, want, result.kind, have).split(" ", 1)[1]
        raise ConfigError(f"{path}: initialisation is for {_describe(result.kind, have, kind, want)} "
                          f"({result.num_params} parameters), the scenario's {kind} is {mine} ({p})")
    if result.num_params != p:
        raise ConfigError(f"{path}: damaged initialisation file ({result.num_params} parameters, "
                          f"{_describe(kind, want, kind, want)} has {p})")
    return result.theta0.copy()
