"""The one place the project's numba options are set.

``kernel`` compiles a hot-path function: cached on disk (warm start-ups load
machine code instead of compiling) and with NumPy's error model, so float
division does not branch to raise ``ZeroDivisionError`` (it gives inf/NaN,
which the master's divergence check catches).  ``inline_kernel`` is the same
for small helpers inlined into their callers; ``vector_kernel`` for the
loops over the whole parameter vector; ``step_kernel`` for the kernels of a
step, without reference counts, and ``disjoint_step_kernel`` for those whose
array arguments never share memory.

The cache lives in a folder named after a hash of every kernel source file
(those that import this module or numba, in every sub-package; ``$LBKAN_FMU_CACHE_DIR``, default
``~/.cache/lbkan-fmu``).  numba checks a
cached function only against its *own* file, so a change to a kernel it
calls in another module (or an upgrade of the package) would otherwise load
stale machine code; with the hash in the path any source change starts a
fresh cache.  It also keeps the cache out of site-packages, which may be
read-only.  Processes that share the cache compile each kernel signature
once: a compile holds a lock the others wait for (:func:`_one_compile`).
"""

from __future__ import annotations

import hashlib
import importlib.util
import os
import sys
import types
from pathlib import Path

from lbkan_fmu import numba_load


def _import_numba():
    """``import numba`` without the imports of scipy and yaml it does only in case they are needed.

    numba imports scipy, if there, to refuse a version below 1.0 (the
    project requires >= 1.11), and at its first compiled call of a process
    ``numba.np.arraymath`` imports ``scipy.linalg`` (0.1-0.3 s, a third of
    numba's set-up) only to note whether BLAS is there, for compiling
    ``np.correlate``; no kernel here uses BLAS.  So scipy is hidden during
    the import, and that one question is answered by whether ``scipy.linalg``
    can be found (not imported); numba's own check, which imports it, runs
    for any later use of BLAS (compiling ``np.dot``).  numba imports yaml to
    read a ``.numba_config.yaml`` in the current folder: without one, it
    gets yaml imported on first use instead.  Commands that use scipy import it as usual.
    """
    if "numba" in sys.modules:
        return
    hidden = [m for m in ("scipy", "yaml") if m not in sys.modules]
    if os.path.isfile(".numba_config.yaml"):        # numba reads it at its import: yaml is needed now
        hidden = [m for m in hidden if m != "yaml"]
    for m in hidden:
        sys.modules[m] = None           # `import m` raises ImportError, which numba allows for
    try:
        import numba  # noqa: F401
    finally:
        for m in hidden:
            if sys.modules.get(m, 0) is None:
                del sys.modules[m]
    from numba.core import config as numba_config

    if "yaml" in hidden and importlib.util.find_spec("yaml") is not None:
        numba_config.yaml, numba_config._HAVE_YAML = _Lazy("yaml"), True
    if "scipy" not in hidden:
        return
    try:
        from numba.np import linalg
        ensure_blas = linalg.ensure_blas
    except (ImportError, AttributeError):       # another numba: leave it alone
        return
    if "numba.np.arraymath" in sys.modules:
        return

    def blas_probe():
        linalg.ensure_blas = ensure_blas        # once: arraymath's probe at its import
        spec = importlib.util.find_spec("scipy")            # (a submodule's spec would import scipy)
        folders = (spec.submodule_search_locations or ()) if spec is not None else ()
        if not any(os.path.isdir(os.path.join(p, "linalg")) for p in folders):
            raise ImportError("no scipy.linalg")

    linalg.ensure_blas = blas_probe


class _Lazy:
    """A module imported at its first attribute read."""

    def __init__(self, name: str):
        self._name = name

    def __getattr__(self, attr):
        return getattr(importlib.import_module(self._name), attr)


#: The C math functions of the kernels that are bound straight to the C library (:func:`_bind_libm`).
LIBM_DIRECT = ("exp", "sin", "cos", "tanh")


def _bind_libm():
    """Have compiled code call the C library's ``exp``, ``sin``, ``cos``, ``tanh`` directly.

    numba binds every C math function to a stub in its helper library
    (``numba_exp`` …, a call that forwards its argument), and that library
    is linked against glibc 2.17's symbol versions: its ``exp`` is glibc's
    compatibility wrapper ``exp@GLIBC_2.2.5`` (SVID error handling around the
    same ``__exp``), not today's ``exp@@GLIBC_2.29``.  The search block calls
    42 of these per candidate-step (seven in the plant's drift, four times;
    one per node for SiLU, fourteen in the paper's KAN); perf put the stubs
    and the wrapper at ~5 % of its time.  The values are the same: the stub
    adds nothing, and the wrapper returns ``__exp``'s result (errno aside;
    overflow inf and underflow 0 either way).  So
    once numba has installed its bindings (at its first compile or cache load)
    these four are rebound to what the dynamic linker gives for the name,
    glibc's current versions.  Elsewhere than glibc, or another numba, it
    does nothing.
    """
    try:
        if not os.confstr("CS_GNU_LIBC_VERSION").startswith("glibc"):
            return
        import ctypes

        import llvmlite.binding as ll
        from numba.core import externals

        installer = externals.c_math_functions
        numba_install = installer._do_install
    except (AttributeError, ImportError, OSError, ValueError):
        return
    process = ctypes.CDLL(None)         # the process's global symbols: libm is loaded (numpy, Python)

    def bind():
        for name in LIBM_DIRECT:
            address = ctypes.cast(getattr(process, name, None), ctypes.c_void_p).value
            if address:
                ll.add_symbol(name, address)

    def install(context):
        numba_install(context)
        bind()

    if installer._installed:            # numba's target already set up: for the code loaded from now on
        bind()
    else:
        installer._do_install = install


_import_numba()
_bind_libm()
numba_load.install()

import numpy as np  # noqa: E402
from numba import config, njit  # noqa: E402  (after _import_numba)
from numba.core.compiler import Compiler  # noqa: E402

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


_held: set = set()          # the compile locks this process holds (a kernel compiled inside its own compile)


def _one_compile(decorator):
    """``decorator`` (built with ``cache=False``) whose kernels cache on disk and compile once across processes.

    *Caching from the first compile.*  numba's ``cache=True`` sets a kernel's
    disk cache up when the decorator runs (it finds the source file, makes
    the cache folder and writes a probe file in it: ~55 µs of a kernel's
    ~100 µs), and a run imports some 200 kernels of which it loads one
    loop.  Here the cache is enabled (``enable_caching``, what ``cache=True``
    calls) just before the kernel's first compile or cache load, the only
    step that reads it; a kernel never compiled costs nothing more.

    *Once across processes.*  numba writes a kernel's machine code to the cache only when its compile
    ends, so two processes that need the same new signature (a run's pool
    workers, a test suite's xdist workers, started on a cold cache) each
    compiled it, tens of seconds of CPU apiece for a loop.  Here a compile
    holds an exclusive lock on a file named after the kernel and its
    signature (``locks/`` in the cache folder) and the other process waits
    for it, then loads what was written.  A compile runs inside the kernels
    it calls' compiles only along the call graph, which has no cycle, so two
    processes cannot wait for each other.  Only the compile step is wrapped:
    a call with types already compiled in the process does not come here.
    Without ``fcntl`` (Windows) kernels compile as before.
    """
    try:
        import fcntl
    except ImportError:
        fcntl = None
    from numba.core import sigutils
    from numba.core.compiler_lock import global_compiler_lock

    def apply(fn):
        disp = decorator(fn)
        inner = disp.compile
        cached = []

        def compile(sig):
            if not cached:
                with global_compiler_lock:      # one thread sets the cache up; numba's compile holds this lock too
                    if not cached:
                        disp.enable_caching()
                        cached.append(True)
            args, _ = sigutils.normalize_signature(sig)
            if fcntl is None or tuple(args) in disp.overloads:
                return inner(sig)
            key = hashlib.sha1(f"{fn.__module__}.{fn.__qualname__}{tuple(args)}".encode()).hexdigest()
            # numba's lock first: the threads of this process then never hold a file lock while waiting for it
            with global_compiler_lock:
                if key in _held:
                    return inner(sig)
                folder = Path(config.CACHE_DIR) / "locks"
                try:
                    folder.mkdir(parents=True, exist_ok=True)
                    handle = open(folder / f"{key}.lock", "a")
                except OSError:                 # a read-only cache: numba does not write it either
                    return inner(sig)
                with handle:
                    fcntl.flock(handle, fcntl.LOCK_EX)
                    _held.add(key)
                    try:
                        return inner(sig)       # loads from the cache what another process just wrote
                    finally:
                        _held.discard(key)
                        fcntl.flock(handle, fcntl.LOCK_UN)

        disp.compile = compile
        return disp

    return apply


# ``fastmath=False`` set, not left to the default: numba compiles a kernel that a compiled caller
# calls for the first time with the *caller's* fastmath when the kernel sets none
# (``CPUTargetOptions.finalize``: ``flags.inherit_if_not_set("fastmath")``) and keeps that machine
# code for the signature, in memory and in the disk cache.  So the first contracted screening kernel
# to call ``screen_math.exp`` decided for every later caller (and for every process reading the
# cache) whether ``exp`` was contracted.  Set, the flag is the kernel's own whoever compiles it first
# (``tests/test_jit_flags.py``).  An inline kernel is left unset: numba copies its code into each
# caller, which compiles it with its own flags (the screening instances rely on that).
kernel = _one_compile(njit(cache=False, error_model="numpy", fastmath=False))
inline_kernel = _one_compile(njit(cache=False, error_model="numpy", inline="always"))
# A kernel of the control step, which makes no arrays (it only reads and
# writes the ones it is handed), compiled without numba's reference counts:
# a compiled function counts a reference to every array it is handed and to
# every array an inlined helper binds, an atomic increment and decrement
# each, ~58 pairs in a Lb-KAN step, a quarter of the forward pass's time.
# numba refuses to compile an allocation in such a function.
step_kernel = _one_compile(njit(cache=False, error_model="numpy", _nrt=False, fastmath=False))


class _DisjointArgs(Compiler):
    """numba's pipeline with every pointer argument of the function marked ``noalias`` in LLVM.

    numba passes an array as its fields, the data pointer one of them.  Without
    more, LLVM must assume that a store through one array argument can reach
    another, so each loop over rows of several arrays it vectorises starts
    with run-time overlap checks of the rows it writes against the others
    (eight pairs in front of the search back-propagation's inner loop, a loop
    of 32-64 lanes), or is not vectorised.
    Marked ``noalias``, arrays handed in as different arguments need no
    check; rows of one argument still get theirs.  numba sets the same flag
    for the kernels of its own parallel back end (``parfor_lowering``); it is
    not a public option, which ``tests/test_disjoint.py`` watches.
    """

    def __init__(self, typingctx, targetctx, library, args, return_type, flags, locals):
        flags = flags.copy()
        flags.noalias = True
        super().__init__(typingctx, targetctx, library, args, return_type, flags, locals)


# A step kernel whose array arguments are distinct arrays: no two of them may
# share memory that the kernel writes (views of one argument may overlap each
# other as usual; read-only arguments may alias).  Handing it overlapping
# arrays is undefined behaviour in LLVM's terms (accesses may be reordered),
# so it is for internal kernels whose callers allocate every array apart.
disjoint_step_kernel = _one_compile(njit(cache=False, error_model="numpy", _nrt=False, pipeline_class=_DisjointArgs,
                                         fastmath=False))
# The same for the search's *screening* kernels only (docs/design/search-screening.md), whose
# numbers need not be the exact loop's: ``a·b + c`` may be contracted into one fused
# multiply-add (one rounding instead of two), nothing else relaxed (no reassociation, so the
# order of every sum is the source's; NaN and infinity as in IEEE).
screen_step_kernel = _one_compile(njit(cache=False, error_model="numpy", _nrt=False, pipeline_class=_DisjointArgs,
                                       fastmath={"contract"}))

# Relaxed FP (reassociation, FMA, reciprocals) lets LLVM vectorise the
# reductions over θ̂, the only long loops of a step; NaN and infinity
# semantics are kept so that divergence is still seen.  No reference counts either.
vector_kernel = _one_compile(njit(cache=False, error_model="numpy", fastmath={"reassoc", "nsz", "arcp", "contract", "afn"},
                                  _nrt=False))


_interpreted: dict = {}


def interpreted(fn):
    """The kernel ``fn`` run by the interpreter, and so the kernels it calls: for set-up code called from Python.

    A kernel's first call from Python in a process loads its machine code
    from the cache (an index look-up and linking its object code: 3-10 ms,
    numba's set-up at the first one); the size and layout helpers called
    while a run's objects are built are a few integer operations or
    allocations, the same in NumPy, so interpreted a run loads one
    function's machine code, its loop's.  ``fn`` unchanged if it is not a kernel.
    Modules without kernels of their own use it as ``jit.interpreted``
    (``from lbkan_fmu import jit``), which keeps them out of the cache's key.

    Parameters
    ----------
    fn : numba dispatcher or function

    Returns
    -------
    function
        ``fn``'s Python function, with the kernels it names replaced by
        their interpreted forms (a copy of its globals; ``fn`` itself unchanged).
    """
    py = getattr(fn, "py_func", None)
    if py is None:
        return fn
    done = _interpreted.get(id(fn))
    if done is not None:
        return done
    names = dict(py.__globals__)
    done = _interpreted[id(fn)] = types.FunctionType(py.__code__, names, py.__name__, py.__defaults__,
                                                     py.__closure__)
    for name in py.__code__.co_names:
        if getattr(names.get(name), "py_func", None) is not None:
            names[name] = interpreted(names[name])
    return done


@inline_kernel
def ix(i):
    """``i`` as an unsigned index: numba then leaves out the wrap-around of negative indices.

    For indices non-negative by construction, which numba cannot know: it
    gives every signed index a compare-and-select for ``a[-1]`` (in the KAN's
    forward pass, about a fifth of the instructions).  Add such indices only
    to each other: numba types ``uint64 + int64`` as a float.
    """
    return np.uint64(i)
