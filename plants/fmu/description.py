"""What an FMU offers, read without extracting it, and the checks of a plant request against it.

* :func:`read_description` — the file exists, is a safe zip, and has a
  readable ``modelDescription.xml`` (else a one-line :class:`ConfigError`);
* :func:`validate` — the requested interface, variables, start values and
  the binary for this platform, resolved once into a :class:`PlantSpec`
  (value references, types) for :class:`plants.fmu.plant.FMUPlant`;
* :func:`fmu_info` / :func:`format_fmu_info` — the summary behind
  ``lbkan-fmu fmu info FILE.fmu``.
"""

from __future__ import annotations

import math
import numbers
import zipfile
from dataclasses import dataclass
from pathlib import Path

import fmpy

from lbkan_fmu.errors import ConfigError
from plants.fmu.archive import ArchiveLimits, check_archive
from plants.fmu.variables import (FLOAT_TYPES, INT_TYPES, TEXT_TYPES, Resolver, Selection, check_vr, select,
                                  structural_values)
from plants.fmu.variables import lookup as _lookup

_KINDS = ("auto", "cs", "me")
_INTEGRATORS = ("euler", "rk4")
_FLAGS = {"2.0": ("needsExecutionTool", "canHandleVariableCommunicationStepSize", "canGetAndSetFMUstate",
                  "canSerializeFMUstate", "providesDirectionalDerivative", "canBeInstantiatedOnlyOncePerProcess"),
          "3.0": ("needsExecutionTool", "canHandleVariableCommunicationStepSize", "canGetAndSetFMUState",
                  "canSerializeFMUState", "providesDirectionalDerivatives", "providesAdjointDerivatives",
                  "canBeInstantiatedOnlyOncePerProcess")}

#: Interface attributes that are numbers, not flags (FMI 2.0 / 3.0).
_NUMERIC_ATTRS = frozenset({"fixedInternalStepSize", "maxOutputDerivativeOrder",
                            "recommendedIntermediateInputSmoothness"})


def _one_line(exc: BaseException) -> str:
    text = str(exc).strip()
    return text.splitlines()[0].strip() if text else type(exc).__name__


def read_description(path: Path, limits: ArchiveLimits = ArchiveLimits()):
    """Check the archive and read its model description; returns ``(md, member_names)``."""
    path = Path(path)
    names = [i.filename for i in check_archive(path, limits)]
    try:
        md = fmpy.read_model_description(str(path))
    except KeyError:
        raise ConfigError(f"FMU {path} has no modelDescription.xml") from None
    except Exception as exc:   # lxml syntax errors, schema ValidationError, fmpy's own checks
        problems = getattr(exc, "problems", None)
        detail = _one_line(Exception(problems[0])) if problems else _one_line(exc)
        raise ConfigError(f"FMU {path}: malformed modelDescription.xml ({detail})") from None
    if md.fmiVersion not in ("2.0",) and not str(md.fmiVersion).startswith("3."):
        raise ConfigError(f"FMU {path} is FMI {md.fmiVersion}; only FMI 2.0 and 3.0 are supported")
    return md, names


def _version(md) -> str:
    return "2.0" if md.fmiVersion == "2.0" else "3.0"


def platform_dir(md) -> str:
    """The ``binaries/<platform>`` folder name the running fmpy loads for this FMI version."""
    return fmpy.platform if _version(md) == "2.0" else fmpy.platform_tuple


def binary_platforms(names) -> list[str]:
    """Platform folders under ``binaries/`` that hold at least one file."""
    return sorted({n.split("/")[1] for n in names if n.startswith("binaries/") and n.count("/") >= 2
                   and not n.endswith("/") and n.split("/")[1]})


@dataclass(frozen=True)
class PlantSpec:
    """A plant request resolved against one FMU: element labels and typed selections.

    ``inputs`` / ``states`` / ``drift`` / ``observe`` are element labels
    (``y[2]`` for an array element); the ``sel_*`` fields are the
    :class:`plants.fmu.variables.Selection` of each role, grouped by FMI type
    (inputs and observe may mix types; states, drift and x0 are real).
    """

    fmi_version: str
    kind: str
    model_identifier: str
    inputs: tuple[str, ...]
    states: tuple[str, ...]
    drift: tuple[str, ...]
    observe: tuple[str, ...]
    sel_inputs: tuple[Selection, ...]
    sel_states: Selection | None
    sel_drift: Selection | None
    sel_observe: tuple[Selection, ...]
    sel_x0: Selection | None        # where x(0) goes: the states' start values or x0_parameters
    x0_base: tuple[float, ...]      # sel_x0's values before x(0) is placed (start values)
    real_type: str
    start_groups: tuple[tuple[str, tuple[int, ...], tuple, int, bool], ...]  # (type, vrs, values, n, structural)
    x0_problem: str | None
    x0_default: str                 # "fmu" when the measured outputs are calculated, else "draw"
    can_get_set_state: bool
    n_continuous: int
    n_event_indicators: int
    state_index: tuple[int, ...] | None   # ME: each state's place in the state vector (None: read by get)


def _settable(v) -> bool:
    if v.variability == "constant" or v.causality in ("independent", "calculatedParameter"):
        return False
    return v.causality in ("parameter", "structuralParameter", "input") or v.initial in ("exact", "approx")


def _check_value(path, v, value, real_types) -> object:
    t = v.type
    ok_real = isinstance(value, numbers.Real) and not isinstance(value, bool)
    if t in real_types or t == "Float32":
        if ok_real:
            return float(value)
        expected = "real number"
    elif t == "Boolean":
        if isinstance(value, bool) or (isinstance(value, numbers.Integral) and value in (0, 1)):
            return bool(value)
        expected = "bool"
    elif t in ("String", "Binary", "Clock"):
        raise ConfigError(f"FMU {path}: start value for {v.name!r}: {t} variables are not supported")
    else:   # Integer, Enumeration, Int8 ... UInt64
        if isinstance(value, numbers.Integral) and not isinstance(value, bool):
            return int(value)
        expected = "int"
    raise ConfigError(f"FMU {path}: start value for {v.name!r} must be of type {expected} ({t} variable), "
                      f"got {value!r}")


def _names(path, role, given) -> tuple:
    if isinstance(given, str):
        raise ConfigError(f"FMU plant {path}: {role} must be a sequence of names, got the string {given!r}")
    given = tuple(given)
    dup = next((n for i, n in enumerate(given) if n in given[:i]), None)
    if dup is not None:
        raise ConfigError(f"FMU plant {path}: {role} names {dup!r} twice")
    return given


def validate(path, md, names, inputs, states, drift, kind, start_values, integrator, n_substeps,
             observe=(), x0_parameters=()) -> PlantSpec:
    """Check a plant request against the FMU; every problem is a one-line :class:`ConfigError`."""
    from plants.fmu.binding import binding_class   # fmpy's ctypes layer, only when a plant is built

    version = _version(md)
    real = binding_class(version).REAL_TYPES
    setters = binding_class(version).SETTERS
    if kind not in _KINDS:
        raise ConfigError(f"FMU plant {path}: kind must be one of {', '.join(map(repr, _KINDS))}, got {kind!r}")
    offers = [k for k, iface in (("cs", md.coSimulation), ("me", md.modelExchange)) if iface is not None]
    full = {"cs": "co-simulation", "me": "model exchange"}
    if not offers:
        raise ConfigError(f"FMU {path} offers neither co-simulation nor model exchange")
    if kind == "auto":
        kind = offers[0]
    elif kind not in offers:
        raise ConfigError(f"FMU {path} offers only {full[offers[0]]} (kind={offers[0]!r}); "
                          f"{full[kind]} (kind={kind!r}) was asked for")
    if integrator not in _INTEGRATORS:
        raise ConfigError(f"FMU plant {path}: integrator must be 'euler' or 'rk4', got {integrator!r}")
    if not isinstance(n_substeps, numbers.Integral) or isinstance(n_substeps, bool) or n_substeps < 1:
        raise ConfigError(f"FMU plant {path}: n_substeps must be an int >= 1, got {n_substeps!r}")
    iface = md.coSimulation if kind == "cs" else md.modelExchange
    mid = iface.modelIdentifier
    for v in md.modelVariables:
        check_vr(path, v)

    start_values = dict(start_values)
    res = Resolver(path, md, structural_values(md, start_values), _lookup)
    mv = md.modelVariables
    numeric = (*FLOAT_TYPES, *INT_TYPES, "Boolean")
    cands = {"inputs": [v.name for v in mv if v.causality == "input"],
             "states": [v.name for v in mv if v.type in real and v.causality != "input"],
             "observe": [v.name for v in mv if v.causality not in ("independent", "input")],
             "x0_parameters": [v.name for v in mv if v.type in real and _settable(v)]}
    cands["drift"] = cands["states"]
    one = {"inputs": "an input", "states": "a state", "drift": "a drift", "observe": "an observed output",
           "x0_parameters": "an x0 parameter"}
    given = {"inputs": inputs, "states": states, "drift": drift or (), "observe": observe or (),
             "x0_parameters": x0_parameters or ()}
    elements = {}
    for role, group in given.items():
        els = [e for n in _names(path, role, group)
               for e in res.elements(n, f"{one[role]} ({role})", role, cands[role])]
        labels = [e.label for e in els]
        dup = next((n for i, n in enumerate(labels) if n in labels[:i]), None)
        if dup is not None:
            raise ConfigError(f"FMU plant {path}: {role} names element {dup!r} twice")
        for e in els:
            v = e.var
            if role == "inputs":
                if v.causality != "input":
                    raise ConfigError(f"FMU {path}: input {v.name!r} has causality {v.causality!r}; inputs must "
                                      "have causality 'input'")
                if v.type not in numeric:
                    raise ConfigError(f"FMU {path}: input {v.name!r} is {v.type}; inputs must be numeric or "
                                      "Boolean")
            elif role == "observe":
                if v.causality == "input":      # what it gets is set by the master: recorded as u when driven
                    raise ConfigError(f"FMU {path}: observe: {v.name!r} is an input (causality 'input'); observe "
                                      "records outputs, locals and parameters (a driven input is recorded as u)")
                if v.type not in (*numeric, *TEXT_TYPES):
                    raise ConfigError(f"FMU {path}: observe: {v.name!r} is {v.type}, which cannot be recorded")
            elif v.type not in real:
                raise ConfigError(f"FMU {path}: {role}: {v.name!r} is {v.type}, expected {real[0]}")
            if role == "states" and v.causality not in ("output", "local"):
                # x(0) is written into the states and y read from them: a parameter or an
                # input would take x(0) as a setting and never move.
                raise ConfigError(f"FMU {path}: states: {v.name!r} has causality {v.causality!r}; states must "
                                  "be outputs or locals (x(0) of another variable: [plant] x0_parameters)")
        elements[role] = els
    n_st = len(elements["states"])
    if elements["drift"] and len(elements["drift"]) != n_st:
        raise ConfigError(f"FMU plant {path}: {len(elements['drift'])} drift values for {n_st} states")

    # Model exchange: the state vector is every continuous state's elements, in <Derivatives> order.
    offsets, nx = {}, 0
    for d in md.derivatives:
        state = d.variable.derivative
        if state is not None:
            offsets[state.name] = nx
            nx += max(1, math.prod(res.shape(state)))
    state_index = None
    if kind == "me" and all(e.var.name in offsets for e in elements["states"]):
        state_index = tuple(offsets[e.var.name] + e.index for e in elements["states"])

    targets = elements["x0_parameters"] or elements["states"]
    if elements["x0_parameters"] and len(targets) != n_st:
        raise ConfigError(f"FMU plant {path}: x0_parameters: {len(targets)} values "
                          f"({', '.join(e.label for e in targets)}), expected one per state ({n_st})")
    bad_x0 = next((e.var for e in targets if not _settable(e.var)), None)
    x0_problem = None if bad_x0 is None else (
        f"{'x0_parameters: ' if elements['x0_parameters'] else 'state '}{bad_x0.name!r} cannot receive x0: its "
        f"start value is not settable (causality {bad_x0.causality!r}, initial {bad_x0.initial!r})"
        + ("" if elements["x0_parameters"] else "; name the parameters that set the initial state in "
           "x0_parameters, or keep the FMU's own (x0 = \"fmu\")"))
    calculated = any(e.var.initial == "calculated" or not _settable(e.var) for e in elements["states"])

    starts: dict[tuple[str, bool], tuple[list, list, list]] = {}     # by (type, structural)
    for name, value in start_values.items():
        v = _lookup(path, res.by_name, name, "a start value", [x.name for x in mv if _settable(x)])
        if not _settable(v):
            raise ConfigError(f"FMU {path}: {name!r} cannot be given a start value (causality {v.causality!r}, "
                              f"variability {v.variability!r}, initial {v.initial!r})")
        checked = [_check_value(path, v, x, real) for x in res.flat_start(v, value)]
        if v.type not in setters:
            raise ConfigError(f"FMU {path}: start value for {name!r}: {v.type} variables are not supported")
        vrs, vals, sizes = starts.setdefault((v.type, v.causality == "structuralParameter"), ([], [], []))
        vrs.append(v.valueReference)
        vals.extend(checked)
        sizes.append(len(checked))

    want = f"binaries/{platform_dir(md)}/{mid}{fmpy.sharedLibraryExtension}"
    if want not in names:
        have = binary_platforms(names)
        sources = " (it ships C sources: compile them for this platform)" if any(
            n.startswith("sources/") and n.endswith(".c") for n in names) else ""
        raise ConfigError(f"FMU {path} has no binary for this platform (looked for {want}); it has binaries "
                          f"for: {', '.join(have) or 'none'}{sources}")
    nz = max(md.numberOfEventIndicators or 0, len(md.eventIndicators))
    sel = {role: select(els, res.shape) for role, els in elements.items()}
    sel_x0 = select(targets, res.shape)[0] if targets else None
    x0_base = []
    for vr in sel_x0.vrs if sel_x0 else ():
        v = next(x for x in mv if x.valueReference == vr and x.type == sel_x0.type)
        given = start_values.get(v.name)
        flat = res.flat_start(v, given) if given is not None else str(v.start or "").split()
        size = max(1, math.prod(res.shape(v)))
        x0_base += [float(x) for x in flat] if len(flat) == size else [0.0] * size
    first = lambda role: sel[role][0] if sel[role] else None
    return PlantSpec(
        fmi_version=version, kind=kind, model_identifier=mid,
        **{role: tuple(e.label for e in elements[role]) for role in ("inputs", "states", "drift", "observe")},
        sel_inputs=tuple(sel["inputs"]), sel_states=first("states"), sel_drift=first("drift"),
        sel_observe=tuple(sel["observe"]), sel_x0=sel_x0, x0_base=tuple(x0_base),
        real_type=real[0],
        start_groups=tuple((t, tuple(vrs), tuple(vals), sum(sizes), st) for (t, st), (vrs, vals, sizes) in starts.items()),
        x0_problem=x0_problem, x0_default="fmu" if calculated and not elements["x0_parameters"] else "draw",
        can_get_set_state=bool(iface.canGetAndSetFMUstate), n_continuous=nx, n_event_indicators=nz,
        state_index=state_index)


# ---------------------------------------------------------------- fmu info


def _flags(path: Path, version: str) -> dict[str, dict[str, object]]:
    """Capability attributes of each interface element, as declared (defaults filled in)."""
    from lxml import etree   # fmpy's XML parser; the file already parsed once in read_description

    with zipfile.ZipFile(path) as zf, zf.open("modelDescription.xml") as fh:
        root = etree.parse(fh, etree.XMLParser(resolve_entities=False, no_network=True)).getroot()
    out = {}
    for tag in ("CoSimulation", "ModelExchange"):
        el = root.find(tag)
        if el is None:
            continue
        flags: dict[str, object] = {f: False for f in _FLAGS[version]}
        for k, v in el.attrib.items():
            if k != "modelIdentifier":
                # a number ("1" of fixedInternalStepSize) stays a number: only flags are booleans
                is_flag = k not in _NUMERIC_ATTRS and v in ("true", "false", "1", "0")
                flags[k] = v in ("true", "1") if is_flag else v
        out[tag] = flags
    return out


def fmu_info(path) -> dict:
    """Summarise an FMU without extracting it.

    Returns
    -------
    dict
        ``file``, ``fmi_version``, ``model_name``, ``description``,
        ``generation_tool``, ``guid``, ``co_simulation`` / ``model_exchange``
        (bool), ``model_identifiers`` ({interface: identifier}),
        ``capabilities`` ({interface: {flag: value}}), ``platforms`` (folders
        under ``binaries/``), ``this_platform`` (the folder fmpy would load) and
        ``binary_for_this_platform``, ``has_sources``, ``continuous_states``,
        ``n_event_indicators``, ``default_experiment`` and ``variables`` (a
        list of dicts with ``name``, ``value_reference``, ``type``,
        ``causality``, ``variability``, ``initial``, ``start``, ``unit``,
        ``description``, ``dimensions``: ``""`` for a scalar, else e.g. ``"n=3xm=3"``).
    """
    path = Path(path)
    md, names = read_description(path)
    version = _version(md)
    ifaces = {"CoSimulation": md.coSimulation, "ModelExchange": md.modelExchange}
    mids = {k: v.modelIdentifier for k, v in ifaces.items() if v is not None}
    ext = fmpy.sharedLibraryExtension
    here = platform_dir(md)
    de = md.defaultExperiment
    structural = structural_values(md, {})

    def dims(v) -> str:
        """``3x3``, naming a structural parameter that sets a size (``n=3``)."""
        names = {x.valueReference: x.name for x in md.modelVariables if x.causality == "structuralParameter"}
        parts = [str(d.start) if d.start is not None else f"{names.get(d.valueReference, d.valueReference)}="
                 f"{structural.get(d.valueReference, '?')}" for d in v.dimensions or ()]
        return "x".join(parts)
    return {
        "file": str(path), "fmi_version": md.fmiVersion, "model_name": md.modelName,
        "description": md.description, "generation_tool": md.generationTool, "guid": md.guid,
        "co_simulation": md.coSimulation is not None, "model_exchange": md.modelExchange is not None,
        "model_identifiers": mids, "capabilities": _flags(path, version),
        "platforms": binary_platforms(names), "this_platform": here,
        "binary_for_this_platform": any(f"binaries/{here}/{m}{ext}" in names for m in mids.values()),
        "has_sources": any(n.startswith("sources/") and n.endswith(".c") for n in names),
        "continuous_states": [d.variable.derivative.name for d in md.derivatives if d.variable.derivative],
        "n_event_indicators": max(md.numberOfEventIndicators or 0, len(md.eventIndicators)),
        "default_experiment": None if de is None else {
            "start_time": de.startTime, "stop_time": de.stopTime, "tolerance": de.tolerance,
            "step_size": de.stepSize},
        "variables": [{"name": v.name, "value_reference": v.valueReference, "type": v.type,
                       "causality": v.causality, "variability": v.variability, "initial": v.initial,
                       "dimensions": dims(v), "start": v.start, "unit": v.unit or (v.declaredType.unit if v.declaredType else None),
                       "description": v.description} for v in md.modelVariables],
    }


def _table(rows: list[list[str]]) -> list[str]:
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
    lines = ["  ".join(c.ljust(w) for c, w in zip(r, widths)).rstrip() for r in rows]
    lines.insert(1, "  ".join("-" * w for w in widths))
    return lines


def format_fmu_info(info: dict) -> str:
    """A terminal rendering of :func:`fmu_info`'s dict: header, capabilities, variables table."""
    kinds = [k for k, on in (("co-simulation", info["co_simulation"]), ("model exchange", info["model_exchange"]))
             if on]
    here = "yes" if info["binary_for_this_platform"] else "NO"
    lines = [f"{info['file']}",
             f"  FMI {info['fmi_version']}  model {info['model_name']!s}  ({', '.join(kinds)})",
             f"  model identifiers: {', '.join(f'{k}={v}' for k, v in info['model_identifiers'].items())}",
             f"  platforms: {', '.join(info['platforms']) or 'none'}"
             f"{' + C sources' if info['has_sources'] else ''}; binary for {info['this_platform']}: {here}",
             f"  continuous states: {', '.join(info['continuous_states']) or 'none'}; "
             f"event indicators: {info['n_event_indicators']}"]
    if info.get("generation_tool"):
        lines.append(f"  generated by: {info['generation_tool']}")
    caps = info["capabilities"]
    if caps:
        flags = sorted({f for c in caps.values() for f in c})
        rows = [["capability", *caps]] + [[f, *(str(c.get(f, "-")) for c in caps.values())] for f in flags]
        lines += ["", *_table(rows)]
    rows = [["name", "vr", "type", "dims", "causality", "variability", "start", "unit"]]
    rows += [[v["name"], str(v["value_reference"]), str(v["type"]), v["dimensions"], str(v["causality"]),
              str(v["variability"]), "" if v["start"] is None else str(v["start"]), v["unit"] or ""]
             for v in info["variables"]]
    lines += ["", *_table(rows)]
    return "\n".join(lines)
