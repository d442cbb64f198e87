"""The names of the network's inputs in a run folder: ``x1 … xn``, or for the second-order law ζ's by the plant.

The first-order law's network reads the state ``x`` (the paper's ``x_i``).  The second-order law's
reads ``ζ = [q; q̇]`` or, with ``[controller] network_input = "state+reference"``,
``ζ = [q; q̇; qd; q̇d; q̈d]`` (docs/method.md, second-order plants): its inputs are named by the
plant's positions and velocities — an FMU's ``positions`` / ``velocities``, the arm's joints
``q1, q2`` (velocities ``q̇1, q̇2``), the built-in linear plant's ``q_i``, ``q̇_i`` — and the
reference's ``qd_i``, ``q̇d_i``, ``q̈d_i`` after them.  Read from the folder's ``scenario.toml`` on
its own (a scenario whose FMU has moved still names its inputs).
"""

from __future__ import annotations

from pathlib import Path

from cosim.storage.names import SCENARIO

#: The arm's joint names (:class:`plants.arm.ArmPlant`'s positions): q1, q2.
ARM_JOINTS = ("q1", "q2")


def input_names(folder: Path, width: int) -> list[str]:
    """The names of the ``width`` network inputs of the run in ``folder`` (``x1 … x<width>`` when not order 2).

    For order 2 the names of ζ (module docstring); ``x_i`` too when the scenario cannot be read or
    its ζ does not have ``width`` entries.
    """
    import tomllib

    plain = [f"x{i + 1}" for i in range(width)]
    try:
        data = tomllib.loads((Path(folder) / SCENARIO).read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError):
        return plain
    names = zeta_names(data.get("plant", {}), data.get("controller", {}))
    return names if names is not None and len(names) == width else plain


def zeta_names(plant: dict, controller: dict) -> list[str] | None:
    """ζ's names from a scenario's ``[plant]`` and ``[controller]`` tables; None for a first-order plant."""
    kind = plant.get("kind", "four_state")
    if kind != "arm" and plant.get("order", 1) != 2:
        return None
    if kind == "arm":
        q = list(ARM_JOINTS)
        qd = [f"q̇{i + 1}" for i in range(len(q))]
    elif kind == "fmu" and plant.get("positions") and plant.get("velocities"):
        q, qd = [str(v) for v in plant["positions"]], [str(v) for v in plant["velocities"]]
    elif kind == "linear" and plant.get("a"):
        n = len(plant["a"]) // 2
        q, qd = [f"q{i + 1}" for i in range(n)], [f"q̇{i + 1}" for i in range(n)]
    else:
        return None
    names = q + qd
    if controller.get("network_input", "state") == "state+reference":
        idx = range(1, len(q) + 1)
        names += [f"qd{i}" for i in idx] + [f"q̇d{i}" for i in idx] + [f"q̈d{i}" for i in idx]
    return names
