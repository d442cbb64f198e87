"""The one place the project's numba options are set.

``kernel`` compiles a hot-path function: cached on disk (warm start-ups load
machine code instead of compiling) and with NumPy's error model, so float
division does not branch to raise ``ZeroDivisionError`` (it gives inf/NaN,
which the master's divergence check catches).  ``inline_kernel`` is the same
for small helpers inlined into their callers.
"""

from __future__ import annotations

from numba import njit

kernel = njit(cache=True, error_model="numpy")
inline_kernel = njit(cache=True, error_model="numpy", inline="always")
