"""The CSV of ``[reference] kind = "file"``: read once, checked, every problem one line naming the file.

Layout (:class:`cosim.config.reference.ReferenceConfig`): a header ``t, xd1, …, xdn``
(or the plant's state names) with optional derivative columns ``xd_dot1, …`` (or
``<name>_dot``), then one row of numbers per sample, ``t`` strictly increasing.
"""

from __future__ import annotations

import csv
import functools
import math
import os

import numpy as np


def _columns(header: list[str], n: int, names: tuple[str, ...], path: str) -> tuple[list[int], list[int] | None]:
    """The column indices of ``xd`` (n) and of ``ẋd`` (n, or None) in ``header``; ValueError naming the column."""
    header = [h.strip() for h in header]
    if not header or header[0] != "t":
        raise ValueError(f"{path}: row 1, column 1: expected the header to start with \"t\", got "
                         f"{header[0] if header else '(empty)'!r}")
    generic = (tuple(f"xd{i + 1}" for i in range(n)), tuple(f"xd_dot{i + 1}" for i in range(n)))
    spellings = [generic]
    if len(names) == n:
        spellings.append((tuple(names), tuple(f"{x}_dot" for x in names)))
    # The spelling of the first data column decides (xd1 … or the state names).
    chosen = next((s for s in spellings if len(header) > 1 and header[1] in s[0]), spellings[-1])
    known = set(chosen[0]) | set(chosen[1])
    for j, h in enumerate(header[1:], start=2):
        if h not in known:
            raise ValueError(f"{path}: row 1, column {j}: unknown column {h!r}; expected t, then "
                             f"{', '.join(chosen[0])} (and optionally {', '.join(chosen[1])})")
        if header.index(h) != j - 1:
            raise ValueError(f"{path}: row 1, column {j}: column {h!r} given twice")
    where = {h: j for j, h in enumerate(header)}
    missing = [x for x in chosen[0] if x not in where]
    if missing:
        raise ValueError(f"{path}: row 1: expected a column for every channel ({n}), {missing[0]!r} missing")
    dots = [where.get(x) for x in chosen[1]]
    if any(d is not None for d in dots) and any(d is None for d in dots):
        gone = next(x for x, d in zip(chosen[1], dots) if d is None)
        raise ValueError(f"{path}: row 1: derivative columns for some channels only ({gone!r} missing): "
                         f"give all {n} or none")
    return [where[x] for x in chosen[0]], (None if dots[0] is None else dots)


@functools.lru_cache(maxsize=16)
def _read(path: str, mtime: float, n: int, names: tuple[str, ...]):
    try:
        with open(path, newline="", encoding="utf-8") as fh:
            rows = list(csv.reader(fh))
    except FileNotFoundError:
        raise ValueError(f"{path}: reference CSV file not found") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ValueError(f"{path}: cannot read the reference CSV ({exc})") from None
    rows = [r for r in rows if any(c.strip() for c in r)]
    if not rows:
        raise ValueError(f"{path}: row 1: expected a header t, xd1, …, xdn, got an empty file")
    header = rows[0]
    xcols, dcols = _columns(header, n, names, path)
    if len(rows) < 2:
        raise ValueError(f"{path}: expected at least one row of samples after the header")
    data = np.empty((len(rows) - 1, len(header)))
    for r, row in enumerate(rows[1:], start=2):
        if len(row) != len(header):
            raise ValueError(f"{path}: row {r}: expected {len(header)} cells (as the header), got {len(row)}")
        for j, cell in enumerate(row):
            try:
                v = float(cell)
            except ValueError:
                v = math.nan
            if not math.isfinite(v):
                raise ValueError(f"{path}: row {r}, column {header[j].strip()!r}: expected a finite number, "
                                 f"got {cell.strip()!r}")
            data[r - 2, j] = v
    t = data[:, 0]
    bad = np.flatnonzero(np.diff(t) <= 0)
    if bad.size:
        r = bad[0] + 3
        raise ValueError(f"{path}: row {r}, column 't': expected t strictly increasing, got {t[bad[0] + 1]:g} "
                         f"after {t[bad[0]]:g}")
    xd = np.ascontiguousarray(data[:, xcols].T)
    xd_dot = None if dcols is None else np.ascontiguousarray(data[:, dcols].T)
    return t.copy(), xd, xd_dot


def read_reference(path: str, n: int, names: tuple[str, ...] = ()):
    """``(t (m,), xd (n, m), ẋd (n, m) or None)`` of the reference CSV ``path``; ValueError, one line.

    Read once per file version (cached on the path and its modification time).
    """
    try:
        mtime = os.stat(path).st_mtime
    except OSError:
        raise ValueError(f"{path}: reference CSV file not found") from None
    return _read(str(path), mtime, int(n), tuple(names))
