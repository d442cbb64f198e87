"""Human names of scenario keys for the axes of the figures (``controller.lbkan.gamma`` → "Γ (Lb-KAN)").

:data:`AXIS_LABELS` names the keys a sweep is most often over, in the
paper's symbols where it has one; :func:`axis_label` falls back, for a key
under ``controller.<network>`` not in the table, on the key's last part
with the network's name (``controller.lbkan.spline_order`` → "spline order
(Lb-KAN)"), and otherwise on the key itself, so nothing is ever unnamed.
"""

from __future__ import annotations

from cosim.storage.run_folder import LABELS, label

#: Key → label; "(Lb-KAN)" etc. says which network reads the key.
AXIS_LABELS = {
    "controller.lbkan.gamma": "Γ (Lb-KAN)",
    "controller.lbdnn.gamma": "Γ (Lb-DNN)",
    "controller.lblstm.gamma": "Γ (Lb-LSTM)",
    "controller.lbkan.grid_size": "grid size G (Lb-KAN)",
    "controller.lbkan.spline_order": "spline order k (Lb-KAN)",
    "controller.lblstm.units": "LSTM units (Lb-LSTM)",
    "controller.k_e": "feedback gain kₑ",
    "controller.k_s": "robust gain kₛ",
    "controller.theta_bar": "bound θ̄ on ‖θ̂‖",
    "controller.init_low": "θ̂(0) lower bound",
    "controller.init_high": "θ̂(0) upper bound",
    "run.step": "step h [s]",
    "run.duration": "duration [s]",
    "run.steady_from": "steady-state start [s]",
    "run.seed": "seed",
    "plant.d_amp": "disturbance amplitude",
    "plant.d_freq": "disturbance frequency [rad/s]",
    "plant.n_substeps": "plant substeps per step",
    "reference.offset": "reference offset",
}


def axis_label(key: str) -> str:
    """The human label of scenario key ``key`` (:data:`AXIS_LABELS`, else the fallback of the module)."""
    if key in AXIS_LABELS:
        return AXIS_LABELS[key]
    parts = key.split(".")
    if len(parts) == 3 and parts[0] == "controller" and parts[1] in LABELS:
        return f"{parts[2].replace('_', ' ')} ({label(parts[1])})"
    return key
