"""Read an SSP system structure (SSP 1.0 / 2.0): an ``.ssp`` zip or an ``.ssd`` in a folder.

:func:`read_ssp` gives a frozen :class:`SystemStructure`: the components (FMUs)
with their dotted paths (nested systems flattened: ``sub.motor``), the root
system's connectors, and the connections resolved end to end (through the
connectors of sub-systems) into one :class:`Connection` per driven input, its
linear map ``y = factor·x + offset`` composed from the connections' linear
transformations and the unit conversions between the two ends.  Parameter
values come from ``ssd:ParameterBindings`` (an ``.ssv`` file or inline
values) of a component or of a system above it.

Bad input is a one-line :class:`ConfigError` naming the file and the element:
a ZIP-slip member of the ``.ssp`` (:func:`plants.fmu.archive.check_archive`'s
rules), an element name containing a dot, a connection to an unknown element
or connector, types or units that do not match, and what is not supported
(mapping transformations, ``ssm`` parameter mappings, non-FMU components, an
input fed twice).  What the FMUs say about their variables is checked later,
by :mod:`plants.ssp.system` (the description is read there once).
"""

from __future__ import annotations

import shutil
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

from lbkan_fmu.errors import ConfigError
from plants.fmu.archive import ArchiveLimits, check_archive, extract_fmu

#: SSP connector type elements -> the type family a connection must match.
_TYPES = {"Real": "Real", "Float64": "Real", "Float32": "Real", "Integer": "Integer", "Boolean": "Boolean",
          "String": "String", "Enumeration": "Enumeration", "Binary": "Binary",
          **{f"{s}Int{b}": "Integer" for s in ("", "U") for b in (8, 16, 32, 64)}}
_BASE = ("kg", "m", "s", "A", "K", "mol", "cd", "rad")
_FMU_TYPES = ("application/x-fmu-sharedlibrary", None)


@dataclass(frozen=True)
class Connector:
    """A connector of a component or of the root system: ``kind`` input/output/parameter/…, ``type``, ``unit``."""

    name: str
    kind: str
    type: str | None
    unit: str | None


@dataclass(frozen=True)
class Component:
    """One FMU of the system.

    ``name`` is its dotted path (``sub.motor``), ``source`` the FMU's path as
    the SSD gives it, ``fmu`` that file on disk, ``implementation``
    ``"any"``, ``"ModelExchange"`` or ``"CoSimulation"``, ``parameters``
    ``{variable: (value, where it was set)}``.
    """

    name: str
    source: str
    fmu: Path
    implementation: str
    connectors: tuple[Connector, ...]
    parameters: dict = field(default_factory=dict)

    def connector(self, name: str) -> Connector | None:
        return next((c for c in self.connectors if c.name == name), None)


@dataclass(frozen=True)
class Connection:
    """A driven input and what drives it: ``source`` (component or ``""`` = the root system, connector).

    ``target`` is (component, input connector); the value it gets is
    ``factor·source + offset`` (transformations and unit conversions composed).
    """

    source: tuple[str, str]
    target: tuple[str, str]
    factor: float = 1.0
    offset: float = 0.0
    type: str | None = None


@dataclass(frozen=True)
class SystemStructure:
    """An SSD read and flattened (:func:`read_ssp`).

    ``folder`` holds the SSD and its resources (a temporary extraction of an
    ``.ssp``, removed by :meth:`close`, when ``extracted``).
    """

    file: Path
    folder: Path
    name: str
    version: str
    components: tuple[Component, ...]
    connectors: tuple[Connector, ...]
    connections: tuple[Connection, ...]
    outputs: tuple[Connection, ...]     # root output connector <- component output (target = ("", name))
    extracted: bool = False

    def component(self, name: str) -> Component | None:
        return next((c for c in self.components if c.name == name), None)

    def feeding(self, comp: str, connector: str) -> Connection | None:
        """The connection that drives ``comp.connector``, if any."""
        return next((c for c in self.connections if c.target == (comp, connector)), None)

    def close(self) -> None:
        """Remove the extraction folder of an ``.ssp`` (idempotent)."""
        if self.extracted:
            shutil.rmtree(self.folder, ignore_errors=True)


def _local(tag) -> str:
    return tag.rsplit("}", 1)[-1] if isinstance(tag, str) else ""


def _children(el, name: str):
    return [c for c in el if _local(c.tag) == name]


def _child(el, name: str):
    found = _children(el, name)
    return found[0] if found else None


def _parse_xml(path: Path, what: str):
    from lxml import etree

    try:
        return etree.parse(str(path), etree.XMLParser(resolve_entities=False, no_network=True)).getroot()
    except OSError:
        raise ConfigError(f"SSP {what} {path} does not exist or cannot be read") from None
    except etree.XMLSyntaxError as exc:
        raise ConfigError(f"SSP {what} {path} is not well-formed XML ({str(exc).splitlines()[0]})") from None


def _units(file: Path, root) -> dict[str, tuple[tuple[int, ...], float, float]]:
    """``{unit name: (base exponents, factor, offset)}`` of ``ssc:Units`` (SI value = factor·x + offset)."""
    out = {}
    for units in root.iter("{*}Units"):
        for u in _children(units, "Unit"):
            base = _child(u, "BaseUnit")
            b = base.attrib if base is not None else {}
            try:
                out[u.get("name")] = (tuple(int(b.get(k, 0)) for k in _BASE), float(b.get("factor", 1.0)),
                                      float(b.get("offset", 0.0)))
            except ValueError:
                raise ConfigError(f"SSD {file}: unit {u.get('name')!r}: BaseUnit attributes must be numbers") from None
    return out


def _connectors(file: Path, el, where: str) -> tuple[Connector, ...]:
    out = []
    box = _child(el, "Connectors")
    for c in _children(box, "Connector") if box is not None else ():
        name, kind = c.get("name"), c.get("kind")
        if not name or kind not in ("input", "output", "parameter", "calculatedParameter", "inout"):
            raise ConfigError(f"SSD {file}: {where}: connector {name!r} has kind {kind!r}; expected input, output, "
                              "parameter, calculatedParameter or inout")
        typed = next((t for t in c if _local(t.tag) in _TYPES), None)
        out.append(Connector(name, kind, None if typed is None else _TYPES[_local(typed.tag)],
                             None if typed is None else typed.get("unit")))
    return tuple(out)


def _number(file: Path, el, key: str, default: float) -> float:
    try:
        return float(el.get(key, default))
    except ValueError:
        raise ConfigError(f"SSD {file}: {key} must be a number, got {el.get(key)!r}") from None


def _ssv_values(file: Path, ps) -> dict:
    """``{name: value}`` of an ``ssv:ParameterSet`` element."""
    out = {}
    box = _child(ps, "Parameters")
    for p in _children(box, "Parameter") if box is not None else ():
        typed = next((t for t in p if _local(t.tag) in _TYPES), None)
        if typed is None or typed.get("value") is None:
            raise ConfigError(f"SSV {file}: parameter {p.get('name')!r} has no typed value")
        kind, text = _TYPES[_local(typed.tag)], typed.get("value")
        try:
            out[p.get("name")] = (float(text) if kind == "Real" else int(text) if kind == "Integer"
                                  else text in ("true", "1") if kind == "Boolean" else text)
        except ValueError:
            raise ConfigError(f"SSV {file}: parameter {p.get('name')!r}: {text!r} is not a {kind}") from None
    return out


def _bindings(file: Path, folder: Path, el, where: str) -> list[tuple[str, object, str]]:
    """``[(name, value, origin)]`` of the ``ssd:ParameterBindings`` of ``el`` (prefix stripped)."""
    out = []
    box = _child(el, "ParameterBindings")
    for b in _children(box, "ParameterBinding") if box is not None else ():
        if _child(b, "ParameterMapping") is not None:
            raise ConfigError(f"SSD {file}: {where}: ssm parameter mappings are not supported")
        source, prefix = b.get("source"), b.get("prefix", "")
        if source:
            if source.startswith("#"):
                raise ConfigError(f"SSD {file}: {where}: a parameter binding source {source!r} within the SSD is "
                                  "not supported; give an .ssv file or inline ParameterValues")
            path = _resource(file, folder, source, f"{where}: parameter binding")
            root = _parse_xml(path, "parameter values")
            origin = f"SSV {path.name}"
        else:
            values = _child(b, "ParameterValues")
            root = None if values is None else _child(values, "ParameterSet")
            if root is None:
                continue
            origin = f"{where} inline parameter values"
        for name, value in _ssv_values(file, root).items():
            out.append((name[len(prefix):] if prefix and name.startswith(prefix) else name, value, origin))
    return out


def _resource(file: Path, folder: Path, source: str, what: str) -> Path:
    """A file the SSD names (relative to its folder), refused outside it (as a ZIP-slip member would be)."""
    path = (folder / source).resolve()
    root = folder.resolve()
    if root not in path.parents:
        raise ConfigError(f"SSD {file}: {what} {source!r} lies outside the SSP's folder")
    if not path.is_file():
        raise ConfigError(f"SSD {file}: {what} {source!r} not found (looked for {path})")
    return path


class _Flat:
    """The flattening walk over nested systems."""

    def __init__(self, file: Path, folder: Path, units):
        self.file, self.folder, self.units = file, folder, units
        self.components: list[Component] = []
        self.nodes: dict[tuple[str, str], Connector] = {}       # (element path, connector) -> its connector
        self.systems: set[str] = set()
        self.edges: list[tuple[tuple[str, str], tuple[str, str], float, float]] = []

    def system(self, el, path: str, inherited: list) -> None:
        self.systems.add(path)
        where = f"system {path or el.get('name')!r}"
        for c in _connectors(self.file, el, where):
            self.nodes[(path, c.name)] = c
        params = inherited + [(p, v, o) for p, v, o in _bindings(self.file, self.folder, el, where)]
        elements = _child(el, "Elements")
        names = set()
        for e in list(elements) if elements is not None else ():
            tag, name = _local(e.tag), e.get("name")
            if tag not in ("Component", "System", "SignalDictionaryReference"):
                continue
            if not name or "." in name:
                raise ConfigError(f"SSD {self.file}: {where}: element name {name!r} must be non-empty and contain no "
                                  "dot (component.variable is split at the first dot)")
            if name in names:
                raise ConfigError(f"SSD {self.file}: {where}: two elements are named {name!r}")
            names.add(name)
            full = f"{path}.{name}" if path else name
            if tag == "System":
                self.system(e, full, [(n[len(name) + 1:], v, o) for n, v, o in params if n.startswith(name + ".")])
            elif tag == "Component":
                self.component(e, full, [(n[len(name) + 1:], v, o) for n, v, o in params
                                         if n.startswith(name + ".")])
            else:
                raise ConfigError(f"SSD {self.file}: {where}: signal dictionaries are not supported")
        box = _child(el, "Connections")
        for c in _children(box, "Connection") if box is not None else ():
            self.connection(c, path, where)

    def component(self, e, path: str, inherited: list) -> None:
        where = f"component {path!r}"
        if e.get("type") not in _FMU_TYPES:
            raise ConfigError(f"SSD {self.file}: {where} has type {e.get('type')!r}; only FMU components "
                              "(application/x-fmu-sharedlibrary) are supported")
        source = e.get("source")
        if not source:
            raise ConfigError(f"SSD {self.file}: {where} has no source (the FMU)")
        impl = e.get("implementation", "any")
        if impl not in ("any", "ModelExchange", "CoSimulation"):
            raise ConfigError(f"SSD {self.file}: {where}: implementation {impl!r} is not supported")
        fmu = _resource(self.file, self.folder, source, f"{where}: FMU")
        connectors = _connectors(self.file, e, where)
        for c in connectors:
            self.nodes[(path, c.name)] = c
        params = {}
        for name, value, origin in inherited + _bindings(self.file, self.folder, e, where):
            params[name] = (value, origin)
        self.components.append(Component(path, source, fmu, impl, connectors, params))

    def connection(self, c, path: str, where: str) -> None:
        ends = []
        for side in ("start", "end"):
            elem, conn = c.get(f"{side}Element"), c.get(f"{side}Connector")
            node = (f"{path}.{elem}" if path and elem else elem or path, conn)
            if node not in self.nodes:
                what = "element" if not any(k[0] == node[0] for k in self.nodes) and node[0] != path else "connector"
                raise ConfigError(f"SSD {self.file}: {where}: connection {elem or '(system)'}.{conn}: unknown {what} "
                                  f"{(elem if what == 'element' else conn)!r}")
            ends.append(node)
        factor, offset = 1.0, 0.0
        for t in c:
            tag = _local(t.tag)
            if tag == "LinearTransformation":
                factor, offset = _number(self.file, t, "factor", 1.0), _number(self.file, t, "offset", 0.0)
            elif tag.endswith("MappingTransformation"):
                raise ConfigError(f"SSD {self.file}: {where}: connection to {ends[1][0]}.{ends[1][1]}: {tag} is "
                                  "not supported (linear transformations only)")
        if c.get("suppressUnitConversion") not in ("true", "1"):
            factor, offset = self.unit_map(ends, factor, offset, where)
        self.edges.append((ends[0], ends[1], factor, offset))

    def unit_map(self, ends, factor: float, offset: float, where: str) -> tuple[float, float]:
        """The transformation followed by the unit conversion start unit -> end unit."""
        a, b = (self.nodes[n] for n in ends)
        if a.type and b.type and a.type != b.type:
            raise ConfigError(f"SSD {self.file}: {where}: connection {'.'.join(ends[0])} -> {'.'.join(ends[1])} "
                              f"joins a {a.type} to a {b.type}")
        if not (a.unit and b.unit) or a.unit == b.unit:
            return factor, offset
        ua, ub = (self.units.get(u) for u in (a.unit, b.unit))
        missing = a.unit if ua is None else b.unit if ub is None else None
        if missing is not None:
            raise ConfigError(f"SSD {self.file}: {where}: unit {missing!r} is not defined in ssc:Units")
        if ua[0] != ub[0]:
            raise ConfigError(f"SSD {self.file}: {where}: connection {'.'.join(ends[0])} -> {'.'.join(ends[1])} "
                              f"joins unit {a.unit!r} to the incompatible unit {b.unit!r}")
        # SI = fa·x + oa = fb·y + ob  ->  y = (fa/fb)·x + (oa − ob)/fb, after the transformation
        return factor * ua[1] / ub[1], (offset * ua[1] + ua[2] - ub[2]) / ub[1]

    def resolve(self) -> tuple[list[Connection], list[Connection]]:
        """Each component input (and root output) traced back through system connectors to its source."""
        into: dict[tuple[str, str], tuple] = {}
        for start, end, f, o in self.edges:
            if end in into:
                raise ConfigError(f"SSD {self.file}: {'.'.join(end)} is fed by two connections "
                                  f"({'.'.join(into[end][0])} and {'.'.join(start)})")
            into[end] = (start, f, o)
        comps = {c.name for c in self.components}
        conns, outs = [], []
        for end in into:
            if end[0] in self.systems and end[0] != "":
                continue            # a sub-system's connector: a pass-through
            start, f, o = into[end]
            seen = {end}
            while start[0] not in comps and start[0] != "" and start in into:
                if start in seen:
                    raise ConfigError(f"SSD {self.file}: connections loop through {'.'.join(start)}")
                seen.add(start)
                start, f2, o2 = into[start]
                f, o = f * f2, f * o2 + o      # y = f·(f2·x + o2) + o
            if start[0] not in comps and start[0] != "":
                continue            # fed from an unconnected sub-system input: nothing drives it
            rec = Connection(start, end, f, o, self.nodes[end].type or self.nodes[start].type)
            (outs if end[0] == "" else conns).append(rec)
        return conns, outs


def _open_ssp(path: Path, limits: ArchiveLimits) -> Path:
    """Check the ``.ssp`` zip (ZIP-slip, links, size caps) and extract it; returns the folder."""
    if not path.is_file():
        raise ConfigError(f"SSP file {path} does not exist")
    if not zipfile.is_zipfile(path):
        raise ConfigError(f"SSP file {path} is not a zip archive")
    try:
        check_archive(path, limits)
        return extract_fmu(path, limits, prefix="lbkan-ssp-")
    except ConfigError as exc:
        raise ConfigError(str(exc).replace("FMU archive", "SSP archive", 1)) from None


def read_ssp(path, limits: ArchiveLimits = ArchiveLimits()) -> SystemStructure:
    """Read an ``.ssp`` (zip with ``SystemStructure.ssd``) or an ``.ssd`` file in its folder.

    Returns
    -------
    SystemStructure
        For an ``.ssp`` its ``folder`` is a fresh extraction the caller removes
        with :meth:`SystemStructure.close`.
    """
    path = Path(path)
    extracted = path.suffix.lower() != ".ssd"
    if extracted:
        folder = _open_ssp(path, limits)
        ssd = folder / "SystemStructure.ssd"
        if not ssd.is_file():
            shutil.rmtree(folder, ignore_errors=True)
            raise ConfigError(f"SSP file {path} has no SystemStructure.ssd")
    else:
        folder, ssd = path.parent, path
    try:
        return _read(path, ssd, folder, extracted)
    except BaseException:
        if extracted:
            shutil.rmtree(folder, ignore_errors=True)
        raise


def _read(path: Path, ssd: Path, folder: Path, extracted: bool) -> SystemStructure:
    root = _parse_xml(ssd, "system structure")
    if _local(root.tag) != "SystemStructureDescription":
        raise ConfigError(f"SSD {path}: root element is {_local(root.tag)!r}, expected SystemStructureDescription")
    version = root.get("version", "")
    if not (version.startswith("1.") or version.startswith("2.")):
        raise ConfigError(f"SSD {path}: SSP version {version!r}; only 1.x and 2.x are supported")
    system = _child(root, "System")
    if system is None:
        raise ConfigError(f"SSD {path} has no System")
    flat = _Flat(path, folder, _units(path, root))
    flat.system(system, "", [])
    if not flat.components:
        raise ConfigError(f"SSD {path}: the system has no components")
    conns, outs = flat.resolve()
    top = tuple(c for (p, _), c in flat.nodes.items() if p == "")
    return SystemStructure(path, folder, system.get("name") or root.get("name", ""), version,
                           tuple(flat.components), top, tuple(conns), tuple(outs), extracted)
