"""MkDocs hook: the pages written from the code at build time, so they cannot go stale.

- ``guide/scenario-keys.md``: every scenario key, from the frozen dataclasses of
  :mod:`cosim.config` (table, key, TOML type, default) with the clause of the
  class docstring that describes it.  A key its class docstring never names is
  a warning, which ``mkdocs build --strict`` turns into a failed build.
- ``api/<package>.md``: one page per package of the project, a mkdocstrings
  ``:::`` block per module found on disk (a new module appears by itself).

Registered in ``mkdocs.yml`` under ``hooks:``; imports the project (run the
build from the repository root, where ``mkdocs.yml`` is).
"""

from __future__ import annotations

import dataclasses
import inspect
import logging
import math
import re
import sys
from pathlib import Path

from mkdocs.structure.files import File

log = logging.getLogger("mkdocs.hooks.generate")
ROOT = Path(__file__).resolve().parents[2]
PACKAGES = ("lbkan_fmu", "plants", "fmus", "cosim")
KEYS_PAGE = "guide/scenario-keys.md"


# --- scenario keys ---------------------------------------------------------------------------

def _toml_type(annotation: str) -> str:
    """A dataclass field's annotation (a string: ``from __future__ import annotations``) in TOML words."""
    a = annotation.replace(" ", "")
    words = {"float": "number", "int": "integer", "str": "string", "bool": "boolean"}
    if a in words:
        return words[a]
    if a.startswith("dict["):
        return "table"
    alternatives = a.split("|")
    if len(alternatives) > 1:
        return " or ".join(_toml_type(x) for x in alternatives)
    m = re.fullmatch(r"tuple\[(.*)\]", a)
    if m:
        inner = m.group(1)
        if inner.endswith(",..."):
            return f"array of {_plural(_toml_type(inner[:-4]))}"
        parts = _split_top(inner)
        if len(set(parts)) == 1:
            return f"array of {len(parts)} {_plural(_toml_type(parts[0]))}"
        return "array"
    return f"`{annotation}`"


def _plural(word: str) -> str:
    return word.replace("array of", "arrays of") if word.startswith("array") else word + "s"


def _split_top(text: str) -> list[str]:
    """``a,b[c,d],e`` split at the commas outside brackets."""
    parts, depth, cur = [], 0, ""
    for ch in text:
        depth += ch == "["
        depth -= ch == "]"
        if ch == "," and depth == 0:
            parts.append(cur)
            cur = ""
        else:
            cur += ch
    return parts + [cur]


def _toml_value(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return f'"{value}"'
    if isinstance(value, float):
        return "π" if value == math.pi else (f"{value:g}" if abs(value) >= 1e6 else repr(value))
    if isinstance(value, (tuple, list)):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    if isinstance(value, dict):
        return "{}" if not value else "{" + ", ".join(f"{k} = {_toml_value(v)}" for k, v in value.items()) + "}"
    return str(value)


def _clauses(doc: str) -> list[str]:
    """A docstring's body cut into sentences and ``;``-clauses, never inside brackets or code spans."""
    text = " ".join(inspect.cleandoc(doc).split())
    out, depth, cur, code = [], 0, "", False
    i = 0
    while i < len(text):
        if text.startswith("``", i):
            code = not code
            cur += "``"
            i += 2
            continue
        ch = text[i]
        if not code:
            depth += ch in "(["
            depth -= ch in ")]"
        cur += ch
        if not code and depth <= 0 and (ch == ";" or (ch == "." and text[i + 1:i + 2] in (" ", ""))):
            out.append(cur.strip())
            cur = ""
        i += 1
    if cur.strip():
        out.append(cur.strip())
    return out


def _rst_to_md(text: str, module=None) -> str:
    """The docstring's reST inline markup as Markdown (code spans, roles), safe inside a table cell.

    A ``:data:`` role naming a tuple of strings in ``module`` is written out as its values.
    """
    def data(m):
        value = getattr(module, m.group(1), None)
        if isinstance(value, tuple) and all(isinstance(v, str) for v in value):
            return ", ".join(f'``"{v}"``' for v in value)
        return m.group(0)

    text = re.sub(r":data:`~?([A-Za-z_][A-Za-z0-9_]*)`", data, text)
    text = re.sub(r":(?:mod|class|func|data|meth|attr):`~?([^`]+)`", r"`\1`", text)
    text = text.replace("``", "`").replace("|", "\\|")
    return text


def _described(name: str, doc: str, module=None) -> str:
    """The clauses of ``doc`` that describe the key ``name``.

    Those where ``name`` is a code span of its own (````name````); failing
    that, those where it appears inside one (````x(0) ~ U(x0_low, x0_high)````,
    ````input_scale_i````, a key with a subscript).
    """
    clauses = _clauses(doc)
    exact = [c for c in clauses if f"``{name}``" in c]
    inside = re.compile(r"``[^`]*\b" + re.escape(name) + r"(?:_[ijkl])?\b[^`]*``")
    hits = exact or [c for c in clauses if inside.search(c)]
    return " ".join(_rst_to_md(c.rstrip(";").rstrip() + ("" if c.endswith(".") else "."), module) for c in hits)


def _tables(cls, prefix: str):
    """``(table name, dataclass, [fields])`` for ``cls`` and the dataclasses nested in it, depth first."""
    fields = [f for f in dataclasses.fields(cls) if f.metadata.get("toml", True)]
    plain = [f for f in fields if not _nested(cls, f)]
    yield prefix, cls, plain
    for f in fields:
        sub = _nested(cls, f)
        if sub is not None:
            yield from _tables(sub, f"{prefix}.{f.name}" if prefix else f.name)


def _nested(cls, f):
    """The dataclass a field holds, if it holds one."""
    if f.default_factory is not dataclasses.MISSING:
        value = f.default_factory()
        if dataclasses.is_dataclass(value):
            return type(value)
    return None


def _default(f):
    if f.default is not dataclasses.MISSING:
        return f.default
    if f.default_factory is not dataclasses.MISSING:
        return f.default_factory()
    return None


def scenario_keys_page() -> str:
    """The Markdown of the scenario-key reference, from :class:`cosim.config.scenario.Scenario`."""
    sys.path.insert(0, str(ROOT))
    from cosim.config import scenario as sc

    lines = [
        "# Every scenario key",
        "",
        "Written when the site is built from the frozen dataclasses of `cosim/config/` (the TOML table, each",
        "field's type and default, and the sentence of the class docstring that names it), so it is the code's",
        "own list. Every key is optional; the defaults are the paper scenario. See [Scenario files](scenarios.md)",
        "for how a file is read and checked.",
        "",
    ]
    for table, cls, fields in _tables(sc.Scenario, ""):
        if not fields:
            continue
        doc = inspect.getdoc(cls) or ""
        summary = _rst_to_md(doc.split("\n\n")[0].replace("\n", " "))
        lines += [f"## `[{table}]`", "", summary, "",
                  f"From `{cls.__module__}.{cls.__qualname__}`.", "",
                  "| key | type | default | meaning |", "|---|---|---|---|"]
        for f in fields:
            meaning = _described(f.name, doc, sys.modules[cls.__module__])
            if not meaning:
                log.warning("%s.%s: the key %r is not described in the class docstring (name it as ``%s``)",
                            cls.__module__, cls.__qualname__, f.name, f.name)
            lines.append(f"| `{f.name}` | {_toml_type(str(f.type))} | `{_toml_value(_default(f))}` | {meaning} |")
        lines.append("")
    return "\n".join(lines)


# --- API reference ---------------------------------------------------------------------------

def _modules(package_dir: Path) -> list[str]:
    """The modules of one package folder (not its sub-packages), ``__init__`` first, dotted."""
    rel = package_dir.relative_to(ROOT)
    dotted = ".".join(rel.parts)
    names = [dotted] + [f"{dotted}.{p.stem}" for p in sorted(package_dir.glob("*.py"))
                        if not p.stem.startswith("_")]
    return names


def api_pages() -> dict[str, str]:
    """``{path: markdown}``: one page per package (and sub-package) of the project."""
    pages = {}
    for top in PACKAGES:
        for init in sorted((ROOT / top).rglob("__init__.py")):
            package_dir = init.parent
            if any(part.startswith((".", "_")) for part in package_dir.relative_to(ROOT).parts):
                continue
            modules = _modules(package_dir)
            dotted = modules[0]
            body = [f"# `{dotted}`", ""]
            for m in modules:
                opts = ["      show_root_heading: false"] if m == dotted else [
                    "      show_root_heading: true", "      heading_level: 2"]
                body += [f"::: {m}", "    options:", *opts, ""]
            pages[f"api/{dotted}.md"] = "\n".join(body)
    return pages


# --- MkDocs events ---------------------------------------------------------------------------

def on_config(config):
    """The API pages in the navigation, under "API reference", in package order."""
    for item in config["nav"]:
        if isinstance(item, dict) and "API reference" in item:
            item["API reference"] = ["api/index.md"] + [
                {path[len("api/"):-len(".md")]: path} for path in api_pages()]
    return config


def on_files(files, config):
    """Add the generated pages to the site's files."""
    files.append(File.generated(config, KEYS_PAGE, content=scenario_keys_page()))
    for path, text in api_pages().items():
        files.append(File.generated(config, path, content=text))
    return files


_ROLE = re.compile(r":(?:py:)?(?:mod|class|func|data|meth|attr|exc|obj):(<code>)~?([^<]*</code>)")


def on_page_content(html, page, config, files):
    """The docstrings' reST roles (``:class:`X```), which Markdown leaves as text, shown as the code they name."""
    return _ROLE.sub(r"\1\2", html)
