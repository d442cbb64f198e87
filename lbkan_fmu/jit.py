"""The one place the project's numba options are set.

``kernel`` compiles a hot-path function: cached on disk (warm start-ups load
machine code instead of compiling) and with NumPy's error model, so float
division does not branch to raise ``ZeroDivisionError`` (it gives inf/NaN,
which the master's divergence check catches).  ``inline_kernel`` is the same
for small helpers inlined into their callers; ``vector_kernel`` for the
loops over the whole parameter vector.

The cache lives in a folder named after a hash of every kernel source file
(those that import this module or numba, in every sub-package; ``$LBKAN_FMU_CACHE_DIR``, default
``~/.cache/lbkan-fmu``).  numba checks a
cached function only against its *own* file, so a change to a kernel it
calls in another module (or an upgrade of the package) would otherwise load
stale machine code; with the hash in the path any source change starts a
fresh cache.  It also keeps the cache out of site-packages, which may be
read-only.
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

from numba import config, njit

_PACKAGES = ("lbkan_fmu", "plants", "cosim")


def _cache_dir() -> Path:
    root = Path(__file__).resolve().parent.parent
    digest = hashlib.sha256()
    for pkg in _PACKAGES:
        for path in sorted((root / pkg).rglob("*.py")):
            text = path.read_bytes()
            if b"lbkan_fmu.jit import" in text or b"numba" in text:   # the compiled modules, in any sub-package
                digest.update(path.relative_to(root).as_posix().encode())
                digest.update(text)
    base = os.environ.get("LBKAN_FMU_CACHE_DIR") or Path(
        os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache")) / "lbkan-fmu"
    return Path(base) / f"numba-{digest.hexdigest()[:16]}"


config.CACHE_DIR = str(_cache_dir())

kernel = njit(cache=True, error_model="numpy")
inline_kernel = njit(cache=True, error_model="numpy", inline="always")
# Relaxed FP (reassociation, FMA, reciprocals) lets LLVM vectorise the
# reductions over θ̂, the only long loops of a step; NaN and infinity
# semantics are kept so that divergence is still seen.
vector_kernel = njit(cache=True, error_model="numpy", fastmath={"reassoc", "nsz", "arcp", "contract", "afn"})
