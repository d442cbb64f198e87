"""Linear baseline (docs/method.md §4): linearise the plant's model, design an LQR gain, track with ``u = ẋd − f_lin(xd) − K e``.

- :mod:`~lbkan_fmu.linear.linearize`: the model a plant provides, as
  ``(A, B, f_op)`` from its drift function (``control.nlsys`` +
  ``control.linearize``) or ``(Φ, Γ, c)`` from finite differences of one step.
- :mod:`~lbkan_fmu.linear.design`: ``control.lqr`` / ``control.dlqr`` gains and
  the factories ``lqr_for_*``.
- :mod:`~lbkan_fmu.linear.controller`: :class:`LinearController`, the thin shell
  the loop steps.

The package takes a model, never a plant module: it imports nothing of ``plants``.
"""

from __future__ import annotations

import importlib

# Where each public name lives.  Imported on first use (PEP 562): the compiled loops import
# lbkan_fmu.linear.kernels, and a run of a network controller must not load python-control with it.
_HOME = {name: "controller" for name in ("FEEDFORWARDS", "LinearController")}
_HOME.update({name: "design" for name in ("DESIGNS", "design_dlqr", "design_dlqr_sampled", "design_lqr",
                                          "lqr_for_drift", "lqr_for_model", "lqr_for_plant", "lqr_for_plant_fd",
                                          "weight_matrix")})
_HOME.update({name: "linearize" for name in ("euler_equivalent", "linearize_discrete_fd", "linearize_nonlinear",
                                             "steps_its_state")})

__all__ = sorted(_HOME)


def __getattr__(name: str):
    if name not in _HOME:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(f"{__name__}.{_HOME[name]}"), name)
    globals()[name] = value
    return value
