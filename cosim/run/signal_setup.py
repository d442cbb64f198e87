"""A run's disturbance, its FMU injection and its measurement noise, from the scenario and the seed.

The noise keys come from seed streams spawned after the three of :func:`cosim.run.build.streams`
(``SeedSequence(seed).spawn(5)[3:]``: the first three children are the same as ``spawn(3)``'s),
so every number drawn before these kinds existed is the same.
"""

from __future__ import annotations

import numpy as np

from cosim.errors import ConfigError
from cosim.loop.noise import Injection, Measurement
from plants.disturbance import DisturbanceParams, disturbance_params


def signal_keys(seed: int) -> tuple[np.uint64, np.uint64]:
    """``(disturbance key, measurement-noise key)``: one uint64 from each of the streams 4 and 5."""
    children = np.random.SeedSequence(seed).spawn(5)[3:]
    return tuple(np.random.default_rng(c).integers(0, 2**64, dtype=np.uint64) for c in children)


def disturbance_for(scenario, n: int, key) -> DisturbanceParams:
    """The :class:`DisturbanceParams` of the scenario's applied ``[disturbance]`` for n channels."""
    d = scenario.applied_disturbance(warn=True)
    return disturbance_params(d.kind, n, level=d.level if len(d.level) == n else d.level[0], t_step=d.time,
                              amp=_full(d.amplitude, n), freq=_full(d.frequency, n), phase=_full(d.phase, n),
                              std=_full(d.std, n), spacing=1.0 / (2.0 * d.bandwidth), key=int(key))


def _full(v, n: int) -> np.ndarray:
    return np.full(n, v[0]) if len(v) == 1 else np.array(v, dtype=float)


def injection_for(scenario, plant, dist: DisturbanceParams) -> Injection | None:
    """An FMU's ``u ↦ u + B⁻¹ d(t_k)`` (None for kind ``none`` or a built-in plant, which integrates d)."""
    if scenario.plant.kind not in ("fmu", "ssp") or dist.kind == 0:
        return None
    n, n_u = dist.level.shape[0], len(plant.input_names)
    if n != n_u:
        raise ConfigError(f"{scenario.source}: disturbance.kind: a disturbance on an FMU needs one input per "
                          f"state ({n}), got {n_u} inputs")
    p = scenario.plant.actuation().params
    binv = p.binv if p.binv.size else np.diag(p.scale)
    return Injection(dist, binv)


def measurement_for(scenario, key, n: int) -> Measurement | None:
    """The run's measurement noise (None when ``[run] measurement_noise`` is 0 on every state)."""
    sigma = scenario.run.noise_sigma(n)
    return Measurement(key, sigma) if any(sigma) else None
