"""The compiled kernels' C math functions: bound to the C library's symbols, and its doubles bit for bit.

``lbkan_fmu.jit`` rebinds ``exp``, ``sin``, ``cos``, ``tanh`` from numba's helper stubs (linked to
glibc 2.17's symbol versions) to the symbols the dynamic linker gives now (``jit._bind_libm``).
The speed is ``benchmarks/bench_libm.py``'s; here: that the binding is in place on glibc, and that
compiled code gives exactly the values of the C library's functions called through ctypes, at
ordinary arguments and where the compatibility wrapper would have stepped in (overflow, underflow).
"""

import ctypes
import os
import subprocess
import sys

import numpy as np
import pytest
from numba import njit

from lbkan_fmu import jit

GLIBC = hasattr(os, "confstr") and (os.confstr("CS_GNU_LIBC_VERSION") or "").startswith("glibc")
LIBC = ctypes.CDLL(None) if GLIBC else None


def c_function(name):
    fn = getattr(LIBC, name)
    fn.restype, fn.argtypes = ctypes.c_double, [ctypes.c_double]
    return fn


@njit(error_model="numpy")
def _math(xs, out):
    for i in range(xs.shape[0]):
        out[0, i] = np.exp(xs[i])
        out[1, i] = np.sin(xs[i])
        out[2, i] = np.cos(xs[i])
        out[3, i] = np.tanh(xs[i])


ARGS = np.concatenate([
    np.random.default_rng(3).uniform(-10.0, 10.0, 2000),
    np.random.default_rng(4).normal(0.0, 1e3, 200),
    [0.0, -0.0, 709.78, 709.79, 800.0, -745.2, -745.1, -740.0, -800.0, 1e-310, np.inf, -np.inf, np.nan],
])


@pytest.mark.skipif(not GLIBC, reason="the rebinding is for glibc only")
def test_kernels_call_the_c_library_symbols():
    # A fresh interpreter: the binding must be in place before numba sets up its target.
    code = ("import ctypes, llvmlite.binding as ll, numpy as np\n"
            "from lbkan_fmu.jit import LIBM_DIRECT\n"
            "from numba import njit\n"
            "njit(lambda x: np.exp(x))(0.5)\n"
            "c = ctypes.CDLL(None)\n"
            "print(all(ll.address_of_symbol(n) == ctypes.cast(getattr(c, n), ctypes.c_void_p).value "
            "for n in LIBM_DIRECT))\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "True"
    assert set(jit.LIBM_DIRECT) == {"exp", "sin", "cos", "tanh"}


@pytest.mark.skipif(not GLIBC, reason="compared with glibc's functions through ctypes")
def test_compiled_math_gives_the_c_library_doubles():
    out = np.empty((4, ARGS.size))
    with np.errstate(all="ignore"):
        _math(ARGS, out)
    for row, name in enumerate(("exp", "sin", "cos", "tanh")):
        fn = c_function(name)
        expected = np.array([fn(float(x)) for x in ARGS])
        assert np.array_equal(out[row], expected, equal_nan=True), name
    assert out[0, ARGS == 800.0][0] == np.inf and out[0, ARGS == -800.0][0] == 0.0
