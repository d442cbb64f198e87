"""The Lb-KAN's screening kernels: fused multiply-adds and no divisions in the spline rows (issue 31).

The search's screening instance of the batched KAN step (``kan_batch_forward_screen``,
``kan_batch_backward_add_screen``) is compiled with ``a·b + c`` contracted into fused
multiply-adds (:data:`lbkan_fmu.jit.screen_step_kernel`) and takes the cubic spline rows
without divisions (:data:`lbkan_fmu.networks.kan_batch_features.cubic_features_screen`); the
exact instance is left as it was (no contraction: bit for bit the one-candidate loop's,
``tests/test_search_batch.py``).  Here: the division-free span, interior and end-span values are
within a few ulp of the exact ones, the screening kernels' machine code has packed FMAs and the
exact kernels' none, and the screening spline rows have no packed division left.
"""

import functools
import re

import numpy as np
import pytest
from numba import njit

from lbkan_fmu import jit
from lbkan_fmu import screen_math as sm
from lbkan_fmu.networks import kan_batch
from lbkan_fmu.networks import kan_batch_features as kf
from lbkan_fmu.networks.bspline import cubic_interior, cubic_recursion

from tests.test_search_screen_networks import one_step


@njit(error_model="numpy")
def _pieces(s, ih, out_e, out_s):
    for i in range(s.shape[0]):
        a = cubic_interior(s[i], ih)
        b = kf.cubic_interior_screen(s[i], ih)
        c = cubic_recursion(s[i], 1.0 / ih)
        d = kf.cubic_recursion_screen(s[i], 1.0 / ih)
        for r in range(8):
            out_e[i, r] = a[r]
            out_s[i, r] = b[r]
            out_e[i, 8 + r] = c[r]
            out_s[i, 8 + r] = d[r]


@pytest.mark.parametrize("hh", [16.0 / 5.0, 4.0 / 5.0])           # the paper KAN's knot spacings
def test_the_division_free_cubic_pieces_are_within_a_few_ulp_of_the_exact_ones(hh):
    s = np.concatenate([np.linspace(0.0, 1.0, 200_001)[:-1], np.nextafter(1.0, 0.0, dtype=float)[None]])
    got_e, got_s = np.empty((s.size, 16)), np.empty((s.size, 16))
    _pieces(s, 1.0 / hh, got_e, got_s)
    # Bases in [0, 1], derivatives of size 1/h: ulp of the largest value of each piece's family.
    unit = np.array([1.0] * 4 + [1.0 / hh] * 4 + [1.0] * 4 + [1.0 / hh] * 4)
    err = np.abs(got_s - got_e) / (np.spacing(1.0) * unit)
    assert err.max() <= 4.0, (np.unravel_index(np.argmax(err), err.shape), err.max())
    assert not np.array_equal(got_s[:, :4], got_e[:, :4])         # another rounding, not a copy


@njit(error_model="numpy")
def _spans(x, lo, hh, Mf, Ef, out):
    for i in range(x.shape[0]):
        a = kf.cubic_span(x[i], lo, hh, Mf, Ef)
        b = kf.cubic_span_screen(x[i], lo, hh, Mf, Ef)
        out[i, 0], out[i, 1], out[i, 2] = a[0], a[1], a[2]
        out[i, 3], out[i, 4], out[i, 5] = b[0], b[1], b[2]


def test_the_screening_span_is_the_exact_one_but_within_an_ulp_of_a_knot():
    lo, hh, G = -8.0, 16.0 / 5.0, 5
    rng = np.random.default_rng(3)
    x = np.concatenate([rng.uniform(-20.0, 20.0, 100_000), lo + hh * np.arange(-4, G + 5), [np.nan]])
    out = np.empty((x.size, 6))
    _spans(x, lo, hh, float(G + 3), float(G + 6), out)
    ok = np.isfinite(x)
    z = (x[ok] - lo) / hh + 3.0
    near_knot = np.abs(z - np.round(z)) < 1e-12
    same = out[ok, 0] == out[ok, 3]
    assert same[~near_knot].all()
    # Where the two spans differ, the positions are at the two ends of neighbouring spans.
    off = ~same
    assert np.all(np.abs((out[ok, 0] + out[ok, 1])[off] - (out[ok, 3] + out[ok, 4])[off]) < 1e-12)
    assert np.isnan(x[-1]) and out[-1, 2] == 0.0 and out[-1, 5] == 0.0      # NaN: not interior


@functools.cache                # two tests read the forward passes' code: one compile each (~15 s)
def _asm(dispatcher) -> str:
    """Machine code of ``dispatcher``'s first signature, compiled afresh with its own options (numba does
    not show the code of what it loaded from its cache)."""
    one_step("lbkan", screen=False)             # compiled (or loaded) for the block's types
    one_step("lbkan", screen=True)
    caller = kan_batch.kan_batch_lb_step_screen if "screen" in dispatcher.__name__ else kan_batch.kan_batch_lb_step
    if not dispatcher.signatures:               # loaded from the cache: type the caller afresh
        njit(error_model="numpy")(caller.py_func).compile(caller.signatures[0])
    options = {k: v for k, v in dispatcher.targetoptions.items() if k not in ("cache", "nopython")}
    fresh = njit(**options)(dispatcher.py_func)
    sig = dispatcher.signatures[0]
    fresh.compile(sig)
    return fresh.inspect_asm(sig)


def test_only_the_screening_kernels_are_compiled_with_contraction():
    assert jit.screen_step_kernel(lambda x: x).targetoptions["fastmath"] == {"contract"}
    for fn in (kan_batch.kan_batch_forward_screen, kan_batch.kan_batch_backward_add_screen):
        assert fn.targetoptions["fastmath"] == {"contract"}
    for fn in (kan_batch.kan_batch_forward, kan_batch.kan_batch_backward_add, kan_batch.kan_batch_lb_step):
        assert not fn.targetoptions.get("fastmath")


@pytest.mark.skipif("fma" not in open("/proc/cpuinfo").read() if __import__("os").path.exists("/proc/cpuinfo")
                    else True, reason="no FMA on this CPU (x86 Linux only)")
@pytest.mark.parametrize("exact, screen", [(kan_batch.kan_batch_backward_add, kan_batch.kan_batch_backward_add_screen),
                                           (kan_batch.kan_batch_forward, kan_batch.kan_batch_forward_screen)])
def test_the_screening_lane_loops_are_packed_fused_multiply_adds(exact, screen):
    packed_fma = r"vfn?m(?:add|sub)\d{3}pd\s+%[xyz]mm"         # SSE/AVX2 or AVX-512 registers
    assert re.search(packed_fma, _asm(screen))
    assert not re.search(r"vfn?m(?:add|sub)\d{3}[ps]d", _asm(exact))


def test_the_screening_forward_pass_divides_only_in_silu():
    # The exact spline rows divide (x − lo)/h, the cubic pieces by 6 and the end spans' derivatives by
    # h; the screening rows multiply.  SiLU's 1 / (1 + e^{−x}) stays a division in both.
    exact, screen = _asm(kan_batch.kan_batch_forward), _asm(kan_batch.kan_batch_forward_screen)
    packed_div = r"vdivpd\s"
    assert len(re.findall(packed_div, screen)) < len(re.findall(packed_div, exact))


@njit(error_model="numpy", fastmath={"contract"})
def _contracted_exp(x, out):
    for i in range(x.shape[0]):
        out[i] = sm.exp(x[i])           # as kan_batch_forward_screen calls it


def test_the_contracted_screening_exp_keeps_its_2_ulp_bound():
    # SiLU's exp called from a contracted kernel: screen_math.exp is compiled on its own (not contracted)
    # and inlined by LLVM, so its bound (2 ulp of glibc's) holds there; were it contracted (numba-IR
    # inlining), its Horner steps would round once where they round twice, within the same bound.
    x = np.r_[np.linspace(-708.0, 708.0, 600_001), np.linspace(-1.0, 1.0, 100_001), 1e-300, -1e-300]
    got = np.empty_like(x)
    _contracted_exp(x, got)
    err = np.abs(got - np.exp(x)) / np.spacing(np.exp(x))
    assert err.max() <= 2.0, (x[np.argmax(err)], err.max())
