"""A run's time series written to disk chunk by chunk, so memory does not grow with its length.

:class:`ChunkWriter` is the sink of a streaming :class:`cosim.loop.observers.Recorder`:
each :meth:`~ChunkWriter.append` writes the rows of one chunk (about
:data:`cosim.loop.stop.CHUNK_STEPS` steps) to one raw part file per array in
a hidden folder of the run folder; :meth:`~ChunkWriter.close` assembles them
into the usual ``timeseries.npz`` and ``snapshots.npz`` — the same files,
array names and shapes as a run kept in memory writes, read by
``numpy.load`` — streaming each part into its ``.npy`` member (never the
whole array in memory), then removes the parts.  Files below
:data:`COMPRESS_BELOW` bytes are deflated (level 1), larger ones stored
uncompressed: float series deflate by only ~20 %, at ~30-60 MB/s, which
would make a long run's (or an interrupted one's) last second a minute, and
even the paper run's 2.1 MB would take ~35 ms, 5 % of its wall time
(``benchmarks/bench_startup.py``); ``numpy.load`` reads both alike.

:func:`estimate_bytes` is what a run will write; :func:`check_space` refuses,
before the first step, a run the disk cannot hold.
"""

from __future__ import annotations

import json
import math
import os
import shutil
import zipfile
from pathlib import Path

import numpy as np
from numpy.lib import format as npy

from cosim.loop.recording import record_sizes
from cosim.storage.names import SNAPSHOTS, TIMESERIES, make_dir
from lbkan_fmu.errors import ConfigError, RunError

#: Results smaller than this (θ̂ snapshots, short runs) are deflated; larger ones stored.
COMPRESS_BELOW = 256 * 2**10
#: The folder of the part files inside a run folder while the run goes.
PARTS = ".parts"
#: The parts' index (each array's row shape and dtype), so that another process — the parent of a
#: run whose process crashed — can assemble what was written (:func:`recover`).
INDEX = "index.json"


#: Where the runs of this process report the time of each chunk they write (:func:`report_progress_to`).
_PROGRESS = {"slot": None}


def report_progress_to(slot) -> None:
    """Every :meth:`ChunkWriter.append` of this process stores its last ``t`` into ``slot.value``.

    A worker's shared time slot (:mod:`cosim.run.pool`): an FMU run reports
    every step (:class:`cosim.run.isolate.ProgressObserver`), the built-in
    plant's compiled loop none, so a timeout or a crash of its run can still
    tell the time reached, to a chunk.  Opening the writer (the loop starts
    stepping next) stores ``-inf`` over a NaN: "stepping, no time written
    yet" (:attr:`cosim.run.isolate.ChildResult.where`).  ``None`` stops the reports.
    """
    _PROGRESS["slot"] = slot


def _report_start() -> None:
    slot = _PROGRESS["slot"]
    if slot is not None and slot.value != slot.value:       # NaN: nothing reported by this run yet
        slot.value = -math.inf


def _report(series: dict) -> None:
    slot, t = _PROGRESS["slot"], series.get("t")
    if slot is None or t is None or not len(t):
        return
    last = float(t[-1])
    if not slot.value >= last:          # NaN (nothing yet) or behind: a per-step report may be ahead
        slot.value = last


def estimate_bytes(rows: int, n: int, snaps: int, n_params: int, n_nodes: int, has_drift: bool = True,
                   has_d: bool = False) -> int:
    """Bytes of a run's ``timeseries.npz`` and ``snapshots.npz`` (uncompressed); ``has_d``: the
    disturbance series ``d`` (n per row) is recorded."""
    per_row = 2 + n * ((6 if has_drift else 5) + has_d)   # t, theta_norm; x, xd, u, e, phi_hat, (f), (d)
    per_snap = 1 + n_params + 2 * n_nodes
    return 8 * (rows * per_row + snaps * per_snap)


def check_space(folder: Path, need: int) -> None:
    """ConfigError when the disk under ``folder`` has less than twice ``need`` free (parts + files)."""
    probe = Path(folder)
    while not probe.exists() and probe != probe.parent:
        probe = probe.parent
    free = shutil.disk_usage(probe).free
    if 2 * need > free:
        raise ConfigError(f"{folder}: the run would write about {_size(need)} of time series and needs twice that "
                          f"while it assembles them; the disk has {_size(free)} free (use --decimate, a shorter "
                          f"duration or a larger [run] snapshot_every)")


def _size(n: float) -> str:
    for unit in ("B", "KiB", "MiB", "GiB", "TiB"):
        if n < 1024 or unit == "TiB":
            return f"{n:.1f} {unit}" if unit != "B" else f"{int(n)} B"
        n /= 1024


def open_sink(out: Path, n_steps: int, every: int, snap_every: int, n: int, has_drift: bool, n_params: int,
              n_nodes: int, has_d: bool = False) -> "ChunkWriter":
    """The writer of a run streaming into ``out``, once the disk is known to hold what it will write."""
    rows, snaps = record_sizes(n_steps, every, snap_every)
    check_space(out, estimate_bytes(rows, n, snaps, n_params, n_nodes, has_drift, has_d))
    writer = ChunkWriter(out)
    _report_start()
    return writer


class ChunkWriter:
    """Appends chunks of named arrays to part files in ``folder/.parts``; :meth:`close` makes the ``.npz`` files."""

    def __init__(self, folder: Path):
        self.folder = make_dir(folder)
        self.parts = make_dir(self.folder / PARTS)
        self._files: dict[tuple[str, str], tuple[object, tuple, np.dtype]] = {}
        self._rows: dict[tuple[str, str], int] = {}

    def append(self, series: dict, snapshots: dict) -> None:
        """Rows of one chunk: ``series`` for ``timeseries.npz``, ``snapshots`` for ``snapshots.npz``.

        The chunk is flushed to the operating system before this returns, so
        a crash of the process afterwards loses nothing of it.  A write that
        fails (disk full) removes the part files before the RunError: they
        cannot be assembled without as much space again, and a folder of
        empty parts says nothing (the run's ``summary.json`` says why,
        :func:`cosim.storage.run_folder.write_failure`).
        """
        try:
            for group, arrays in ((TIMESERIES, series), (SNAPSHOTS, snapshots)):
                for name, a in arrays.items():
                    self._write((group, name), np.ascontiguousarray(a))
            try:
                for f, _, _ in self._files.values():
                    f.flush()
            except OSError as exc:
                raise RunError(f"{self.folder}: cannot write the time series ({exc.strerror or exc})") from None
        except BaseException:
            self.discard()
            raise
        _report(series)

    def _write(self, key, a: np.ndarray) -> None:
        if key not in self._files:
            path = self.parts / f"{key[0]}.{key[1]}"
            self._files[key] = (self._open(path), a.shape[1:], a.dtype)
            self._rows[key] = 0
            self._write_index()
        f = self._files[key][0]
        try:
            a.tofile(f)
        except OSError as exc:
            raise RunError(f"{self.folder}: cannot write the time series ({exc.strerror or exc})") from None
        self._rows[key] += a.shape[0]

    def _write_index(self) -> None:
        index = {f"{g}.{n}": {"shape": list(tail), "descr": npy.dtype_to_descr(dtype)}
                 for (g, n), (_, tail, dtype) in self._files.items()}
        tmp = self.parts / (INDEX + ".tmp")
        try:
            tmp.write_text(json.dumps(index), encoding="utf-8")
            os.replace(tmp, self.parts / INDEX)
        except OSError as exc:
            raise RunError(f"{self.folder}: cannot write the time series ({exc.strerror or exc})") from None

    def _open(self, path: Path):
        try:
            return open(path, "wb")
        except OSError as exc:
            raise RunError(f"{path}: cannot write the time series ({exc.strerror or exc})") from None

    def close(self) -> None:
        """Assemble ``timeseries.npz`` and ``snapshots.npz`` from the parts and remove them."""
        try:
            for f, _, _ in self._files.values():
                f.close()
            for group in (TIMESERIES, SNAPSHOTS):
                self._assemble(group)
        except OSError as exc:
            for group in (TIMESERIES, SNAPSHOTS):       # half written: no file rather than a broken one
                (self.folder / group).unlink(missing_ok=True)
            raise RunError(f"{self.folder}: cannot write the time series ({exc.strerror or exc})") from None
        finally:
            self.discard()

    def discard(self) -> None:
        """Close and remove the part files (a run whose results are not kept, or cannot be written)."""
        for f, _, _ in self._files.values():
            try:
                f.close()
            except OSError:         # a full disk fails the close's last flush too: the file is closed anyway
                pass
        shutil.rmtree(self.parts, ignore_errors=True)

    def _assemble(self, group: str) -> None:
        _assemble(self.folder, group, {n: (tail, dtype, self._rows[(g, n)])
                                       for (g, n), (_, tail, dtype) in self._files.items() if g == group})


def _assemble(folder: Path, group: str, arrays: dict) -> None:
    """``folder/group`` (an ``.npz``) from the part files: ``arrays`` is ``{name: (row shape, dtype, rows)}``."""
    parts = folder / PARTS
    size = sum((parts / f"{group}.{n}").stat().st_size for n in arrays)
    how = zipfile.ZIP_DEFLATED if size < COMPRESS_BELOW else zipfile.ZIP_STORED
    with zipfile.ZipFile(folder / group, "w", compression=how, compresslevel=1, allowZip64=True) as zf:
        for name, (tail, dtype, rows) in arrays.items():
            header = {"descr": npy.dtype_to_descr(dtype), "fortran_order": False, "shape": (rows, *tail)}
            nbytes = rows * int(np.prod(tail, dtype=np.int64)) * dtype.itemsize
            with zf.open(f"{name}.npy", "w", force_zip64=True) as member, \
                    open(parts / f"{group}.{name}", "rb") as part:
                npy.write_array_header_1_0(member, header) if _fits_1_0(header) else \
                    npy.write_array_header_2_0(member, header)
                while nbytes > 0:           # exactly the rows counted (a recovered part may hold more bytes)
                    block = part.read(min(nbytes, 1 << 20))
                    if not block:
                        break
                    member.write(block)
                    nbytes -= len(block)


def recover(folder: Path) -> dict:
    """Assemble what a crashed process had written into ``folder/.parts``.

    Returns ``{"samples_kept": rows recovered, "t_last_good": time of the last one, or None}``, the
    keys the crashed run's ``summary.json`` records.

    Every chunk the process had appended is on disk (:meth:`ChunkWriter.append`
    flushes); a chunk it was writing when it died may be in some arrays and not
    others, so each file keeps the rows that all its arrays have.  Nothing to
    recover (no parts, no index): no samples.
    """
    kept = _recover(Path(folder))
    t_last = float(np.load(Path(folder) / TIMESERIES)["t"][-1]) if kept else None
    return {"samples_kept": kept, "t_last_good": t_last}


def _recover(folder: Path) -> int:
    """The rows of ``timeseries.npz`` assembled from the parts (:func:`recover`)."""
    parts = Path(folder) / PARTS
    try:
        index = json.loads((parts / INDEX).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return 0
    kept = 0
    try:
        for group in (TIMESERIES, SNAPSHOTS):
            arrays = {}
            for key, meta in index.items():
                if not key.startswith(group + "."):
                    continue
                name = key[len(group) + 1:]             # names may hold dots (observe.<label>)
                dtype, tail = npy.descr_to_dtype(meta["descr"]), tuple(meta["shape"])
                row = max(1, int(np.prod(tail, dtype=np.int64)) * dtype.itemsize)
                arrays[name] = (tail, dtype, (parts / key).stat().st_size // row)
            if arrays:
                rows = min(r for _, _, r in arrays.values())
                _assemble(Path(folder), group, {n: (t, d, rows) for n, (t, d, _) in arrays.items()})
                kept = rows if group == TIMESERIES else kept
    except OSError:
        return 0
    finally:
        shutil.rmtree(parts, ignore_errors=True)
    return kept


def _fits_1_0(header: dict) -> bool:
    return len(repr(header)) < 60000
