"""The controller's names and the SSD's connections resolved against the components' FMUs, once, at load.

:func:`wire` checks every name and connection against the model
descriptions (variables exist, causality, Real types, units, the SSV
parameters), applies ``override`` (a driven input's connection is cut) and
gives a :class:`Wiring`: per component, its inputs (each fed by the
controller's ``u[k]`` or by a slot of the value store through ``factor·v +
offset``) and its reads (the controller's states first, then the extra
outputs: connection sources, drift, observe), the store slots of the
controller's states, drift and observe, and the coupling order.  The second
and later components sharing an FMU that can be instantiated only once per
process are marked ``own_process`` (:func:`once_per_process_twins`).
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass

from lbkan_fmu.errors import ConfigError
from plants.fmu.description import read_description
from plants.ssp.order import check_loops, feedthrough, gauss_seidel_order
from plants.ssp.ssd import SystemStructure

_REAL = ("Real", "Float64")


@dataclass
class Port:
    """One component's wiring: FMU input names and where each gets its value; the variables it reads."""

    name: str
    kind: str                       # "cs" | "me"
    md: object
    inputs: list                    # FMU input names, in the order the FMUPlant takes them
    feeds: list                     # per input: ("u", k) or ("v", slot, factor, offset)
    states: list                    # the controller's states here (read first: the FMUPlant's states)
    extras: list                    # further outputs read (observe of the FMUPlant)
    slots: list                     # store slot of each of states + extras
    parameters: dict
    own_process: bool = False       # a later instance of an FMU allowing one per process (instance_process)


@dataclass
class Wiring:
    ports: list[Port]
    order: list[int]                # Gauss–Seidel order (indices into ports)
    state_slots: list[int]
    drift_slots: list[int]
    observe_slots: list[int]
    n_slots: int


def locate(s: SystemStructure, name: str, role: str) -> list[tuple[str, str]]:
    """``component.variable`` (split at the first dot, through sub-systems) or a root connector -> (comp, var)s.

    A root input connector gives every component input it feeds; a root output
    connector the component output feeding it.
    """
    if "." not in name:
        con = next((c for c in s.connectors if c.name == name), None)
        if con is None:
            raise ConfigError(f"SSP {s.file}: {role}: {name!r} is neither component.variable nor a connector of "
                              f"the system (connectors: {', '.join(c.name for c in s.connectors) or 'none'})")
        if role == "inputs":
            ends = [c.target for c in s.connections if c.source == ("", name)]
            if not ends:
                raise ConfigError(f"SSP {s.file}: inputs: system connector {name!r} feeds no component input")
            return ends
        src = next((c.source for c in s.outputs if c.target == ("", name)), None)
        if src is None or src[0] == "":
            raise ConfigError(f"SSP {s.file}: {role}: system connector {name!r} is fed by no component output")
        return [src]
    names = {c.name for c in s.components}
    prefix, rest = "", name
    while "." in rest:
        head, rest = rest.split(".", 1)
        prefix = f"{prefix}.{head}" if prefix else head
        if prefix in names:
            return [(prefix, rest)]
        if not any(n.startswith(prefix + ".") for n in names):
            break
    raise ConfigError(f"SSP {s.file}: {role}: {name!r} names no component (components: {', '.join(sorted(names))})")


def _var(s, md, comp: str, var: str, role: str):
    v = next((x for x in md.modelVariables if x.name == var), None)
    if v is None:
        raise ConfigError(f"SSP {s.file}: {role}: component {comp!r} has no variable {var!r}")
    return v


def _unit(v):
    return v.unit or (v.declaredType.unit if getattr(v, "declaredType", None) is not None else None)


def once_per_process_twins(comps, mds) -> dict[str, str]:
    """``{component: the first component sharing its FMU}`` for the second and later instances of an FMU whose
    model description sets ``canBeInstantiatedOnlyOncePerProcess`` (the same file or the same content): the
    components :mod:`plants.ssp.instance_process` runs in a process of their own."""
    first: dict[str, str] = {}
    out = {}
    for c in comps:
        md = mds[c.name]
        if not any(getattr(i, "canBeInstantiatedOnlyOncePerProcess", False) for i in (md.coSimulation,
                                                                                       md.modelExchange) if i):
            continue
        key = hashlib.sha256(c.fmu.read_bytes()).hexdigest()
        if key in first:
            out[c.name] = first[key]
        else:
            first[key] = c.name
    return out


def wire(s: SystemStructure, inputs, states, drift, options) -> Wiring:
    """Resolve the plant's names and the system's connections; one-line ConfigErrors (see the module docstring)."""
    comps = list(s.components)
    mds = {c.name: read_description(c.fmu, options.limits)[0] for c in comps}
    isolated = once_per_process_twins(comps, mds)
    for c in comps:
        for p, (_, origin) in c.parameters.items():
            if not any(v.name == p for v in mds[c.name].modelVariables):
                raise ConfigError(f"SSP {s.file}: {origin}: parameter {p!r} is not a variable of component "
                                  f"{c.name!r} ({c.fmu.name})")
    start = {}
    for key, value in dict(options.start_values).items():
        (comp, var), = locate(s, key, "start_values")
        _var(s, mds[comp], comp, var, "start_values")
        start[(comp, var)] = value
    overrides = set()
    for key in options.override:
        overrides.update(locate(s, key, "override"))
    blocked = {}
    for key in options.no_feedthrough:
        (comp, var), = locate(s, key, "no_feedthrough")
        if _var(s, mds[comp], comp, var, "no_feedthrough").causality != "output":
            raise ConfigError(f"SSP {s.file}: no_feedthrough: {key!r} is not an output")
        blocked.setdefault(comp, set()).add(var)

    driven: dict[tuple[str, str], int] = {}
    for k, name in enumerate(inputs):
        for end in locate(s, name, "inputs"):
            v = _var(s, mds[end[0]], *end, "inputs")
            if v.causality != "input":
                raise ConfigError(f"SSP {s.file}: inputs: {name!r} has causality {v.causality!r}, expected input")
            fed = s.feeding(*end)
            if fed is not None and fed.source[0] != "" and end not in overrides:
                raise ConfigError(f"SSP {s.file}: inputs: {end[0]}.{end[1]} is also fed by the connection from "
                                  f"{fed.source[0]}.{fed.source[1]}; name it in [plant] override to cut that "
                                  "connection")
            driven[end] = k
    for end in overrides:
        if end not in driven:
            raise ConfigError(f"SSP {s.file}: override: {end[0]}.{end[1]} is not an input the controller drives")

    links = []      # (source var, target var, factor, offset)
    for c in s.connections:
        if c.source[0] == "" or c.target in driven:
            continue    # fed from a system input (driven, or nothing drives it), or cut by override
        a = _var(s, mds[c.source[0]], *c.source, f"connection to {c.target[0]}.{c.target[1]}")
        b = _var(s, mds[c.target[0]], *c.target, f"connection from {c.source[0]}.{c.source[1]}")
        what = f"connection {c.source[0]}.{c.source[1]} -> {c.target[0]}.{c.target[1]}"
        if b.causality != "input" or a.causality not in ("output", "local"):
            raise ConfigError(f"SSP {s.file}: {what}: expected an output to an input, got {a.causality} to "
                              f"{b.causality}")
        if a.type not in _REAL or b.type not in _REAL:
            kind = "are not supported (Real connections only)" if a.type == b.type else "joins incompatible types"
            raise ConfigError(f"SSP {s.file}: {what}: {a.type} to {b.type} {kind}")
        ua, ub = _unit(a), _unit(b)
        src_con = next((x for x in s.component(c.source[0]).connectors if x.name == c.source[1]), None)
        if ua and ub and ua != ub and not (src_con and src_con.unit):
            raise ConfigError(f"SSP {s.file}: {what}: joins unit {ua!r} to the incompatible unit {ub!r} (give both "
                              "connectors units defined in ssc:Units for a conversion)")
        links.append((c.source, c.target, c.factor, c.offset))

    through = {c.name: feedthrough(mds[c.name], {v.name for v in mds[c.name].modelVariables
                                                 if v.causality == "input"}, blocked.get(c.name, set()))
               for c in comps}
    check_loops(s.file, [(a, b) for a, b, _, _ in links], through)

    ports, index = [], {}
    for c in comps:
        md = mds[c.name]
        kind = {"CoSimulation": "cs", "ModelExchange": "me"}.get(c.implementation)
        if kind is None:
            kind = "cs" if md.coSimulation is not None else "me"
        params = {p: v for p, (v, _) in c.parameters.items()}
        params.update({var: val for (comp, var), val in start.items() if comp == c.name})
        if c.name in isolated and kind != "cs":
            raise ConfigError(f"SSP {s.file}: component {c.name!r} shares {c.fmu.name} with {isolated[c.name]!r} "
                              "and the FMU can be instantiated only once per process; a component in a process "
                              "of its own runs co-simulation only, not model exchange")
        index[c.name] = len(ports)
        ports.append(Port(c.name, kind, md, [], [], [], [], [], params, c.name in isolated))
    slot_of: dict[tuple[str, str], int] = {}

    def read(end, as_state=False) -> int:
        if end in slot_of and not as_state:
            return slot_of[end]
        p = ports[index[end[0]]]
        v = _var(s, p.md, *end, "states")
        if v.type not in _REAL:
            raise ConfigError(f"SSP {s.file}: {end[0]}.{end[1]} is {v.type}; only Real variables are read")
        if as_state:
            if end in slot_of:
                raise ConfigError(f"SSP {s.file}: states names {end[0]}.{end[1]} twice")
            p.states.append(end[1])
        else:
            p.extras.append(end[1])
        slot_of[end] = len(slot_of)
        return slot_of[end]

    state_slots = [read(locate(s, n, "states")[0], as_state=True) for n in states]
    drift_slots = [read(locate(s, n, "drift")[0]) for n in drift]
    observe_slots = [read(locate(s, n, "observe")[0]) for n in options.observe]
    for src, dst, f, o in links:
        slot = read(src)
        p = ports[index[dst[0]]]
        p.inputs.append(dst[1])
        p.feeds.append(("v", slot, float(f), float(o)))
    for (comp, var), k in driven.items():
        p = ports[index[comp]]
        p.inputs.append(var)
        p.feeds.append(("u", k))
    for p in ports:     # states come first in the FMUPlant's outputs, then the extras (its observe)
        p.slots = [slot_of[(p.name, v)] for v in p.states] + [slot_of[(p.name, v)] for v in p.extras]
    names = [c.name for c in comps]
    order = [index[n] for n in gauss_seidel_order(names, [(a, b) for a, b, _, _ in links], through)]
    return Wiring(ports, order, state_slots, drift_slots, observe_slots, len(slot_of))
