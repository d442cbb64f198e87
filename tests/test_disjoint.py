"""``jit.disjoint_step_kernel``: array arguments marked ``noalias`` in LLVM, and the search kernels that use it.

The speed is ``benchmarks/bench_search_block.py --callgrind 1``'s; that the marked kernels give the
one-candidate loop's doubles is ``tests/test_search_batch.py``'s. Here: that numba still honours the
flag the pipeline sets (it is not a public option, so a numba upgrade could drop it silently, and
with it the speed), that an unmarked kernel is left alone, and which kernels carry it.
"""

import re

import numpy as np
from numba import njit

from lbkan_fmu import jit
from lbkan_fmu.networks import kan_batch


def _axpy(a, x, y):
    for i in range(y.shape[0]):
        y[i] += a * x[i]


def _pointer_params(fn):
    """The attributes of each ``ptr`` parameter of ``fn``'s compiled definition (its LLVM IR)."""
    ir = fn.inspect_llvm(fn.signatures[0])
    define = next(line for line in ir.splitlines() if line.startswith("define") and "_axpy" in line)
    params = define[define.index("(") + 1:define.rindex(")")]
    return [p for p in re.split(r",\s*(?=ptr|i64|double)", params) if p.startswith("ptr")]


def test_disjoint_pipeline_marks_the_array_data_pointers_noalias():
    marked = njit(error_model="numpy", _nrt=False, pipeline_class=jit._DisjointArgs)(_axpy)
    plain = njit(error_model="numpy", _nrt=False)(_axpy)
    for fn in (marked, plain):
        y = np.ones(5)
        fn(2.0, np.arange(5.0), y)
        np.testing.assert_array_equal(y, 1.0 + 2.0 * np.arange(5.0))
    data = [p for p in _pointer_params(marked) if re.search(r"%arg\.[xy]\.4\b", p)]
    assert len(data) == 2 and all("noalias" in p for p in data), _pointer_params(marked)
    assert not any("noalias" in p for p in _pointer_params(plain) if re.search(r"%arg\.[xy]\.", p))


def test_search_kernels_are_disjoint_kernels():
    for fn in (kan_batch.kan_batch_forward, kan_batch.kan_batch_backward_add):
        assert fn._compiler.pipeline_class is jit._DisjointArgs, fn.__name__
        assert fn.targetoptions.get("_nrt") is False, fn.__name__
