"""Start values of an FMU instance, FMI 3.0 structural parameters in Configuration Mode.

A structural parameter (causality ``structuralParameter``, e.g. the
Reference FMU StateSpace's ``m``, ``n``, ``r``) sizes arrays; FMI 3.0 lets it
be set only in Configuration Mode (``fmi3EnterConfigurationMode`` from the
Instantiated state, then ``fmi3ExitConfigurationMode``), before the other
start values.  The sizes the plant's buffers have were resolved from the
same values when the scenario was checked
(:func:`plants.fmu.variables.structural_values`); after configuration they
are read back from the FMU, and an FMU that did not take them is refused
(its arrays would not have the sizes the buffers were made for).
"""

from __future__ import annotations

from lbkan_fmu.errors import ConfigError

def set_start_values(plant, b, groups, t0: float) -> None:
    """Apply the ``start_groups`` of a :class:`plants.fmu.description.PlantSpec` to the instance ``b``
    (Instantiated state): the structural ones inside Configuration Mode, then the rest.

    Status problems go through the plant's set-up policy (one-line errors).
    """
    check = plant.check_setup
    structural = [g for g in groups if g[4]]
    if structural:
        enter, leave = "fmi3EnterConfigurationMode", "fmi3ExitConfigurationMode"
        check(getattr(b.dll, enter)(b.c), enter, t0)
        for type_name, vrs, values, _, _ in structural:
            for vr, value in zip(vrs, values):      # one call each (scalars), as fmpy sets them
                check(*b.set_values(type_name, (vr,), (value,)), t0)
        check(getattr(b.dll, leave)(b.c), leave, t0)
        for group in structural:
            _check_taken(plant, b, group, t0)
    for type_name, vrs, values, _, is_structural in groups:
        if not is_structural:
            check(*b.set_values(type_name, vrs, values), t0)


def _check_taken(plant, b, group, t0: float) -> None:
    """The structural values read back equal the ones set (the arrays have the sizes resolved)."""
    from plants.fmu.variables import Selection

    type_name, vrs, values, n, _ = group
    sel = Selection(type_name, tuple(vrs), (1,) * len(vrs), tuple(range(n)), tuple(map(str, vrs)),
                    tuple(range(n)))
    call, buf, fname = b.typed_io("get", sel)
    plant.check_setup(call(), fname, t0)
    got = [int(v) for v in buf]
    if got != [int(v) for v in values]:
        raise ConfigError(f"FMU {plant.path}: the structural parameters (value references {list(vrs)}) read "
                          f"{got} after Configuration Mode, not the {[int(v) for v in values]} set")
