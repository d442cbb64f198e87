"""``lbkan-fmu fmu export``: the controller a seeded run would use, as an FMU.

``θ̂(0)`` is exactly the one ``lbkan-fmu run --seed N`` starts from: the
controller's own stream of the seed (:func:`cosim.run.build.streams`), or
the scenario's / the given init file.  Gains, network and the design step
come from the scenario, and so do the defaults of the input map, the
actuator limits, ``adapt_saturated`` and the state map (``[plant]`` keys);
the generator and the build are :mod:`fmus.export`.

Every check comes before the compiler runs (the output path first, then the
controller, then its size); SIGTERM during an export is a ``KeyboardInterrupt``
as SIGINT is, so the compiler's process group is killed and the ``export-*``
temporaries removed either way (the CLI then exits 130 with one line).
"""

from __future__ import annotations

from pathlib import Path

from cosim.config import scenario as sc
from cosim.loop.stop import sigterm_as_interrupt
from cosim.run.build import build_controller, load_init_for, streams
from lbkan_fmu import registry
from lbkan_fmu.errors import ConfigError


def export_controller(scenario: sc.Scenario, out: Path, kind: str | None = None, seed: int | None = None,
                      init: str | None = None, fmi_version: str = "2.0", cc: str | None = None):
    """Build the controller FMU ``out``; returns ``(path, spec)``.

    Parameters
    ----------
    scenario : Scenario
    out : Path
        The ``.fmu`` file to write.
    kind : str, optional
        An exportable kind of :mod:`lbkan_fmu.registry` (default ``[controller] kind``).
    seed : int, optional
        The run seed whose ``θ̂(0)`` draw is exported (default ``[run] seed``).
    init : path, optional
        An ``init-search`` file for this network (checked against it).
    fmi_version : {"2.0", "3.0"}
    cc : str, optional
        The C compiler (default ``$CC``, else cc/gcc/clang).
    """
    from fmus.export import ExportSpec, export_fmu
    from fmus.export.package_fmu import check_output

    out = check_output(Path(out))
    kind = kind or scenario.controller.kind
    if kind not in registry.exportable():
        raise ConfigError(f"cannot export controller {kind!r}: the C generator covers the Lyapunov-based "
                          f"controllers {', '.join(registry.exportable())}")
    if scenario.plant.order == 2:
        raise ConfigError(f"{scenario.source}: plant.order: cannot export the second-order law (order = 2): "
                          f"the C generator covers the first-order law only")
    if not scenario.controller.adapt:
        raise ConfigError(f"{scenario.source}: controller.adapt: the exported controller always adapts; "
                          f"export with adapt = true and set its tunable parameter gamma to 0 to hold θ̂")
    theta0 = None if init is None else load_init_for(init, scenario, kind)
    _, _, ctrl_rng = streams(scenario.run.seed if seed is None else seed)
    ctrl = build_controller(scenario, ctrl_rng, kind, theta0=theta0)
    state_scale, state_offset = scenario.plant.state_map()
    spec = ExportSpec.from_controller(ctrl, fmi_version, actuation=scenario.plant.actuation(),
                                      state_scale=state_scale, state_offset=state_offset)
    with sigterm_as_interrupt("signal SIGTERM"):
        return export_fmu(spec, out, cc), spec

