"""Elementary functions for screening (:mod:`cosim.loop.screen_lanes`): polynomials LLVM vectorises.

The project's kernels call the C library's ``exp``, ``sin``, ``cos``, ``tanh``
one lane at a time (:data:`lbkan_fmu.jit.LIBM_DIRECT`): the numbers must be
glibc's, the reference loop's and the FMUs'.  Numba with PyPI's llvmlite has
no vector math library (SVML), so a loop over lanes that calls them stays
scalar.  These kernels are plain arithmetic — a Cody–Waite range reduction, a
Taylor polynomial in Horner form, the scale ``2^n`` built from the bits of a
double (:func:`_f64_from_bits`, an LLVM ``bitcast``), selects instead of
branches — so that a loop over lanes calling them compiles to SIMD code once
LLVM has inlined them.  The five public functions are ordinary compiled
functions (:data:`lbkan_fmu.jit.kernel`), not numba-IR inlined ones: LLVM
inlines each into its caller when it links the caller's module, while numba's
own inlining copied the whole body into the caller's IR at every call site
before typing it — the four drift evaluations of an RK4 step and every
activation — which made a screening loop cost about twice the compile time for
the same machine code (the LSTM's exact and screening blocks, cold: 693 s of
CPU against 328 s, loaded machine, 2026-12-24; ``rm -rf $C; time env
LBKAN_FMU_CACHE_DIR=$C python benchmarks/bench_search_block.py --screen lblstm
--candidates 8 --horizon 1 --reps 1``).  No ``fastmath``: every operation is
IEEE, the order is the source's, so the result does not depend on the vector width and the bounds below hold.

They are *not* glibc's numbers: each is within the stated ulp bound of it,
and a search scored with them (*screening*) is re-decided by the exact loop
(:func:`cosim.studies.init_search.search`).

Bounds (``ulp`` of the reference value, against glibc's ``math`` function,
itself within 1 ulp of the true value; derived below, held by
``tests/test_search_screen_math.py`` on a dense grid, random points and the
edges of each domain):

========  ========================  ==========  ===============================================
function  domain                    bound       outside the domain
========  ========================  ==========  ===============================================
exp       [−708, 708]               2 ulp       clamped to ±708 (≤ 3.3e−308 for 0, ≥ 3e307 for inf)
sin, cos  |x| ≤ 1e6                 2 ulp       finite but unbounded error for |x| < 2⁵¹
tanh      all finite x              4 ulp       (inf → ±1, NaN → NaN)
========  ========================  ==========  ===============================================

NaN gives NaN everywhere (the clamps are written so that a NaN passes them).

Derivations.

- ``exp``: ``n = round(x/ln 2)`` by the shifter ``1.5·2⁵²`` (exact for |x/ln 2| < 2⁵¹),
  ``r = (x − n·L₁) − n·L₂`` with ``L₁`` the 32 leading bits of ln 2 (``n·L₁`` exact for |n| < 2²¹,
  ``x − n·L₁`` exact by Sterbenz), ``|r| ≤ ln 2 / 2 + 2⁻⁴⁰``; error of ``r`` ≤ ½ ulp(r) +
  |n|·|ln 2 − L₁ − L₂| ≤ ½ ulp(r) + 1.2e−23, i.e. ≤ 0.5 ulp of ``e^r`` (|de^r| = e^r |dr|).
  ``e^r`` by Taylor to degree 13: truncation ≤ |r|¹⁴/14! · e^{|r|} < 6e−18 relative (0.03 ulp);
  Horner's 26 roundings on terms that shrink geometrically (ratio ≤ |r|/2 < 0.18) ≤ 0.6 ulp; the scale
  by ``2ⁿ`` is exact (not subnormal: |n| ≤ 1022 for |x| ≤ 708; a subnormal result rounds once more,
  ½ ulp).  Total ≤ 1.2 ulp, stated 2 (against glibc, + its ≤ 0.5).
- ``sin``, ``cos``: ``n = round(x·2/π)``, ``r = x − n·(P₁ + P₂ + P₃ + P₄)`` with ``P₁ … P₃`` 33-bit
  pieces of π/2 (``n·Pᵢ`` exact for |n| < 2²⁰, |x| ≤ 1e6), ``P₄`` the next 53 bits: the pieces miss
  π/2 by 7.4e−49, so ``r``'s error is the rounding of the last three subtractions, each ≤ ½ ulp of its
  (shrinking) result, and exact by Sterbenz when they cancel — ≤ 1.5 ulp(r) relative.  ``|r| ≤ π/4``:
  sin by Taylor to degree 17 (truncation ≤ (π/4)¹⁸/19! < 1e−19 relative), cos to degree 16
  (truncation ≤ (π/4)¹⁸/18! < 3e−18); Horner in ``r²`` with geometrically shrinking terms ≤ 0.6 ulp;
  the quadrant ``n mod 4`` picks ±sin r or ±cos r.  sin's error on ``r`` passes through with factor
  ``r cos r / sin r ≤ 1``, cos's with ``r tan r ≤ 0.79``.  Total ≤ 1.5 · … ≤ 2 ulp.
- ``tanh``: ``tanh x = sign(x) · m / (m + 2)`` with ``m = e^{2|x|} − 1``; for ``2|x| < ln 2 / 2``
  ``m`` is the Taylor polynomial of ``expm1`` to degree 13 (≤ 0.6 ulp, no cancellation), else
  ``exp(2|x|) − 1`` (``exp``'s error grows by ``e^y/(e^y − 1) ≤ 3.4``, plus ½ ulp), ``2|x|`` clamped
  to 40 (tanh 20 rounds to 1).  The quotient's relative error is ``m``'s times ``2/(m + 2) ≤ 0.83``
  plus the sum's and the division's roundings (1 ulp): ≤ 0.83·(3.4·1.2 + 0.5) + 1 ≤ 4.8 ulp, stated
  4 (measured: 3, at small |x|, where the sum and the division round).
"""

from __future__ import annotations

import math

import numpy as np
from llvmlite import ir
from numba.core import types
from numba.extending import intrinsic

from lbkan_fmu.jit import inline_kernel, kernel

#: Stated bounds (ulp against glibc) on :data:`DOMAINS`; the tests and the docs read these.
ULP_BOUND = {"exp": 2.0, "sin": 2.0, "cos": 2.0, "tanh": 4.0}
#: The domain of each bound (closed interval).
DOMAINS = {"exp": (-708.0, 708.0), "sin": (-1e6, 1e6), "cos": (-1e6, 1e6), "tanh": (-np.inf, np.inf)}

_SHIFTER = 6755399441055744.0          # 1.5·2⁵²: x + it rounds x to an integer held in the low bits
_SHIFTER_BITS = 0x4338000000000000     # its bit pattern
_LOG2E = 1.4426950408889634
_LN2_HI = 6.93147180369123816490e-01   # 0x1.62e42feep-1: 32 bits, n·_LN2_HI exact for |n| < 2²¹
_LN2_LO = 1.90821492927058770002e-10
_EXP_CLAMP = 708.0
_TWO_OVER_PI = 0.63661977236758138243
_P1 = 1.57079632673412561417e+00       # π/2 in pieces: 33, 33, 33 and 53 bits (fdlibm's)
_P2 = 6.07710050630396597660e-11
_P3 = 2.02226624871116645580e-21
_P4 = 8.47842766036889956997e-32
_HALF_LN2 = 0.34657359027997264       # below: tanh's expm1 by its polynomial
# The Taylor coefficients, highest degree first (Horner's order): e^r − 1 from 1/13! down to 1 (times r
# after); sin r = r + r z (1/17! z⁷ − … − 1/3!) and cos r = 1 + z (1/16! z⁷ − … − 1/2), z = r².
_EXPM1_C = tuple(1.0 / math.factorial(j) for j in range(13, 0, -1))
_SIN_C = tuple((-1.0) ** ((j - 1) // 2) * (1.0 / math.factorial(j)) for j in range(17, 2, -2))
_COS_C = tuple((-1.0) ** (j // 2) * (1.0 / math.factorial(j)) for j in range(16, 1, -2))


@intrinsic
def _f64_from_bits(typingctx, bits):
    """The double whose bit pattern is the int64 ``bits`` (an LLVM ``bitcast``: vectorisable)."""
    def codegen(context, builder, signature, args):
        return builder.bitcast(args[0], ir.DoubleType())
    return types.float64(types.int64), codegen


@intrinsic
def _bits_of_f64(typingctx, x):
    """The int64 bit pattern of the double ``x`` (an LLVM ``bitcast``)."""
    def codegen(context, builder, signature, args):
        return builder.bitcast(args[0], ir.IntType(64))
    return types.int64(types.float64), codegen


@inline_kernel
def _round_shift(y):
    """``(n, n as int64)`` with ``n`` = ``y`` rounded to nearest (|y| < 2⁵¹), by the shifter."""
    k = y + _SHIFTER
    return k - _SHIFTER, _bits_of_f64(k) - _SHIFTER_BITS


@inline_kernel
def _horner(z, c):
    """``c[0] z^(m−1) + c[1] z^(m−2) + … + c[m−1]`` in Horner form, ``c`` a tuple of m constants."""
    p = c[0]
    for i in range(1, len(c)):
        p = p * z + c[i]
    return p


@inline_kernel
def _expm1_poly(r):
    """``e^r − 1`` for |r| ≤ ln 2 / 2: Taylor to degree 13, Horner (no cancellation)."""
    return _horner(r, _EXPM1_C) * r


@inline_kernel
def _exp_poly(r):
    """``e^r`` for |r| ≤ ln 2 / 2: :func:`_expm1_poly` ``+ 1`` (Taylor to degree 13, Horner's last step)."""
    return _expm1_poly(r) + 1.0


@kernel
def exp(x):
    """``e^x`` within 2 ulp of glibc's on [−708, 708] (module docstring); clamped outside; NaN → NaN."""
    if x > _EXP_CLAMP:
        x = _EXP_CLAMP
    if x < -_EXP_CLAMP:
        x = -_EXP_CLAMP
    n, ni = _round_shift(x * _LOG2E)
    r = (x - n * _LN2_HI) - n * _LN2_LO
    return _exp_poly(r) * _f64_from_bits((ni + 1023) << 52)


@inline_kernel
def _reduce_pio2(x):
    """``(r, n mod 4)``: ``x = n·π/2 + r``, |r| ≤ π/4, four-piece Cody–Waite (|x| ≤ 1e6)."""
    n, ni = _round_shift(x * _TWO_OVER_PI)
    r = x - n * _P1
    r = r - n * _P2
    r = r - n * _P3
    r = r - n * _P4
    return r, ni & 3


@inline_kernel
def _sin_poly(r):
    """``sin r`` for |r| ≤ π/4: Taylor to degree 17 in Horner form in ``r²``."""
    z = r * r
    return r + r * z * _horner(z, _SIN_C)


@inline_kernel
def _cos_poly(r):
    """``cos r`` for |r| ≤ π/4: Taylor to degree 16 in Horner form in ``r²``."""
    z = r * r
    return 1.0 + z * _horner(z, _COS_C)


@inline_kernel
def _quadrant(r, q):
    """``sin(r + q·π/2)`` from both polynomials (selects, no branch)."""
    s = _sin_poly(r)
    c = _cos_poly(r)
    v = c if (q & 1) == 1 else s
    return -v if (q & 2) == 2 else v


@kernel
def sin(x):
    """``sin x`` within 2 ulp of glibc's for |x| ≤ 1e6 (module docstring); NaN, ±inf → NaN."""
    r, q = _reduce_pio2(x)
    return _quadrant(r, q)


@kernel
def cos(x):
    """``cos x`` within 2 ulp of glibc's for |x| ≤ 1e6 (module docstring); NaN, ±inf → NaN."""
    r, q = _reduce_pio2(x)
    return _quadrant(r, q + 1)


@kernel
def tanh(x):
    """``tanh x`` within 4 ulp of glibc's for every finite ``x`` (module docstring); NaN → NaN."""
    y = 2.0 * abs(x)
    if y > 40.0:
        y = 40.0
    small = _expm1_poly(y)
    large = exp(y) - 1.0
    m = small if y < _HALF_LN2 else large
    t = m / (m + 2.0)
    return -t if x < 0.0 else t


@kernel
def apply(name, x, out):
    """``out[i] = f(x[i])`` for ``f`` the function ``name`` (0 exp, 1 sin, 2 cos, 3 tanh): for the tests and
    :func:`vectorised` (one SIMD loop per function)."""
    if name == 0:
        for i in range(x.shape[0]):
            out[i] = exp(x[i])
    elif name == 1:
        for i in range(x.shape[0]):
            out[i] = sin(x[i])
    elif name == 2:
        for i in range(x.shape[0]):
            out[i] = cos(x[i])
    else:
        for i in range(x.shape[0]):
            out[i] = tanh(x[i])


#: The codes of :func:`apply`.
CODES = {"exp": 0, "sin": 1, "cos": 2, "tanh": 3}


def evaluate(name: str, x) -> np.ndarray:
    """``f(x)`` elementwise (1-D float array) for ``name`` in :data:`CODES`."""
    x = np.ascontiguousarray(x, dtype=float)
    out = np.empty_like(x)
    apply(CODES[name], x, out)
    return out


def vectorised() -> bool:
    """Whether :func:`apply`'s loops compiled to packed (SIMD) double arithmetic (``mulpd``/``vmulpd``)."""
    asm = "\n".join(apply.inspect_asm().values())
    return "mulpd" in asm


@kernel
def sigmoid(z):
    """``1 / (1 + e^{−z})`` with :func:`exp`: the LSTM's gates in the screening loop; within 4 ulp of
    the same expression with glibc's ``exp`` for |z| ≤ 708 (``exp``'s 2 ulp pass through the sum with
    a factor ``e^{−z}/(1 + e^{−z}) ≤ 1`` and the quotient unchanged; the sum and the quotient round
    on either side, ½ ulp each: 4; measured 4, at z ≈ −37 where ``1 + e^{−z}`` rounds)."""
    return 1.0 / (1.0 + exp(-z))


# The exact kernels' instances of the factories that take their elementary functions
# (:func:`lbkan_fmu.networks.kan_batch_features.features_with`, ...): the C library's, as before.

@inline_kernel
def libm_exp(x):
    """The C library's ``exp`` (:data:`lbkan_fmu.jit.LIBM_DIRECT`), for the exact kernels' factories."""
    return np.exp(x)


@inline_kernel
def libm_tanh(x):
    """The C library's ``tanh``, for the exact kernels' factories."""
    return np.tanh(x)
