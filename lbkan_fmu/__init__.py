"""lbkan_fmu: the Lb-KAN adaptive controller, its baselines and their maths.

Names are imported lazily so that ``import lbkan_fmu`` (and the CLI's start-up)
does not pay for numba compilation or cache loading until a kernel is needed.
"""

from __future__ import annotations

import importlib

_EXPORTS = {
    "KAN": "lbkan_fmu.networks.kan",
    "LbKANController": "lbkan_fmu.controller",
    "Controller": "lbkan_fmu.protocol",
    "check_controller": "lbkan_fmu.protocol",
    "project": "lbkan_fmu.law",
    "LyapunovController": "lbkan_fmu.controller",
    "LawGains": "lbkan_fmu.controller",
    "DNN": "lbkan_fmu.networks.dnn",
    "LbDNNController": "lbkan_fmu.controller",
    "LSTM": "lbkan_fmu.networks.lstm",
    "LbLSTMController": "lbkan_fmu.controller",
    "LinearController": "lbkan_fmu.linear",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name):
    if name in _EXPORTS:
        return getattr(importlib.import_module(_EXPORTS[name]), name)
    raise AttributeError(f"module 'lbkan_fmu' has no attribute {name!r}")
