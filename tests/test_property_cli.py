"""Property: whatever scenario file and overrides, ``lbkan-fmu run`` exits 0, 1 or 2, never with a traceback;
whatever ``--set`` strings, ``lbkan-fmu sweep --dry-run`` plans the sweep or exits 2 with one line.

Random scenario files take keys from the schema (the dataclasses of
:mod:`cosim.config.scenario`, plus the odd unknown key) with values of every
TOML type — NaN, ±inf, huge and negative numbers, strings, Booleans, empty
and nested arrays, tables — half the time of the key's own type; random
command-line overrides add durations, decimations, seeds, init files and
output paths.  ``LBKAN_PROPERTY_EXAMPLES`` sets the number of examples
(default 40), ``LBKAN_PROPERTY_SWEEP_EXAMPLES`` those of the sweep (default 50, in this process:
planning only, fast), ``LBKAN_PROPERTY_LOG`` a file each example's exit code and
last stderr line are appended to.  Each run is a subprocess bounded by a timeout (a valid
scenario may legitimately run long: that is not a failure).  Exit 2 must come
with a one-line message.
"""

import dataclasses
import os
import subprocess
import sys
import typing

import numpy as np
import pytest
import tomli_w

hypothesis = pytest.importorskip("hypothesis")
from hypothesis import HealthCheck, example, given, settings, strategies as st  # noqa: E402

from cosim.config import scenario as sc  # noqa: E402

TIMEOUT_S = 30

finite = st.floats(allow_nan=False, allow_infinity=False, width=64)
special = st.sampled_from([float("nan"), float("inf"), float("-inf"), 1e308, -1e308, 1e-308, 0.0, -0.0, -1.0,
                           1e7, 1e9, 2.0**63])
plausible = st.sampled_from([0.001, 0.01, 0.1, 0.5, 1.0, 2.0, 5.0, 8.0, 10.0, 100.0])
floats = st.one_of(plausible, plausible, finite, special)
ints = st.one_of(st.integers(1, 12), st.integers(-(2**63), 2**63 - 1),
                 st.sampled_from([0, -1, 1, 2**31, 10**9, 10**12]))
scalars = st.one_of(floats, ints, st.booleans(), st.text(max_size=8), st.sampled_from(["", "rk4", "fmu", "draw"]))
anything = st.recursive(scalars, lambda inner: st.one_of(st.lists(inner, max_size=4),
                                                         st.dictionaries(st.sampled_from("abxy"), inner, max_size=2)),
                        max_leaves=8)


def _typed(tp):
    """Values of the field's own type (the interesting ones: in range or just outside)."""
    origin = typing.get_origin(tp)
    if tp is float:
        return floats
    if tp is int:
        return ints
    if tp is bool:
        return st.booleans()
    if tp is str:
        return st.sampled_from(["four_state", "fmu", "lbkan", "lbdnn", "lblstm", "lqr", "none", "rk4", "euler",
                                "cs", "me", "sinusoid", "", "missing.fmu", "../x.npz"])
    if origin is tuple:
        args = typing.get_args(tp)
        inner = _typed(args[0])
        if len(args) == 2 and args[1] is not Ellipsis:
            return st.lists(inner, min_size=0, max_size=3)
        return st.lists(inner, max_size=6) if args[0] is not int else st.lists(st.integers(0, 9), max_size=5)
    if origin is dict:
        return st.dictionaries(st.sampled_from(["d_amp", "integrator", "x"]), floats, max_size=2)
    if origin in (typing.Union, getattr(__import__("types"), "UnionType", None)):
        return st.one_of(*(_typed(a) for a in typing.get_args(tp)))
    return anything


def _fields():
    """``(table path, key, strategy)`` for every key of the schema."""
    hints = lambda cls: typing.get_type_hints(cls)
    s = sc.Scenario()
    out = []
    for section in ("run", "plant", "reference", "controller"):
        cls = type(getattr(s, section))
        for f in dataclasses.fields(cls):
            tp = hints(cls)[f.name]
            if dataclasses.is_dataclass(getattr(getattr(s, section), f.name)):
                sub = type(getattr(getattr(s, section), f.name))
                for g in dataclasses.fields(sub):
                    out.append(((section, f.name), g.name, _typed(hints(sub)[g.name])))
            else:
                out.append(((section,), f.name, _typed(tp)))
    return out


FIELDS = _fields()


@st.composite
def scenarios(draw):
    doc = {}
    for table, key, typed in draw(st.lists(st.sampled_from(FIELDS), max_size=4, unique_by=lambda f: (f[0], f[1]))):
        node = doc
        for part in table:
            node = node.setdefault(part, {})
        if not isinstance(node, dict):
            continue
        node[key] = draw(st.one_of(typed, typed, typed, anything))
    if draw(st.booleans()) and "run" not in doc:       # keep most runs short
        doc["run"] = {"duration": draw(st.sampled_from([0.002, 0.01, 0.05]))}
    if draw(st.integers(0, 19)) == 0:
        doc.setdefault(draw(st.sampled_from(["run", "plant", "bogus"])), {})["unknown_key"] = 1
    return doc


def _mostly(valid, invalid):
    """A valid value three times in four."""
    return st.one_of(st.sampled_from(valid), st.sampled_from(valid), st.sampled_from(valid), st.sampled_from(invalid))


overrides = st.fixed_dictionaries({}, optional={
    "--duration": _mostly(["0.0001", "0.001", "0.01", "0.05", "1e7"], ["1e-300", "nan", "-1", "inf", "x"]),
    "--decimate": _mostly(["1", "7", "1000000000000"], ["0", "-5", "x"]),
    "--seed": _mostly(["0", "3", str(2**40)], ["-1", str(2**70)]),
    "--init": st.sampled_from(["missing.npz", "array.npy", "folder", "junk.npz"]),
    "--out": _mostly(["out", "folder/sub"], ["a_file", "/proc/version/x"]),
})


def _prepare(tmp):
    np.save(tmp / "array.npy", np.zeros(3))
    (tmp / "folder").mkdir(exist_ok=True)
    (tmp / "junk.npz").write_text("not a zip")
    (tmp / "a_file").write_text("")


@settings(max_examples=int(os.environ.get("LBKAN_PROPERTY_EXAMPLES", "40")), deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
@given(doc=scenarios(), opts=overrides)
def test_run_never_tracebacks(tmp_path_factory, doc, opts):
    tmp = tmp_path_factory.mktemp("prop")
    _prepare(tmp)
    path = tmp / "s.toml"
    try:
        path.write_text(tomli_w.dumps(doc))
    except (TypeError, ValueError, OverflowError):   # not representable in TOML: nothing to test
        return
    argv = [str(path)]
    for flag, value in opts.items():
        argv += [flag, value if flag in ("--duration", "--decimate", "--seed") or value.startswith("/")
                 else str(tmp / value)]
    if "--out" not in opts:
        argv += ["--out", str(tmp / "out")]
    try:
        proc = subprocess.run([sys.executable, "-m", "cosim.cli", "run", *argv], capture_output=True, text=True,
                              timeout=TIMEOUT_S, cwd=tmp)
    except subprocess.TimeoutExpired as exc:           # long but valid: no traceback so far is all we ask
        assert "Traceback" not in (exc.stderr or b"").decode(errors="replace"), path.read_text()
        return
    err = proc.stderr
    if os.environ.get("LBKAN_PROPERTY_LOG"):          # to see what the examples reached
        with open(os.environ["LBKAN_PROPERTY_LOG"], "a") as log:
            log.write(f"{proc.returncode} {err.strip().splitlines()[-1:] if err.strip() else ''}\n")
    context = f"argv {argv}\nscenario:\n{path.read_text()}\nstderr:\n{err}"
    assert proc.returncode in (0, 1, 2), context
    assert "Traceback" not in err, context
    if proc.returncode == 2:
        errors = [line for line in err.splitlines() if not line.startswith("lbkan-fmu: warning:")]
        assert len(errors) == 1 and errors[0].startswith("lbkan-fmu"), context


# --- sweep --set strings: planned (sweep --dry-run) or one line and exit 2, never a traceback ---------------

from cosim.config.sweep_keys import leaf_keys  # noqa: E402

SWEEP_EXAMPLES = int(os.environ.get("LBKAN_PROPERTY_SWEEP_EXAMPLES", "50"))
KEYS = leaf_keys(sc.Scenario())
_token = st.one_of(
    st.sampled_from(["1", "2", "0", "-1", "4.2", "1e308", "1e-300", "nan", "inf", "-inf", "true", "false",
                     '"rk4"', "rk4", "euler", "''", '"', "[", "]", "[]", "[1,2]", "[[4,6,4,4],[4,8,4,4]]",
                     "[4,6,4]", "{a=1}", "{", "}", "=", " ", "", "0x10", "1_000", "2**70", "18446744073709551616",
                     "é", "\\", "#", "draw", "fmu"]),
    st.integers(-10, 10**12).map(str), finite.map(repr))
_sane = st.lists(st.sampled_from(["1", "2", "3", "0.5", "4.2", "10", "0.001", "true", "rk4", "euler", "[4,6,4,4]",
                                  "[-1.0,1.0]", "[1]", '"draw"']), min_size=1, max_size=4).map(",".join)
_values = st.one_of(_sane, _sane, _sane, st.lists(_token, max_size=5).map(",".join), st.text(max_size=12),
                    st.lists(_token, max_size=4).map(lambda t: "[" + ",".join(t) + "]"))
_keys = st.one_of(*[st.sampled_from(KEYS)] * 6,
                  st.sampled_from(["controller.lbkan", "controller.kind", "plant.start_values.mass", "run.seed",
                                   "controller.lbkan.gama", "bogus", "", " ", "run..step", "plant.start_values"]))
_pair = st.tuples(_keys, _values).map(lambda kv: f"{kv[0]}={kv[1]}")


@st.composite
def _typed_pair(draw):
    """A schema key and 1-3 values of its own type (often valid, sometimes out of range), as TOML text."""
    import json

    table, key, typed = draw(st.sampled_from(FIELDS))
    values = draw(st.lists(typed, min_size=1, max_size=3))
    try:
        text = ",".join(json.dumps(v, allow_nan=False) for v in values)
    except (TypeError, ValueError):
        text = "nan"
    return ".".join((*table, key)) + "=" + text


_sets = st.lists(st.one_of(*[_typed_pair()] * 12, *[_pair] * 6, st.text(max_size=10)), min_size=1, max_size=2)
_extra = st.fixed_dictionaries({}, optional={
    "--zip": st.just(None), "--runs": st.sampled_from(["1", "2", "3"]),
    "--controllers": st.sampled_from(["lbkan", "lbkan,lqr", "lbdnn,lblstm", "lqr"]),
    "--max-runs": st.sampled_from(["1", "100", "100000", "100000"]), "--seed": st.sampled_from(["0", "5"]),
})


@settings(max_examples=SWEEP_EXAMPLES, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
@given(sets=_sets, extra=_extra)
@example(sets=["controller.lbkan.gamma=2,4.2", "run.step=0.001,0.002"], extra={"--runs": "2"})
def test_sweep_set_strings_plan_or_give_one_line(sets, extra):
    import contextlib
    import io

    from cosim.cli import main

    argv = ["sweep", "--dry-run", "--duration", "0.01"]
    for text in sets:
        argv.append(f"--set={text}")            # "=" form: a value starting with "-" stays the value
    for flag, value in extra.items():
        argv += [flag] if value is None else [flag, value]
    err, out = io.StringIO(), io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(out):
        try:
            code = main(argv)
        except SystemExit as exc:               # argparse's own errors
            code = exc.code
    lines = [ln for ln in err.getvalue().splitlines() if not ln.startswith("lbkan-fmu: warning:")
             and not ln.startswith("lbkan-fmu: planning the sweep:")]
    context = f"argv {argv}\nstderr:\n{err.getvalue()}"
    if os.environ.get("LBKAN_PROPERTY_LOG"):
        with open(os.environ["LBKAN_PROPERTY_LOG"], "a") as log:
            log.write(f"sweep {code} {lines[-1:] if lines else ''}\n")
    assert code in (0, 2), context
    if sets == ["controller.lbkan.gamma=2,4.2", "run.step=0.001,0.002"]:     # the example: planned
        assert code == 0 and out.getvalue().startswith("8 runs planned"), context
    if code == 0:
        assert lines == [], context
    else:
        assert len(lines) == 1 and lines[0].startswith("lbkan-fmu") and "Traceback" not in lines[0], context
