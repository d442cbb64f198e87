"""The XML pieces of an SSD and its parameter values (SSV), for :mod:`plants.ssp.ssd`.

Elements are matched by local name (SSP 1.0 and 2.0 spell the same
namespaces; a tool's prefixes do not matter); files the SSD names are looked
for in its folder and refused outside it.
"""

from __future__ import annotations

from pathlib import Path

from lbkan_fmu.errors import ConfigError

#: SSP connector type elements -> the type family a connection must match.
TYPES = {"Real": "Real", "Float64": "Real", "Float32": "Real", "Integer": "Integer", "Boolean": "Boolean",
         "String": "String", "Enumeration": "Enumeration", "Binary": "Binary",
         **{f"{s}Int{b}": "Integer" for s in ("", "U") for b in (8, 16, 32, 64)}}


def local(tag) -> str:
    return tag.rsplit("}", 1)[-1] if isinstance(tag, str) else ""

def children(el, name: str):
    return [c for c in el if local(c.tag) == name]

def child(el, name: str):
    found = children(el, name)
    return found[0] if found else None

def parse_xml(path: Path, what: str):
    from lxml import etree

    try:
        return etree.parse(str(path), etree.XMLParser(resolve_entities=False, no_network=True)).getroot()
    except OSError:
        raise ConfigError(f"SSP {what} {path} does not exist or cannot be read") from None
    except etree.XMLSyntaxError as exc:
        raise ConfigError(f"SSP {what} {path} is not well-formed XML ({str(exc).splitlines()[0]})") from None

def number(file: Path, el, key: str, default: float) -> float:
    try:
        return float(el.get(key, default))
    except ValueError:
        raise ConfigError(f"SSD {file}: {key} must be a number, got {el.get(key)!r}") from None

def ssv_values(file: Path, ps) -> dict:
    """``{name: value}`` of an ``ssv:ParameterSet`` element."""
    out = {}
    box = child(ps, "Parameters")
    for p in children(box, "Parameter") if box is not None else ():
        typed = next((t for t in p if local(t.tag) in TYPES), None)
        if typed is None or typed.get("value") is None:
            raise ConfigError(f"SSV {file}: parameter {p.get('name')!r} has no typed value")
        kind, text = TYPES[local(typed.tag)], typed.get("value")
        try:
            out[p.get("name")] = (float(text) if kind == "Real" else int(text) if kind == "Integer"
                                  else text in ("true", "1") if kind == "Boolean" else text)
        except ValueError:
            raise ConfigError(f"SSV {file}: parameter {p.get('name')!r}: {text!r} is not a {kind}") from None
    return out

def bindings(file: Path, folder: Path, el, where: str) -> list[tuple[str, object, str]]:
    """``[(name, value, origin)]`` of the ``ssd:ParameterBindings`` of ``el`` (prefix stripped)."""
    out = []
    box = child(el, "ParameterBindings")
    for b in children(box, "ParameterBinding") if box is not None else ():
        if child(b, "ParameterMapping") is not None:
            raise ConfigError(f"SSD {file}: {where}: ssm parameter mappings are not supported")
        source, prefix = b.get("source"), b.get("prefix", "")
        if source:
            if source.startswith("#"):
                raise ConfigError(f"SSD {file}: {where}: a parameter binding source {source!r} within the SSD is "
                                  "not supported; give an .ssv file or inline ParameterValues")
            path = resource(file, folder, source, f"{where}: parameter binding")
            root = parse_xml(path, "parameter values")
            origin = f"SSV {path.name}"
        else:
            values = child(b, "ParameterValues")
            root = None if values is None else child(values, "ParameterSet")
            if root is None:
                continue
            origin = f"{where} inline parameter values"
        for name, value in ssv_values(file, root).items():
            out.append((name[len(prefix):] if prefix and name.startswith(prefix) else name, value, origin))
    return out

def resource(file: Path, folder: Path, source: str, what: str) -> Path:
    """A file the SSD names (relative to its folder), refused outside it (as a ZIP-slip member would be)."""
    path = (folder / source).resolve()
    root = folder.resolve()
    if root not in path.parents:
        raise ConfigError(f"SSD {file}: {what} {source!r} lies outside the SSP's folder")
    if not path.is_file():
        raise ConfigError(f"SSD {file}: {what} {source!r} not found (looked for {path})")
    return path
