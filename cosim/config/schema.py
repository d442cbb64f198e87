"""Typed construction of frozen dataclasses from parsed TOML tables.

:func:`build` walks a dataclass's fields and their annotations (float, int,
bool, str, ``tuple[T, ...]``, fixed tuples, nested dataclasses), rejects
unknown keys (suggesting a close match), wrong types and non-finite
numbers, and lets each
dataclass's ``__post_init__`` check ranges with :func:`need`.  Every failure is
a :class:`FieldError` carrying the dotted key, which the caller turns into a
one-line message naming the file.
"""

from __future__ import annotations

import dataclasses
import difflib
import functools
import math
import reprlib
import types
import typing


class FieldError(ValueError):
    """A value is out of range; carries the key so the loader can name it."""

    def __init__(self, key: str, message: str):
        super().__init__(message)
        self.key = key


def need(ok: bool, key: str, message: str) -> None:
    if not ok:
        raise FieldError(key, message)


def need_span(lo: float, hi: float, key: str, strict: bool = True) -> None:
    """``[lo, hi]`` ordered and of finite width (a draw ``U(lo, hi)`` overflows past ~1.8e308)."""
    need(lo < hi if strict else lo <= hi, key,
         f"expected [low, high] with low {'<' if strict else '<='} high, got [{lo}, {hi}]")
    need(math.isfinite(hi - lo), key, f"expected a range of finite width, got [{lo}, {hi}]")


def _describe(tp) -> str:
    origin = typing.get_origin(tp)
    if tp is float:
        return "a number"
    if tp is int:
        return "an integer"
    if tp is bool:
        return "true or false"
    if tp is str:
        return "a string"
    if origin is tuple:
        args = typing.get_args(tp)
        if len(args) == 2 and args[1] is Ellipsis:
            inner = _describe(args[0])
            if inner.startswith("an array of "):      # nested: "an array of arrays of 2 values"
                return "an array of arrays of " + inner.removeprefix("an array of ")
            return f"an array of {inner.removeprefix('a ').removeprefix('an ')}s"
        return f"an array of {len(args)} values"
    return str(tp)


def _scalar_or_nested(v) -> bool:
    if isinstance(v, list):
        return bool(v) and all(not isinstance(x, str) and _scalar_or_nested(x) for x in v)
    return isinstance(v, (bool, int, float, str))


def _shown(value) -> str:
    """``repr(value)``, abridged past 200 characters (a value nested hundreds deep would fill the screen)."""
    text = repr(value)
    return text if len(text) <= 200 else reprlib.repr(value)


def _convert(value, tp, key: str):
    """Check ``value`` against the annotation ``tp``; return it in the dataclass's form."""
    origin = typing.get_origin(tp)
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise FieldError(key, f"expected a number, got {_shown(value)}")
        # Every number of a scenario is finite: nan and ±inf (TOML has both)
        # would only fail later, inside a draw or at step 0.
        try:
            value = float(value)
        except OverflowError:           # an integer beyond the float range
            value = math.inf
        if not math.isfinite(value):
            raise FieldError(key, f"expected a finite number, got {_shown(value)}")
        return value
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise FieldError(key, f"expected an integer, got {_shown(value)}")
        return value
    if tp is bool or tp is str:
        if not isinstance(value, tp):
            raise FieldError(key, f"expected {_describe(tp)}, got {_shown(value)}")
        return value
    if origin is tuple:
        args = typing.get_args(tp)
        if not isinstance(value, list):
            raise FieldError(key, f"expected {_describe(tp)}, got {_shown(value)}")
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_convert(v, args[0], key) for v in value)
        if len(value) != len(args):
            raise FieldError(key, f"expected {_describe(tp)}, got {len(value)}")
        return tuple(_convert(v, a, key) for v, a in zip(value, args))
    if origin is dict:          # a table of scalars or nested lists of them, e.g. FMU start values (arrays)
        if not isinstance(value, dict) or not all(_scalar_or_nested(v) for v in value.values()):
            raise FieldError(key, f"expected a table of numbers, booleans or strings (arrays as nested lists of "
                                  f"numbers or booleans), got {_shown(value)}")
        return dict(value)
    if origin in (typing.Union, types.UnionType):     # the first alternative the value fits
        inner = [a for a in typing.get_args(tp) if a is not type(None)]
        for alt in inner[:-1]:
            try:
                return _convert(value, alt, key)
            except FieldError:
                pass
        try:
            return _convert(value, inner[-1], key)
        except FieldError:
            raise FieldError(key, f"expected {' or '.join(_describe(a) for a in inner)}, got {_shown(value)}") from None
    raise TypeError(f"unsupported field type {tp}")


@functools.cache
def _schema(cls) -> tuple[dict, dict]:
    """``(type hints, TOML fields by name)`` of a dataclass: resolving the hints is most of a load's time."""
    return typing.get_type_hints(cls), {f.name: f for f in dataclasses.fields(cls) if f.metadata.get("toml", True)}


def build(cls, table: dict, path: str):
    hints, fields = _schema(cls)
    kwargs = {}
    for key, value in table.items():
        where = f"{path}.{key}" if path else key
        if key not in fields:
            close = difflib.get_close_matches(key, fields, n=1)
            hint = f" (did you mean {close[0]!r}?)" if close else ""
            raise FieldError(where, f"unknown key{hint}; valid keys: {', '.join(fields)}")
        tp = hints[key]
        if dataclasses.is_dataclass(tp):
            if not isinstance(value, dict):
                raise FieldError(where, f"expected a table, got {value!r}")
            kwargs[key] = build(tp, value, where)
        else:
            kwargs[key] = _convert(value, tp, where)
    try:
        return cls(**kwargs)
    except FieldError as exc:
        key = exc.key if "." in exc.key or not path else f"{path}.{exc.key}"
        raise FieldError(key, str(exc)) from None


