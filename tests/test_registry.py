"""The registry of controller kinds (lbkan_fmu/registry.py) is the only source of the kinds.

- its parts agree with what they stand for: the kernel integers with the network descriptions and
  the compiled step, the tables with ``ControllerConfig``, the roles with the builders;
- a kind added to it (monkeypatched) appears in the loader, the CLI's choices and help, compare's
  defaults, the labels and the builder, with nothing else edited;
- no module outside it compares a value with a kind-name literal (the AST of every module; tables
  keyed by name, such as the paper's Table I rows or the plot colours, are data, not dispatch).
"""

from __future__ import annotations

import argparse
import ast
import dataclasses
from pathlib import Path

import pytest

from cosim.config import scenario as sc
from lbkan_fmu import registry
from lbkan_fmu.errors import ConfigError

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("lbkan_fmu", "plants", "fmus", "cosim")
REGISTRY = ROOT / "lbkan_fmu" / "registry.py"
#: Kind names that are also other things' values (a plant kind, an initial-state source): a comparison
#: with one is about the controller only when the other side names it (``scen.controller.kind``).
SHARED = {"fmu": "[plant] kind and x0 = \"fmu\"", "none": "feedforward and other options spell none"}


# -- the parts agree ---------------------------------------------------------------------------------

def test_kernel_integers_are_the_networks_and_the_steps():
    from lbkan_fmu import lyapunov
    from lbkan_fmu.networks import base
    from cosim.run.build import build_network

    nets = [registry.get(k) for k in registry.networks()]
    assert len({k.kernel for k in nets}) == len(nets) and None not in {k.kernel for k in nets}
    for k in nets:                          # the description a kind builds carries the kind's integer
        assert build_network(sc.Scenario(), k.name)[0].kind == k.kernel
    for name in ("KIND_KAN", "KIND_DNN", "KIND_LSTM"):     # one definition, seen by the compiled step
        assert getattr(base, name) is getattr(registry, name) is getattr(lyapunov, name)
    assert {k.kernel for k in registry.KINDS if k.role != registry.NETWORK} == {None}


def test_tables_are_the_controller_config_fields_and_every_role_has_a_builder():
    from cosim.run.build import BUILDERS

    ctrl = sc.ControllerConfig()
    tables = {f.name for f in dataclasses.fields(ctrl) if dataclasses.is_dataclass(getattr(ctrl, f.name))}
    assert tables == set(registry.tables())
    assert {k.role for k in registry.KINDS} <= set(BUILDERS)
    assert all(k.network and k.architecture for k in registry.KINDS if k.role == registry.NETWORK)


def test_the_exporter_covers_what_the_registry_says():
    from fmus.export.spec import NETWORK_NAMES, NETWORK_SOURCES

    assert sorted(NETWORK_NAMES.values()) == sorted(registry.exportable())
    assert all((ROOT / "fmus" / "export" / "c" / source).is_file() for source in NETWORK_SOURCES.values())
    assert registry.by_kernel(registry.KIND_LSTM).name in registry.exportable()


# -- a new kind appears everywhere -------------------------------------------------------------------

HOLD = registry.ControllerKind("hold", "Hold", registry.CONSTANT, default=True)
NET = dataclasses.replace(registry.get(registry.KAN), name="lbkan2", label="Lb-KAN 2", default=False)


@pytest.fixture
def with_fake_kinds(monkeypatch):
    monkeypatch.setattr(registry, "KINDS", (*registry.KINDS, HOLD, NET))


def _subparser(parser: argparse.ArgumentParser, name: str) -> argparse.ArgumentParser:
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return sub.choices[name]


def _option(parser: argparse.ArgumentParser, flag: str) -> argparse.Action:
    return next(a for a in parser._actions if flag in a.option_strings)


def test_a_new_kind_is_in_the_loader(with_fake_kinds):
    scen = sc.from_dict({"controller": {"kind": "hold", "u_const": [0.5]}}, source="s.toml")
    assert scen.controller.kind == "hold"
    with pytest.raises(ConfigError, match=r"s.toml: controller.kind: expected one of lbkan, .*, hold, lbkan2, "
                                          r"got 'nope'"):
        sc.from_dict({"controller": {"kind": "nope"}}, source="s.toml")


def test_a_new_kind_is_in_the_cli_choices_and_help(with_fake_kinds, capsys):
    from cosim import cli
    from cosim.cli.parser import _controller_list

    assert _controller_list("lbkan,hold") == ["lbkan", "hold"]
    with pytest.raises(argparse.ArgumentTypeError, match="valid: lbkan, lbdnn, lblstm, lqr, lqi, pid, place, gain_scheduled, hinf, mrac, computed_torque, pd_ff, none, fmu, hold, lbkan2"):
        _controller_list("nope")
    parser = cli.build_parser()
    assert "lbkan2" in _option(_subparser(parser, "init-search"), "--controller").choices
    export = _subparser(_subparser(parser, "fmu"), "export")
    assert "lbkan2" in _option(export, "--controller").choices           # it has the KAN's C source
    assert "hold" not in _option(export, "--controller").choices
    help_text = _option(_subparser(parser, "compare"), "--controllers").help
    assert "hold" in help_text and "default lbkan,lbdnn,lblstm,lqr,hold;" in help_text


def test_a_new_kind_is_built_labelled_and_compared_by_default(with_fake_kinds):
    import numpy as np

    from cosim.run.build import build_controller
    from cosim.storage.run_folder import label
    from cosim.studies.compare import aggregate, batch_kinds

    scen = sc.from_dict({"controller": {"kind": "hold", "u_const": [0.5]}})
    ctrl = build_controller(scen, np.random.default_rng(0))
    assert type(ctrl).__name__ == "ConstantInput"
    assert "hold" in batch_kinds(scen, None) and label("hold") == "Hold"
    kinds = ("lbkan", "hold", "lbkan2")
    rows = [{"controller": k, "status": "truncated", "rms_f": 1.0 + i, "rms_e": 1.0, "rms_e_ss": 1.0,
             "rms_f_ss": 1.0} for i, k in enumerate(kinds)]
    assert list(aggregate(kinds, rows)[1]) == ["lbkan2"]        # "hold" estimates nothing: no "% lower" line


# -- nothing else spells a kind ----------------------------------------------------------------------

def _strings(node) -> list[str]:
    if isinstance(node, ast.Constant) and isinstance(node.value, str):
        return [node.value]
    if isinstance(node, (ast.Tuple, ast.List, ast.Set)):
        return [s for elt in node.elts for s in _strings(elt)]
    return []


def kind_comparisons(source: str, names) -> list[tuple[int, str]]:
    """``(line, text)`` of each comparison (or ``case``) of a value with a kind-name literal."""
    found = []
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Compare):
            operands = [node.left, *node.comparators]
            for i, operand in enumerate(operands):
                others = " ".join(ast.unparse(o) for j, o in enumerate(operands) if j != i)
                for s in _strings(operand):
                    if s in names and (s not in SHARED or "controller" in others or "ctrl" in others):
                        found.append((node.lineno, ast.unparse(node)))
        elif isinstance(node, ast.MatchValue) and _strings(node.value) and set(_strings(node.value)) & set(names):
            found.append((node.lineno, ast.unparse(node)))
    return found


@pytest.mark.parametrize("code, flagged", [
    ('kind == "lbkan"', True),
    ('kind in ("lbkan", "lbdnn")', True),
    ('"lqr" != c.kind', True),
    ('scen.controller.kind == "fmu"', True),
    ('scenario.controller.kind not in ("none", "lqr")', True),
    ('scenario.plant.kind == "fmu"', False),
    ('x0 in ("draw", "fmu")', False),
    ('kind == registry.KAN', False),
    ('match kind:\n    case "lblstm":\n        pass', True),
])
def test_the_check_itself(code, flagged):
    assert bool(kind_comparisons(code, registry.names())) is flagged


def test_no_module_outside_the_registry_compares_with_a_kind_name():
    bad = []
    for pkg in PACKAGES:
        for path in sorted((ROOT / pkg).rglob("*.py")):
            if path == REGISTRY or "__pycache__" in path.parts:
                continue
            for line, text in kind_comparisons(path.read_text(encoding="utf-8"), registry.names()):
                bad.append(f"{path.relative_to(ROOT)}:{line}: {text}")
    assert not bad, "kind names compared outside lbkan_fmu/registry.py (ask the registry):\n" + "\n".join(bad)
