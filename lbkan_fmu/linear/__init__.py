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

from lbkan_fmu.linear.controller import FEEDFORWARDS, LinearController
from lbkan_fmu.linear.design import (DESIGNS, design_dlqr, design_dlqr_sampled, design_lqr, lqr_for_drift,
                                     lqr_for_model, lqr_for_plant, lqr_for_plant_fd, weight_matrix)
from lbkan_fmu.linear.linearize import (euler_equivalent, linearize_discrete_fd, linearize_nonlinear,
                                        steps_its_state)

__all__ = ["DESIGNS", "FEEDFORWARDS", "LinearController", "design_dlqr", "design_dlqr_sampled", "design_lqr",
           "euler_equivalent", "linearize_discrete_fd", "linearize_nonlinear", "lqr_for_drift", "lqr_for_model",
           "lqr_for_plant", "lqr_for_plant_fd", "steps_its_state", "weight_matrix"]
