"""The one classical Runge–Kutta step (and forward Euler step) of the project's plants.

Modelled on SciPy's ``scipy.integrate._ivp.rk.rk_step``: a free function of
the derivative function and the state, ``k1 = f(t, x)`` handed in (the caller
has it: for a cost, or from the previous step), the stages of the classical
tableau

    c = (0, 1/2, 1/2, 1),  a21 = a32 = 1/2,  a43 = 1,  b = (1, 2, 2, 1)/6

taken in place.  Three callers share it: the built-in plant
(:func:`plants.four_state.advance_lanes`, every lane at once, compiled), the
model-exchange solver of an FMU plant (:mod:`plants.fmu.model_exchange`,
interpreted) and its compiled twin (:mod:`plants.fmu.step_kernels`), so the
three give the same numbers bit for bit: each stage point is
``x + k·(a h)``, the update ``x + (((k1 + 2 k2) + 2 k3) + k4)·(h/6)``, in
that order.

The derivative ``fun(ctx, j, t, xs, k)`` writes ``f(t, xs)`` into ``k``, the
slope ``k_{j+1}`` (``j`` = 1, 2, 3; ``xs`` is the stage point; ``k1`` is the
caller's), and returns 0, or non-zero to stop the step (an FMU call that
failed).  ``j`` lets it name the stage's arrays its own way (an FMU's by C
address) or keep what depends on ``t`` alone for ``k3``, whose time is ``k2``'s.

:func:`rk4_stepper` makes the step for one ``fun``: ``fun`` is a free
variable of the step, which numba inlines where the step is called (an
argument would be a call it cannot inline, with reference counts for its
arrays), and the step compiles to the code it replaced.  :func:`rk4_python`
makes the same step for the interpreter, from the same source.  (The
project's FMUs integrate in C, ``fmus/src/common/model_core.c``, with the
same expressions: a binary that stands alone.)
"""

from __future__ import annotations

from lbkan_fmu.jit import inline_kernel


@inline_kernel
def stage_point(x, a, k, xs):
    """``xs = x + k·a``: the point of the next stage (``a`` is ``a_ij h``)."""
    for i in range(x.shape[0]):
        xs[i] = x[i] + k[i] * a


@inline_kernel
def rk4_update(x, h, k1, k2, k3, k4):
    """``x = x + (((k1 + 2 k2) + 2 k3) + k4)·(h/6)``, the weights ``b`` of the classical tableau."""
    h6 = h / 6
    for i in range(x.shape[0]):
        acc = k1[i] + k2[i] * 2.0
        acc = acc + k3[i] * 2.0
        acc = acc + k4[i]
        x[i] = x[i] + acc * h6


@inline_kernel
def euler_update(x, h, k1):
    """``x = x + k1·h``: one forward Euler step with ``k1 = f(t, x)``."""
    for i in range(x.shape[0]):
        x[i] = x[i] + k1[i] * h


def _rk4_source(fun, point, update):
    """The RK4 step over the derivative ``fun`` and the array operations ``point``, ``update``."""

    def rk4_step(ctx, t, h, x, xs, k1, k2, k3, k4):
        """One classical RK4 step of ``x`` in place from ``t`` to ``t + h``, ``k1 = f(t, x)`` given.

        ``xs``, ``k2``, ``k3``, ``k4`` are scratch of ``x``'s shape (``k2``-``k4``
        hold the stages' slopes afterwards).  Returns 0, or 1 when ``fun`` stopped
        the step (``x`` then unchanged).
        """
        half = h / 2
        point(x, half, k1, xs)
        if fun(ctx, 1, t + half, xs, k2):
            return 1
        point(x, half, k2, xs)
        if fun(ctx, 2, t + half, xs, k3):
            return 1
        point(x, h, k3, xs)
        if fun(ctx, 3, t + h, xs, k4):
            return 1
        update(x, h, k1, k2, k3, k4)
        return 0

    return rk4_step


def rk4_stepper(fun):
    """The compiled RK4 step for the derivative kernel ``fun`` (an ``inline_kernel``), inlined where called.

    Parameters
    ----------
    fun : numba dispatcher
        ``fun(ctx, j, t, xs, k) -> int``: ``k = f(t, xs)`` for stage ``j``; 0, or non-zero to stop.

    Returns
    -------
    numba dispatcher
        ``rk4_step(ctx, t, h, x, xs, k1, k2, k3, k4) -> int`` (0, or 1 if ``fun`` stopped it).
    """
    return inline_kernel(_rk4_source(fun, stage_point, rk4_update))


def rk4_python(fun):
    """:func:`rk4_stepper` for the interpreter: the same step, calling the Python function ``fun``.

    Parameters
    ----------
    fun : callable
        ``fun(ctx, j, t, xs, k)``, as for :func:`rk4_stepper` (``None`` counts as 0).

    Returns
    -------
    function
        ``rk4_step(ctx, t, h, x, xs, k1, k2, k3, k4)``.
    """
    return _rk4_source(fun, stage_point.py_func, rk4_update.py_func)
