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

import difflib
import numbers
import zipfile
from dataclasses import dataclass
from pathlib import Path

import fmpy

from lbkan_fmu.errors import ConfigError
from plants.fmu.archive import ArchiveLimits, check_archive

_KINDS = ("auto", "cs", "me")
_INTEGRATORS = ("euler", "rk4")
_FLAGS = {"2.0": ("needsExecutionTool", "canHandleVariableCommunicationStepSize", "canGetAndSetFMUstate",
                  "canSerializeFMUstate", "providesDirectionalDerivative", "canBeInstantiatedOnlyOncePerProcess"),
          "3.0": ("needsExecutionTool", "canHandleVariableCommunicationStepSize", "canGetAndSetFMUState",
                  "canSerializeFMUState", "providesDirectionalDerivatives", "providesAdjointDerivatives",
                  "canBeInstantiatedOnlyOncePerProcess")}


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
    """A plant request resolved against one FMU: names, value references, types."""

    fmi_version: str
    kind: str
    model_identifier: str
    inputs: tuple[str, ...]
    states: tuple[str, ...]
    drift: tuple[str, ...]
    vr_inputs: tuple[int, ...]
    vr_states: tuple[int, ...]
    vr_drift: tuple[int, ...]
    real_type: str
    start_groups: tuple[tuple[str, tuple[int, ...], tuple], ...]   # (type, vrs, values) per type
    x0_problem: str | None
    can_get_set_state: bool
    n_continuous: int
    n_event_indicators: int
    state_index: tuple[int, ...]    # model exchange: position of each named state in the state vector


def _settable(v) -> bool:
    if v.variability == "constant" or v.causality in ("independent", "calculatedParameter"):
        return False
    return v.causality in ("parameter", "structuralParameter", "input") or v.initial in ("exact", "approx")


def _lookup(path, by_name, name, role, candidates):
    v = by_name.get(name) if isinstance(name, str) else None
    if v is not None:
        return v
    lower: dict[str, str] = {}
    for n in by_name:   # case-insensitive: "U4" should suggest "u4"
        lower.setdefault(n.lower(), n)
    close = [lower[c] for c in difflib.get_close_matches(str(name).lower(), list(lower), n=3, cutoff=0.6)]
    shown = ", ".join(candidates[:12]) + (", ..." if len(candidates) > 12 else "")
    hint = (f"did you mean {', '.join(repr(c) for c in close)}?" if close else
            f"the candidates are: {shown or 'none'}")
    raise ConfigError(f"FMU {path} has no variable {name!r} (given as {role}); {hint}")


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


def validate(path, md, names, inputs, states, drift, kind, start_values, integrator, n_substeps) -> PlantSpec:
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

    by_name = {v.name: v for v in md.modelVariables}
    raw = {"inputs": inputs, "states": states, "drift": drift or ()}
    for role, given in raw.items():
        if isinstance(given, str):
            raise ConfigError(f"FMU plant {path}: {role} must be a sequence of names, got the string {given!r}")
    groups = {role: tuple(given) for role, given in raw.items()}
    for role, given in groups.items():
        dup = next((n for i, n in enumerate(given) if n in given[:i]), None)
        if dup is not None:
            raise ConfigError(f"FMU plant {path}: {role} names {dup!r} twice")
    cands = {"inputs": [v.name for v in md.modelVariables if v.causality == "input"],
             "states": [v.name for v in md.modelVariables if v.type in real and v.causality != "input"]}
    cands["drift"] = cands["states"]
    one = {"inputs": "input", "states": "state", "drift": "drift"}
    resolved = {role: [_lookup(path, by_name, n, f"{'an' if role == 'inputs' else 'a'} {one[role]}", cands[role])
                       for n in given] for role, given in groups.items()}
    for role, vs in resolved.items():
        for v in vs:
            if v.type not in real or v.dimensions or v.shape:
                raise ConfigError(f"FMU {path}: {one[role]} variable {v.name!r} is {v.type}"
                                  f"{' (array)' if v.dimensions else ''}, expected a scalar {real[0]}")
            if role == "inputs" and v.causality != "input":
                raise ConfigError(f"FMU {path}: input {v.name!r} has causality {v.causality!r}; inputs must "
                                  "have causality 'input'")
    n_in, n_st = len(groups["inputs"]), len(groups["states"])
    if n_st == 0 or n_in != n_st:
        raise ConfigError(f"FMU plant {path}: {n_in} inputs and {n_st} states; the controller is fully actuated "
                          "(u, x in R^n), so they must be equal and non-zero")
    if groups["drift"] and len(groups["drift"]) != n_st:
        raise ConfigError(f"FMU plant {path}: {len(groups['drift'])} drift variables for {n_st} states")

    continuous = [d.variable.derivative for d in md.derivatives]
    state_index = ()
    if kind == "me":
        cont_names = [c.name if c is not None else "?" for c in continuous]
        for v in resolved["states"]:
            if v.name not in cont_names:
                raise ConfigError(f"FMU {path}: state {v.name!r} is not a continuous state of the model exchange "
                                  f"interface (its continuous states are: {', '.join(cont_names) or 'none'})")
        state_index = tuple(cont_names.index(v.name) for v in resolved["states"])
    bad_x0 = next((v for v in resolved["states"] if not _settable(v)), None)
    x0_problem = None if bad_x0 is None else (
        f"state {bad_x0.name!r} cannot receive x0: its start value is not settable (causality "
        f"{bad_x0.causality!r}, initial {bad_x0.initial!r})")

    starts: dict[str, tuple[list, list]] = {}
    for name, value in dict(start_values).items():
        v = _lookup(path, by_name, name, "a start value", [x.name for x in md.modelVariables if _settable(x)])
        if not _settable(v):
            raise ConfigError(f"FMU {path}: {name!r} cannot be given a start value (causality {v.causality!r}, "
                              f"variability {v.variability!r}, initial {v.initial!r})")
        checked = _check_value(path, v, value, real)
        if v.type not in setters:
            raise ConfigError(f"FMU {path}: start value for {name!r}: {v.type} variables are not supported")
        vrs, vals = starts.setdefault(v.type, ([], []))
        vrs.append(v.valueReference)
        vals.append(checked)

    want = f"binaries/{platform_dir(md)}/{mid}{fmpy.sharedLibraryExtension}"
    if want not in names:
        have = binary_platforms(names)
        sources = " (it ships C sources: compile them for this platform)" if any(
            n.startswith("sources/") and n.endswith(".c") for n in names) else ""
        raise ConfigError(f"FMU {path} has no binary for this platform (looked for {want}); it has binaries "
                          f"for: {', '.join(have) or 'none'}{sources}")
    nz = max(md.numberOfEventIndicators or 0, len(md.eventIndicators))
    return PlantSpec(
        fmi_version=version, kind=kind, model_identifier=mid, inputs=groups["inputs"], states=groups["states"],
        drift=groups["drift"], vr_inputs=tuple(v.valueReference for v in resolved["inputs"]),
        vr_states=tuple(v.valueReference for v in resolved["states"]),
        vr_drift=tuple(v.valueReference for v in resolved["drift"]), real_type=real[0],
        start_groups=tuple((t, tuple(vrs), tuple(vals)) for t, (vrs, vals) in starts.items()),
        x0_problem=x0_problem, can_get_set_state=bool(iface.canGetAndSetFMUstate),
        n_continuous=len(continuous), n_event_indicators=nz, state_index=state_index)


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
                flags[k] = v in ("true", "1") if v in ("true", "false", "1", "0") else v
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
        ``description``).
    """
    path = Path(path)
    md, names = read_description(path)
    version = _version(md)
    ifaces = {"CoSimulation": md.coSimulation, "ModelExchange": md.modelExchange}
    mids = {k: v.modelIdentifier for k, v in ifaces.items() if v is not None}
    ext = fmpy.sharedLibraryExtension
    here = platform_dir(md)
    de = md.defaultExperiment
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
                       "start": v.start, "unit": v.unit or (v.declaredType.unit if v.declaredType else None),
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
    rows = [["name", "vr", "type", "causality", "variability", "start", "unit"]]
    rows += [[v["name"], str(v["value_reference"]), str(v["type"]), str(v["causality"]), str(v["variability"]),
              "" if v["start"] is None else str(v["start"]), v["unit"] or ""] for v in info["variables"]]
    lines += ["", *_table(rows)]
    return "\n".join(lines)
