"""A kernel's floating-point flags are its own, whichever compiled caller compiles it first.

numba compiles a function that a compiled caller calls for the first time with the caller's
``fastmath`` when the function sets none, and keeps that code for the signature (in memory and in
the disk cache).  The project's decorators set ``fastmath=False`` (:mod:`lbkan_fmu.jit`), so an
exact kernel reached first from a contracted screening kernel stays exact.

The probe: ``a·b + c`` with ``a = 1 + 2⁻³⁰``, ``b = 1 − 2⁻³⁰``, ``c = −1``.  Rounded twice, ``a·b``
is 1 and the sum 0; fused into one multiply-add it is ``−2⁻⁶⁰``.
"""

import os

import pytest
from numba import njit

from lbkan_fmu import jit

A, B, C = 1.0 + 2.0**-30, 1.0 - 2.0**-30, -1.0

HAS_FMA = os.path.exists("/proc/cpuinfo") and " fma" in open("/proc/cpuinfo").read()


def _product_sum(a, b, c):
    return a * b + c


_unset = njit(_product_sum)        # numba's default: the flag not set


@jit.kernel
def _kernel(a, b, c):
    return a * b + c


@jit.step_kernel
def _step(a, b, c):
    return a * b + c


def _contracted_caller(callee):
    """A contracted compiled caller of ``callee`` alone (one each: LLVM would merge three equal
    products, dropping the flags they do not share)."""
    return njit(fastmath={"contract"})(lambda a, b, c: callee(a, b, c))


@pytest.mark.skipif(not HAS_FMA, reason="no FMA on this CPU (x86 Linux only)")
def test_a_kernel_compiled_first_from_a_contracted_caller_is_not_contracted():
    assert _contracted_caller(_unset)(A, B, C) == -(2.0**-60)     # numba's inheritance, guarded against, is real
    assert _unset(A, B, C) == -(2.0**-60)                          # and it stays: the code kept for the signature
    assert _contracted_caller(_kernel)(A, B, C) == 0.0 and _contracted_caller(_step)(A, B, C) == 0.0
    assert _kernel(A, B, C) == 0.0 and _step(A, B, C) == 0.0


def test_the_project_decorators_set_fastmath_themselves():
    for deco in (jit.kernel, jit.step_kernel, jit.disjoint_step_kernel):
        assert deco(_product_sum).targetoptions["fastmath"] is False
    assert jit.screen_step_kernel(_product_sum).targetoptions["fastmath"] == {"contract"}
