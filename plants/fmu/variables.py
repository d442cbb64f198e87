"""Names of FMU variables and their elements, resolved once into typed selections.

A scenario names FMU variables for the roles ``inputs``, ``states``,
``drift``, ``observe`` and ``x0_parameters``.  FMI 3.0 variables may be
arrays, and ``fmi3Get/Set*`` move a whole array at once, so each name is
resolved to *elements*:

* a name that exists verbatim is that variable (an FMI 2.0 export names its
  scalars ``p.f[1]``): all its elements, row-major;
* otherwise ``y[2]`` is element 2 (1-based) of the array ``y``, ``A[2,3]``
  row 2, column 3 of the matrix ``A`` (row-major, as the standard serialises
  arrays).

Dimensions come from the model description, a dimension given by a
structural parameter taking that parameter's start value, or the scenario's
start value for it (a changed structural parameter changes the dimensions).

A :class:`Selection` gathers the elements of one FMI type: the distinct value
references in order of first use, the number of values each moves, and the
position of every element in the value buffer.  Variables are keyed by
``(type, value reference)``, never by the value reference alone (exports
reuse a number across types).
"""

from __future__ import annotations

import difflib
import math
import re
from dataclasses import dataclass

from lbkan_fmu.errors import ConfigError

#: Value references are ``unsigned int`` (FMI 2.0) / ``uint32`` (FMI 3.0).
MAX_VR = 2**32 - 1
_ELEMENT = re.compile(r"^(?P<base>.+)\[(?P<idx>\s*\d+\s*(,\s*\d+\s*)*)\]$")

FLOAT_TYPES = ("Real", "Float64", "Float32")
INT_TYPES = ("Integer", "Enumeration", "Int8", "UInt8", "Int16", "UInt16", "Int32", "UInt32", "Int64", "UInt64")
TEXT_TYPES = ("String", "Binary")


@dataclass(frozen=True)
class Element:
    """One element of one variable: its label (``y[2]``), the variable and the flat 0-based index."""

    label: str
    var: object
    index: int


@dataclass(frozen=True)
class Selection:
    """Elements of one FMI type: ``vrs`` / ``sizes`` to move, ``index`` into the value buffer."""

    type: str
    vrs: tuple[int, ...]
    sizes: tuple[int, ...]
    index: tuple[int, ...]
    labels: tuple[str, ...]
    positions: tuple[int, ...]      # where each element sits in the role's list (u, observe ...)

    @property
    def n_values(self) -> int:
        return sum(self.sizes)

    @property
    def direct(self) -> bool:
        """The buffer holds exactly the elements, in order: no gather or scatter needed."""
        return self.index == tuple(range(self.n_values))


def lookup(path, by_name, name, role, candidates):
    """The variable ``name``, else a one-line error suggesting close names or listing the candidates."""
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


def structural_values(md, start_values) -> dict[int, int]:
    """Structural parameter values by value reference: the scenario's, else the start value."""
    given = dict(start_values)
    out: dict[int, int] = {}
    for v in md.modelVariables:
        if v.causality == "structuralParameter":
            value = given.get(v.name, v.start)
            try:
                out[v.valueReference] = int(value)
            except (TypeError, ValueError):
                pass
    return out


def shape_of(path, v, structural: dict[int, int]) -> tuple[int, ...]:
    """The array dimensions of ``v`` (``()`` for a scalar)."""
    dims = []
    for d in getattr(v, "dimensions", None) or ():
        if d.start is not None:
            dims.append(int(d.start))
        elif d.valueReference in structural:
            dims.append(structural[d.valueReference])
        else:
            raise ConfigError(f"FMU {path}: the size of array {v.name!r} is given by value reference "
                              f"{d.valueReference}, which is no structural parameter with a start value")
    return tuple(dims)


def element_label(name: str, shape: tuple[int, ...], flat: int) -> str:
    if not shape:
        return name
    idx = []
    for n in reversed(shape):
        idx.append(flat % n + 1)
        flat //= n
    return f"{name}[{','.join(map(str, reversed(idx)))}]"


class Resolver:
    """Resolves names against one model description (``by_name``), dimensions fixed by ``structural``.

    The one resolver of FMU variable names: the plant's roles (:meth:`elements`,
    through :func:`plants.fmu.description.plant_spec`) and an exported
    controller's variables (:meth:`whole`, :class:`cosim.run.controller_fmu.FMUController`).
    ``lookup`` raises the "no such variable" error (:func:`lookup`: did you mean ...).
    """

    def __init__(self, path, md, structural: dict[int, int], lookup=lookup):
        self.path, self.md = path, md
        self.by_name = {v.name: v for v in md.modelVariables}
        self.structural = structural
        self._lookup = lookup
        self._scalars: dict[str, dict[tuple[int, ...], object]] | None = None

    def shape(self, v) -> tuple[int, ...]:
        return shape_of(self.path, v, self.structural)

    def _all(self, v) -> list[Element]:
        """Every element of ``v``, row-major."""
        shape = self.shape(v)
        return [Element(element_label(v.name, shape, i), v, i) for i in range(math.prod(shape))]

    def whole(self, name: str) -> list[Element]:
        """The whole variable ``name``: a variable of that name (all its elements, row-major), else an FMI 2.0
        export's scalars ``name[1] …`` (a matrix: ``name[1,1] …``) in row-major order; ``[]`` for neither."""
        v = self.by_name.get(name)
        if v is not None:
            return self._all(v)
        if self._scalars is None:       # base -> {index tuple: variable}, one pass over the description
            self._scalars = {}
            for x in self.md.modelVariables:
                m = _ELEMENT.match(x.name)
                if m is not None:
                    idx = tuple(int(i) for i in m.group("idx").split(","))
                    self._scalars.setdefault(m.group("base"), {})[idx] = x
        found = self._scalars.get(name, {})
        return [Element(found[k].name, found[k], 0) for k in sorted(found)]     # (1, 1), (1, 2), … (2, 1), …

    def elements(self, name: str, role: str, key: str, candidates) -> list[Element]:
        """The elements ``name`` stands for; a one-line error naming ``key`` when it stands for none."""
        v = self.by_name.get(name)
        if v is not None:
            return self._all(v)
        m = _ELEMENT.match(name) if isinstance(name, str) else None
        if m is None or m.group("base") not in self.by_name:
            self._lookup(self.path, self.by_name, name, role, candidates)    # raises
        v = self.by_name[m.group("base")]
        shape = self.shape(v)
        idx = [int(s) for s in m.group("idx").split(",")]
        if not shape:
            raise ConfigError(f"FMU {self.path}: {key}: {name!r}: {v.name!r} is a scalar, not an array")
        if len(idx) != len(shape) or any(not 1 <= i <= n for i, n in zip(idx, shape)):
            dims = "x".join(map(str, shape))
            raise ConfigError(f"FMU {self.path}: {key}: {name!r} is out of range: {v.name!r} has dimensions "
                              f"{dims} (indices 1-based, one per dimension)")
        flat = 0
        for i, n in zip(idx, shape):
            flat = flat * n + (i - 1)
        return [Element(element_label(v.name, shape, flat), v, flat)]

    def flat_start(self, v, value):
        """A start value for ``v``: a scalar, or nested lists matching its dimensions (flattened row-major)."""
        shape = self.shape(v)
        if not shape:
            if isinstance(value, list):
                raise ConfigError(f"FMU {self.path}: start value for {v.name!r}: a scalar variable, got a list")
            return [value]
        flat: list = []

        def walk(x, depth, where):
            if depth == len(shape):
                if isinstance(x, list):
                    raise ConfigError(f"FMU {self.path}: start value for {v.name!r}: expected "
                                      f"{len(shape)} nesting levels for dimensions {_dims(shape)}")
                flat.append(x)
                return
            if not isinstance(x, list) or len(x) != shape[depth]:
                got = f"{len(x)} values" if isinstance(x, list) else repr(x)
                raise ConfigError(f"FMU {self.path}: start value for {v.name!r}{where}: expected {shape[depth]} "
                                  f"values (dimensions {_dims(shape)}), got {got}")
            for i, item in enumerate(x):
                walk(item, depth + 1, f"{where}[{i + 1}]")

        walk(value, 0, "")
        return flat


def _dims(shape) -> str:
    return "x".join(map(str, shape))


def select(elements: list[Element], shape_of_var) -> list[Selection]:
    """Group elements by FMI type, in order of first appearance: one :class:`Selection` per type.

    ``index`` places each element in its type's value buffer, ``positions``
    in the list given.
    """
    by_type: dict[str, list[tuple[int, Element]]] = {}
    for p, e in enumerate(elements):
        by_type.setdefault(e.var.type, []).append((p, e))
    out = []
    for t, pairs in by_type.items():
        els = [e for _, e in pairs]
        offsets: dict[int, int] = {}
        vrs, sizes = [], []
        total = 0
        for e in els:
            vr = e.var.valueReference
            if vr not in offsets:
                offsets[vr] = total
                size = max(1, math.prod(shape_of_var(e.var)))
                vrs.append(vr)
                sizes.append(size)
                total += size
        out.append(Selection(t, tuple(vrs), tuple(sizes), tuple(offsets[e.var.valueReference] + e.index
                                                                   for e in els), tuple(e.label for e in els),
                             tuple(p for p, _ in pairs)))
    return out


def check_vr(path, v) -> None:
    vr = v.valueReference
    if not isinstance(vr, int) or not 0 <= vr <= MAX_VR:
        raise ConfigError(f"FMU {path}: variable {v.name!r} has value reference {vr!r}; expected an integer in "
                          f"[0, {MAX_VR}]")


def element_names(path, names, start_values) -> list[str] | None:
    """Each name of ``names`` written out as its elements (``["y"]`` → ``["y[1]", "y[2]", "y[3]"]``).

    For the scenario loader, which must know the state dimension n before any
    plant exists.  ``None`` when the FMU or a name cannot be read: the plant's
    own checks then give the one-line error.
    """
    import fmpy

    from plants.fmu.archive import check_archive

    try:
        check_archive(path)
        md = fmpy.read_model_description(str(path))
        res = Resolver(path, md, structural_values(md, start_values or {}))
        return [e.label for n in names for e in res.elements(n, "a name", "names", [])]
    except Exception:       # unreadable FMU or name: the plant's own checks report it
        return None
