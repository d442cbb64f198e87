"""Shared pieces of the FMUPlant tests: variable names, an FMU rewriter, a trivial controller and observer."""

from __future__ import annotations

import zipfile
from pathlib import Path

import numpy as np

from plants.fmu.plant import FMUPlant, FMUPlantOptions
from tests.mocks import NegX  # noqa: F401  (re-exported for the FMUPlant tests)

X, U, F = ("x1", "x2", "x3", "x4"), ("u1", "u2", "u3", "u4"), ("f1", "f2", "f3", "f4")
W, U3 = ("w1", "w2", "w3"), ("u1", "u2", "u3")
X0 = np.array([1.0, -2.0, 0.5, 3.0])
H_FAULT, T_FAULT = 0.125, 0.5          # binary-exact: the fault triggers at step k = 4
REPO = Path(__file__).resolve().parents[1]


def four_state(fmu_dir, name="four_state_fmi2", kind="cs", **kw) -> FMUPlant:
    return FMUPlant(fmu_dir[name], U, X, F, options=FMUPlantOptions(kind=kind, **kw))


def solver_options(kind: str, integrator: str, n_sub: int, start_values: dict | None = None) -> dict:
    """FMUPlantOptions keywords for an FMU's integrator: its own parameters (CS) or the master's (ME)."""
    start = dict(start_values or {})
    if kind == "cs":
        return {"start_values": {**start, "integrator": int(integrator == "rk4"), "n_substeps": n_sub}}
    return {"integrator": integrator, "n_substeps": n_sub, **({"start_values": start} if start else {})}


def open_loop_worst(plant, ref, us, x0, h: float, relative: bool = False) -> tuple[float, np.ndarray, np.ndarray]:
    """``(worst difference, last output of plant, last of ref)`` of two plants driven by the inputs ``us``.

    Both are reset to ``x0`` and stepped at ``t = k·h``; the difference is absolute, or relative to
    ``max(1, |ref|)`` per element when ``relative``."""
    scale = (lambda r: np.maximum(1.0, np.abs(r))) if relative else (lambda r: 1.0)
    y, r = plant.reset(x0), ref.reset(x0)
    worst = np.max(np.abs(y - r) / scale(r))
    for k in range(len(us)):
        y, r = plant.step(k * h, h, us[k]), ref.step(k * h, h, us[k])
        worst = max(worst, np.max(np.abs(y - r) / scale(r)))
    return worst, np.array(y), np.array(r)


def rewrite(src: Path, dst: Path, edit=None, drop=lambda name: False, add: dict | None = None) -> Path:
    """Copy an FMU, editing its modelDescription.xml, dropping or adding members."""
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w") as zout:
        for info in zin.infolist():
            if drop(info.filename):
                continue
            data = zin.read(info)
            if info.filename == "modelDescription.xml" and edit is not None:
                data = edit(data.decode()).encode()
            zout.writestr(info, data)
        for name, data in (add or {}).items():
            zout.writestr(name, data)
    return dst


class Recorder:
    """Observer keeping a copy of every sampled state."""

    def __init__(self, n_steps, n=4):
        self.x = np.full((n_steps, n), np.nan)
        self.status = None

    def observe(self, k, t, x, xd, u, controller):
        self.x[k] = x

    def finish(self, steps, status):
        self.steps, self.status = steps, status


def const_reference(n=4):
    zeros = np.zeros(n)
    return lambda t: (zeros, zeros)
