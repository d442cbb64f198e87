"""The built-in plants of the fused loop (:mod:`cosim.loop.fused`), chosen by the type of their record.

:func:`plant_drift`, :func:`plant_advance` and :func:`plant_scratch` are resolved at compile time from
the plant's parameter record: :class:`plants.four_state.PlantParams` (the paper plant, its RK4 with the
first stage's drift known), :class:`plants.linear.LinearParams` (the built-in linear plant; the fused
loop takes it for ``[plant] order = 2``) or :class:`plants.arm.ArmParams` (the two-link arm: its
:func:`plants.arm.arm_drift` and :func:`plants.arm.arm_advance`, the one RK4 of :mod:`plants.rk4`).
So one loop is written once and each plant's specialisation is exactly its own code: the four-state
loop compiles to what it was.
"""

from __future__ import annotations

import importlib

import numpy as np
from numba.extending import overload

from plants.four_state import PlantParams, advance_known, drift, scratch

_OPTIONS = {"error_model": "numpy"}


def plant_drift(pp, x, f):
    """``f = f(x)``, the plant's drift (n,) (the linear plant's ``A x``, for order 2 ``[q̇; f]``; the arm's
    ``[q̇; f(q, q̇)]``)."""
    raise TypeError("plant_drift is called from compiled code only")


def plant_advance(t, h, x, u, f, pp, work, pt):
    """Advance ``x`` over ``[t, t + h]`` with ``u`` held; ``f = f(x)`` already computed (:func:`plant_drift`)."""
    raise TypeError("plant_advance is called from compiled code only")


def plant_scratch(pp, n):
    """``(work, pt)``, the scratch :func:`plant_advance` takes for an n-state plant."""
    raise TypeError("plant_scratch is called from compiled code only")


def _record(pp):
    return getattr(pp, "instance_class", None)


def _named(where: str):
    """The object ``where`` (``"module.name"``), its module imported here, when a loop is typed, not
    when the four-state loop is loaded from the cache (the linear plant and the arm, which brings
    :mod:`fmus.models`: ~7 ms of a run's start)."""
    module, name = where.rsplit(".", 1)
    return getattr(importlib.import_module(module), name)


def _is(pp, where: str) -> bool:
    return _record(pp) is _named(where)


LINEAR, ARM = "plants.linear.LinearParams", "plants.arm.ArmParams"


@overload(plant_drift, inline="always", jit_options=_OPTIONS)
def _drift_of(pp, x, f):
    if _record(pp) is PlantParams:
        return lambda pp, x, f: drift(x, f)
    if _is(pp, LINEAR):
        linear_drift = _named("plants.linear.linear_drift")
        return lambda pp, x, f: linear_drift(pp.a, x, f)
    if _is(pp, ARM):
        arm_drift = _named("plants.arm.arm_drift")
        return lambda pp, x, f: arm_drift(pp, x, f)
    return None


@overload(plant_advance, inline="always", jit_options=_OPTIONS)
def _advance_of(t, h, x, u, f, pp, work, pt):
    if _record(pp) is PlantParams:
        return lambda t, h, x, u, f, pp, work, pt: advance_known(t, h, x, u, f, pp, work, pt)
    if _is(pp, LINEAR):
        linear_advance = _named("plants.linear.linear_advance")
        return lambda t, h, x, u, f, pp, work, pt: linear_advance(t, h, x, u, pp, work)
    if _is(pp, ARM):        # f is the drift without τ: not the first stage's slope
        arm_advance = _named("plants.arm.arm_advance")
        return lambda t, h, x, u, f, pp, work, pt: arm_advance(t, h, x, u, pp, work)
    return None


@overload(plant_scratch, inline="always", jit_options=_OPTIONS)
def _scratch_of(pp, n):
    if _record(pp) is PlantParams:
        return lambda pp, n: scratch(1)
    if _is(pp, LINEAR):
        return lambda pp, n: (np.zeros((7, n)), np.zeros((4, 4)))
    if _is(pp, ARM):
        return lambda pp, n: (np.zeros((6, 4)), np.zeros((4, 4)))
    return None
