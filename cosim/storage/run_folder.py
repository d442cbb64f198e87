"""The run folder (:mod:`cosim.storage.names`): :func:`write_run` writes it, the rest reads it.

:func:`write_run` writes a run's four files, :func:`write_summary` only the
summary (a run whose process did not return one).  Reading: :func:`is_run`;
:func:`read_json` and :func:`read_npz` read one file, a missing or broken one
being a :class:`~lbkan_fmu.errors.ConfigError` that names it; :class:`Run` is
one run folder (its summary, its time series loaded on first use, the norms
the figures draw); :func:`scenario_controller` and :func:`scenario_values`
read what the figures need of ``scenario.toml`` as plain TOML (a scenario
that no longer loads as a whole still gives them); :data:`LABELS` and
:func:`label` are the controllers' display names.
"""

from __future__ import annotations

import json
import math
import zipfile
from pathlib import Path

import numpy as np

from cosim.config import scenario as sc
from cosim.storage.names import SCENARIO, SNAPSHOTS, SUMMARY, TIMESERIES, make_dir, write_json
from lbkan_fmu import registry
from lbkan_fmu.errors import ConfigError, RunError

#: Display names.
LABELS = {k.name: k.label for k in registry.KINDS}


def write_run(out: Path, scenario: sc.Scenario, summary: dict, arrays: dict | None = None,
              snapshots: dict | None = None) -> None:
    """A run folder: ``scenario.toml`` (resolved), ``timeseries.npz`` (``arrays``), ``snapshots.npz``
    (``snapshots``, possibly empty) and ``summary.json``, in ``out`` (created).

    ``arrays`` None: the ``.npz`` files are there already (streamed by
    :class:`cosim.storage.chunks.ChunkWriter`).  A write that fails (disk
    full, read-only) is a :class:`~lbkan_fmu.errors.RunError` naming the file:
    the run happened, its results are incomplete.
    """
    out = make_dir(out)
    path = out / SCENARIO
    try:
        path.write_text(sc.dumps(scenario), encoding="utf-8")
        if arrays is not None:
            path = out / TIMESERIES
            np.savez_compressed(path, **arrays)
            path = out / SNAPSHOTS
            np.savez_compressed(path, **(snapshots or {}))
        path = out / SUMMARY
        write_json(path, summary)
    except OSError as exc:
        raise RunError(f"{path}: cannot write ({exc.strerror or exc})") from None


def write_summary(out: Path, summary: dict) -> None:
    """Only ``summary.json`` in ``out`` (created): a run that left no results."""
    write_json(make_dir(out) / SUMMARY, summary)


def write_failure(out: Path, scenario: sc.Scenario, seed: int, message: str) -> bool:
    """``summary.json`` of a run whose results could not be written (disk full): status failed and why.

    Nothing else of the run stays (:class:`cosim.storage.chunks.ChunkWriter`
    removes its parts).  True when written now; False when a summary is there
    already (a crashed run's, kept) or even this small file cannot be written.
    """
    out = Path(out)
    if (out / SUMMARY).is_file() or not out.is_dir():
        return False
    try:
        write_json(out / SUMMARY, {"controller": scenario.controller.kind, "seed": int(seed), "status": "failed",
                                   "message": message, "samples_kept": 0, "scenario": scenario.source})
    except OSError:
        (out / SUMMARY).unlink(missing_ok=True)
        return False
    return True


def label(kind: str) -> str:
    return registry.label(kind)


def check_dir(folder: Path) -> Path:
    """``folder`` as a Path; a ConfigError unless it is an existing folder."""
    folder = Path(folder)
    if not folder.exists():
        raise ConfigError(f"{folder}: no such folder")
    if not folder.is_dir():
        raise ConfigError(f"{folder}: not a folder (expected a run or compare folder)")
    return folder


def read_json(path: Path) -> dict:
    """A JSON file; a missing or broken one is a ConfigError naming it."""
    path = Path(path)
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ConfigError(f"{path.parent}: no {path.name}") from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ConfigError(f"{path}: cannot read ({exc.__class__.__name__}: {exc})") from None
    if not isinstance(doc, dict):
        raise ConfigError(f"{path}: expected a JSON object, got {type(doc).__name__}")
    return doc


def read_npz(path: Path, required=(), what: str = "a run folder") -> dict:
    """The arrays of an ``.npz`` file as a dict; missing file or keys → ConfigError naming them."""
    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"{path.parent}: no {path.name} (is this {what}?)")
    try:
        with np.load(path, allow_pickle=False) as data:
            arrays = {k: np.asarray(data[k]) for k in data.files}
    except (OSError, ValueError, EOFError, zipfile.BadZipFile) as exc:
        raise ConfigError(f"{path}: cannot read ({exc.__class__.__name__}: {exc})") from None
    missing = [k for k in required if k not in arrays]
    if missing:
        raise ConfigError(f"{path}: no array {', '.join(missing)} (written by another version?)")
    return arrays


def is_run(folder: Path) -> bool:
    return (Path(folder) / TIMESERIES).is_file()


class Run:
    """One run folder: its summary (may be empty), its time series (loaded on first use)."""

    TIMESERIES = ("t", "x", "xd", "u", "e")

    def __init__(self, folder: Path, summary: dict | None = None):
        self.folder = Path(folder)
        if summary is None:
            path = self.folder / SUMMARY
            summary = read_json(path) if path.is_file() else {}
        self.summary = summary
        self._ts = None

    @property
    def controller(self) -> str:
        kind = self.summary.get("controller")
        if not kind:
            kind = scenario_controller(self.folder) or self.folder.parent.name
        return kind

    @property
    def seed(self):
        return self.summary.get("seed")

    @property
    def status(self) -> str:
        return self.summary.get("status") or "unknown"

    @property
    def failed(self) -> bool:
        return self.status == "failed"

    @property
    def ts(self) -> dict:
        if self._ts is None:
            self._ts = read_npz(self.folder / TIMESERIES, self.TIMESERIES)
        return self._ts

    @property
    def has_estimate(self) -> bool:
        """The run recorded f(x) and its controller reported Φ̂ (``rms_f`` finite)."""
        rms_f = self.summary.get("rms_f", 0.0)
        return "f" in self.ts and "phi_hat" in self.ts and rms_f is not None and math.isfinite(rms_f)

    def e_norm(self) -> np.ndarray:
        return np.linalg.norm(self.ts["e"], axis=1)

    def f_norm(self) -> np.ndarray:
        return np.linalg.norm(self.ts["f"] - self.ts["phi_hat"], axis=1)

    def name(self) -> str:
        return f"{label(self.controller)}" + (f", seed {self.seed}" if self.seed is not None else "")


def scenario_controller(folder: Path) -> str | None:
    """``[controller] kind`` of ``folder/scenario.toml`` read as plain TOML (None when absent)."""
    import tomllib

    path = Path(folder) / SCENARIO
    try:
        return tomllib.loads(path.read_text(encoding="utf-8")).get("controller", {}).get("kind")
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError, AttributeError):
        return None


def scenario_values(folder: Path) -> dict:
    """``steady_from``, ``t0`` and ``theta_bar`` of the folder's scenario, where readable."""
    import tomllib

    try:
        data = tomllib.loads((Path(folder) / SCENARIO).read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError):
        return {}
    run, ctrl = data.get("run", {}), data.get("controller", {})
    return {"steady_from": run.get("steady_from"), "t0": run.get("t0", 0.0), "theta_bar": ctrl.get("theta_bar")}
