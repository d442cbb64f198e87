"""The input map and limits of the fused loop (:mod:`cosim.loop.fused`), chosen by the type of a record.

A controller behind an input map (:class:`lbkan_fmu.actuation_kernels.ActuatedController`, its inner
controller mapping and clipping inside its own step) hands the loop an :class:`ActuatedInputs`; every
other controller a :class:`DirectInputs`.  :func:`applied`, :func:`inputs_step` and
:func:`inputs_record` are resolved at compile time from that record, as the plant's functions are
from the plant's (:mod:`cosim.loop.fused_plants`): with :class:`DirectInputs` the loop calls
:func:`lbkan_fmu.control_step.control_step` on its own scratch and records nothing more, so the
loop without a map compiles to what it was; with :class:`ActuatedInputs` it calls
:func:`lbkan_fmu.control_step.control_step_actuated` (``τ = clip(B⁻¹ v + o)`` inside the step, the
freeze rule on the clipped channels), applies and records the mapped input, and fills the
:class:`cosim.loop.inputs.InputsObserver`'s ``v`` and ``clipped``, as the compiled FMU loop does.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba.extending import overload

from lbkan_fmu.actuation import Actuation, ActuationParams
from lbkan_fmu.control_step import control_step, control_step_actuated
from lbkan_fmu.jit import inline_kernel

_OPTIONS = {"error_model": "numpy"}


class DirectInputs(NamedTuple):
    """No input map: the law's output is the plant's input (``unused`` only gives the record a type)."""

    unused: int


class ActuatedInputs(NamedTuple):
    """An input map and limits in the fused loop.

    ``act`` the map (:class:`lbkan_fmu.actuation.ActuationParams`); ``v`` (n_u,) the law's output (the
    inner controller's ``u``), ``u`` (n_u,) the input applied (the :class:`ActuatedController`'s ``u``),
    ``clipped`` (n_u,) bool, ``counts`` (n_u + 1,) int64 (the Recorder's ``clip_counts``); ``io_v``,
    ``io_clipped`` (rows, n_u) the InputsObserver's series (0 rows: none).
    """

    act: ActuationParams
    v: np.ndarray
    u: np.ndarray
    clipped: np.ndarray
    counts: np.ndarray
    io_v: np.ndarray
    io_clipped: np.ndarray


def direct_inputs() -> DirectInputs:
    """The record of a controller without an input map."""
    return DirectInputs(0)


def actuated_inputs(controller, observers) -> ActuatedInputs:
    """The record of an :class:`~lbkan_fmu.actuation_kernels.ActuatedController` (after its ``reset``), with
    the arrays of its :class:`~cosim.loop.inputs.InputsObserver` among ``observers`` (if any)."""
    from cosim.loop.inputs import InputsObserver

    io = next((o for o in observers if type(o) is InputsObserver and o.controller is controller), None)
    n_u = controller.u.shape[0]
    io_v = io.v if io is not None else np.zeros((0, n_u))
    io_c = io.clipped if io is not None else np.zeros((0, n_u), np.bool_)
    return ActuatedInputs(controller.params, controller.inner.u, controller.u, controller.clipped,
                          controller.counts, io_v, io_c)


def identity_inputs(u) -> ActuatedInputs:
    """The record of a controller without a map in a loop that takes an :class:`ActuatedInputs` either way
    (the compiled FMU loop, :class:`cosim.loop.fmu_loop.LoopExtras`): the identity map, ``u`` (n_u,) the
    controller's own, no InputsObserver."""
    n_u = u.shape[0]
    return ActuatedInputs(Actuation(n_u).params, np.zeros(n_u), u, np.zeros(n_u, np.bool_),
                          np.zeros(n_u + 1, np.int64), np.zeros((0, n_u)), np.zeros((0, n_u), np.bool_))


@inline_kernel
def actuated_step(ai, cs, x, xd, xd_dot, e, h, u, phi):
    """:func:`inputs_step` behind the map of ``ai`` (:class:`ActuatedInputs`): ``τ = clip(B⁻¹ v + o)`` into
    ``u`` (``ai.u``) inside :func:`lbkan_fmu.control_step.control_step_actuated`, the law's ``v`` in
    ``ai.v``; the one definition the fused and the compiled FMU loop inline."""
    kind, theta, state, ip, fp, work, g, gains, ranges = cs
    return control_step_actuated(kind, x, xd, xd_dot, theta, state, ip, fp, work, g, e, gains, h, ai.v, phi,
                                 ranges, ai.act, u, ai.clipped, ai.counts)


@inline_kernel
def actuated_record(ai, row):
    """Row ``row`` of the InputsObserver's ``v`` and ``clipped`` from ``ai`` (nothing when it has 0 rows)."""
    if ai.io_v.shape[0]:
        for i in range(ai.u.shape[0]):
            ai.io_v[row, i] = ai.v[i]
            ai.io_clipped[row, i] = ai.clipped[i]


def applied(ai, u):
    """The array of the input the plant gets: the loop's scratch ``u``, or the record's mapped ``u``."""
    raise TypeError("applied is called from compiled code only")


def inputs_step(ai, cs, x, xd, xd_dot, e, h, u, phi):
    """One controller sample; returns ``‖θ̂_{k+1}‖``.

    ``cs`` is ``(kind, theta, state, ip, fp, work, g, gains, ranges)``, the controller's arrays
    (:func:`lbkan_fmu.lyapunov.unpack`, taken out once by the loop); the others as for
    :func:`lbkan_fmu.control_step.control_step`, ``u`` the :func:`applied` array.  Inlined: the tuple
    costs nothing.
    """
    raise TypeError("inputs_step is called from compiled code only")


def inputs_record(ai, row):
    """Row ``row`` of the InputsObserver's ``v`` and ``clipped`` (nothing without a map)."""
    raise TypeError("inputs_record is called from compiled code only")


def _record(ai):
    return getattr(ai, "instance_class", None)


@overload(applied, inline="always", jit_options=_OPTIONS)
def _applied_of(ai, u):
    if _record(ai) is DirectInputs:
        return lambda ai, u: u
    if _record(ai) is ActuatedInputs:
        return lambda ai, u: ai.u
    return None


@overload(inputs_step, inline="always", jit_options=_OPTIONS)
def _step_of(ai, cs, x, xd, xd_dot, e, h, u, phi):
    if _record(ai) is DirectInputs:
        def direct(ai, cs, x, xd, xd_dot, e, h, u, phi):
            kind, theta, state, ip, fp, work, g, gains, ranges = cs
            return control_step(kind, x, xd, xd_dot, theta, state, ip, fp, work, g, e, gains, h, u, phi, ranges)
        return direct
    if _record(ai) is ActuatedInputs:
        return lambda ai, cs, x, xd, xd_dot, e, h, u, phi: actuated_step(ai, cs, x, xd, xd_dot, e, h, u, phi)
    return None


@overload(inputs_record, inline="always", jit_options=_OPTIONS)
def _record_of(ai, row):
    if _record(ai) is DirectInputs:
        return lambda ai, row: None
    if _record(ai) is ActuatedInputs:
        return lambda ai, row: actuated_record(ai, row)
    return None
