"""cosim.analysis.explain: planted primitives are recovered, formulas compose and evaluate, files are written."""

from __future__ import annotations

import json
import shutil
import tomllib
from pathlib import Path

import numpy as np
import pytest
import tomli_w

from cosim.config import scenario as sc
from cosim.analysis.decomposition import node_values
from cosim.analysis.explain import explain_folder, format_explanation, write_explanation
from cosim.analysis.symbolic import evaluate_formula, fit_edge
from lbkan_fmu.errors import ConfigError
from lbkan_fmu.networks.kan import KAN

PRIMITIVES = {
    "x": lambda z: z, "x^2": lambda z: z ** 2, "x^3": lambda z: z ** 3, "sin": np.sin, "tanh": np.tanh,
    "exp": np.exp, "sigmoid": lambda z: 1 / (1 + np.exp(-z)), "gauss": lambda z: np.exp(-z ** 2), "|x|": np.abs,
}
#: tanh and sigmoid are one family (σ(z) = (1 + tanh(z/2))/2): either name is a recovery
SAME = {"tanh": {"tanh", "sigmoid"}, "sigmoid": {"tanh", "sigmoid"}}

WIDTHS = (2, 3, 1)
RANGES = ((-2.0, 2.0), (-3.0, 3.0))
#: (l, j, i) → (primitive, a, b, c, d): φ(η) = a·g(b·η + c) + d, planted on the B-spline basis
PLANTED = {
    (0, 0, 0): ("sin", 1.0, 1.5, 0.0, 0.0),
    (0, 0, 1): ("x^2", 0.3, 1.0, 0.0, 0.0),
    (0, 1, 0): ("tanh", 1.0, 1.5, 0.0, 0.0),
    (0, 1, 1): ("gauss", 1.0, 1.0, 0.0, 0.0),
    (0, 2, 0): ("x", 0.5, 1.0, 0.0, 0.0),
    (0, 2, 1): ("exp", 0.5, 0.5, 0.0, 0.0),
    (1, 0, 0): ("x", 1.0, 1.0, 0.0, 0.0),
    (1, 0, 1): ("sin", 1.0, 1.0, 0.0, 0.0),
    (1, 0, 2): ("x^2", 0.2, 1.0, 0.0, 0.0),
}


def primitive(spec, z):
    name, a, b, c, d = spec
    return a * PRIMITIVES[name](b * z + c) + d


def set_edge(kan: KAN, theta: np.ndarray, l: int, j: int, i: int, row: np.ndarray) -> None:
    """Write ``θ_{l,j,i}`` (M+1 values) into the vec (column-stacked) parameter vector."""
    start, n_out, m1 = kan.layer_slices()[l].start, kan.widths[l + 1], kan.n_basis + 1
    theta[start + (i * m1 + np.arange(m1)) * n_out + j] = row


def plant(kan: KAN, planted: dict, theta=None) -> np.ndarray:
    """θ with every planted edge the least-squares fit, on the SiLU + B-spline features, of its primitive."""
    theta = np.zeros(kan.num_params) if theta is None else theta
    m1 = kan.n_basis + 1
    for (l, j, i), spec in planted.items():
        eta = np.linspace(*kan.grid_ranges[l], 400)
        F = kan.features(eta, l)[0].reshape(eta.size, m1)
        row = np.linalg.lstsq(F, primitive(spec, eta), rcond=None)[0]
        set_edge(kan, theta, l, j, i, row)
    return theta


def true_f(X, planted=PLANTED):
    h = [primitive(planted[(0, j, 0)], X[:, 0]) + primitive(planted[(0, j, 1)], X[:, 1]) for j in range(3)]
    return sum(primitive(planted[(1, 0, i)], h[i]) for i in range(3))[:, None]


def write_folder(folder: Path, kan: KAN, theta: np.ndarray, f=None, samples: int = 1500) -> Path:
    """A run folder as ``lbkan-fmu run`` writes it, around a given network: states uniform in the box."""
    folder.mkdir(parents=True)
    data = tomllib.loads(sc.dumps(sc.Scenario()))
    data["controller"]["lbkan"].update(widths=list(kan.widths), grid_ranges=[list(r) for r in kan.grid_ranges])
    (folder / "scenario.toml").write_text(tomli_w.dumps(data))
    X = np.random.default_rng(1).uniform(-2, 2, size=(samples, kan.widths[0]))
    values = node_values(kan, theta, X)
    lo = np.concatenate([v.min(axis=0) for v in values[:-1]])
    hi = np.concatenate([v.max(axis=0) for v in values[:-1]])
    np.savez(folder / "snapshots.npz", t=np.array([0.0, 15.0]), theta=np.stack([0 * theta, theta]),
             eta_min=np.stack([lo, lo]), eta_max=np.stack([hi, hi]))
    ts = dict(t=np.linspace(0, 15, samples), x=X, xd=X, u=0 * X, e=0 * X, phi_hat=values[-1],
              theta_norm=np.full(samples, np.linalg.norm(theta)))
    if f is not None:
        ts["f"] = f(X)
    np.savez(folder / "timeseries.npz", **ts)
    (folder / "summary.json").write_text(json.dumps({"controller": "lbkan", "seed": 7, "status": "truncated",
                                                     "rms_f": 0.0}))
    return folder


@pytest.fixture(scope="module")
def planted(tmp_path_factory):
    kan = KAN(WIDTHS, 5, 3, RANGES)
    theta = plant(kan, PLANTED)
    folder = write_folder(tmp_path_factory.mktemp("explain") / "planted", kan, theta, true_f)
    return folder, kan, theta, explain_folder(folder)


def test_planted_primitives_are_recovered(planted):
    _, _, _, result = planted
    assert result["counts"] == {"edges": 9, "pruned": 0, "fit": 9, "spline": 0, "constant": 0}
    for e in result["edges"]:
        name = PLANTED[(e["l"], e["j"], e["i"])][0]
        assert e["best"]["name"] in SAME.get(name, {name}), (e["label"], e["best"]["name"], e["fits"])
        assert e["best"]["r2"] > 0.99
        assert e["use"]["compact"] == "fit" and not e["pruned"]


def test_planted_parameters(planted):
    """Where the parametrisation is unique, the fitted a, b, c, d are the planted ones."""
    _, _, _, result = planted
    by_key = {(e["l"], e["j"], e["i"]): e["best"] for e in result["edges"]}
    sin = by_key[(0, 0, 0)]                 # sin(1.5 η)
    assert abs(sin["a"]) == pytest.approx(1.0, abs=0.01) and abs(sin["b"]) == pytest.approx(1.5, abs=0.01)
    sq = by_key[(0, 0, 1)]                  # 0.3 η²
    assert (sq["a"], sq["b"], sq["c"], sq["d"]) == pytest.approx((0.3, 1.0, 0.0, 0.0), abs=1e-6)
    lin = by_key[(0, 2, 0)]                 # 0.5 η
    assert lin["a"] * lin["b"] == pytest.approx(0.5, abs=1e-9)
    ex = by_key[(0, 2, 1)]                  # 0.5 exp(0.5 η)
    assert ex["b"] == pytest.approx(0.5, abs=0.01) and ex["a"] * np.exp(ex["c"]) == pytest.approx(0.5, abs=0.01)


def test_planted_formula_is_accurate(planted):
    folder, kan, theta, result = planted
    (out,) = result["outputs"]
    assert out["complete"] and "S" not in out["compact"]["formula"]
    err = result["errors"]
    assert err["compact"]["rms_vs_learned"] < 0.02
    assert err["compact"]["rms_vs_f"] < 0.02
    assert err["learned_vs_f"] < 0.02                      # the planted network itself is close to f
    # the printed formula, evaluated here independently, gives the same numbers
    X = np.load(folder / "timeseries.npz")["x"]
    y = evaluate_formula(out["compact"]["formula"], X)
    assert np.sqrt(np.mean((y - true_f(X)[:, 0]) ** 2)) == pytest.approx(out["compact"]["rms_vs_f"], rel=1e-9)
    assert "sin(1.5*x1)" in out["compact"]["formula"] and "0.3*x2**2" in out["compact"]["formula"]


def test_layerwise_formula_composes_to_the_full_one(planted):
    folder, kan, theta, result = planted
    X = np.load(folder / "timeseries.npz")["x"][:200]
    env = {f"x{i + 1}": X[:, i] for i in range(X.shape[1])}
    for node in result["layers"]:             # h2_1 … h2_3, then y1, each in terms of the layer below
        cols = np.column_stack(list(env.values()))
        names = list(env)
        expr = node["expr"]
        for k, name in enumerate(names):     # evaluate_formula names its inputs x1 …; rename ours to them
            expr = expr.replace(name, f"__v{k}")
        for k in range(len(names)):
            expr = expr.replace(f"__v{k}", f"x{k + 1}")
        env[node["node"]] = evaluate_formula(expr, cols)
    full = evaluate_formula(result["outputs"][0]["compact"]["formula"], X)
    # equal up to the printed precision (4 significant digits, rounded at different places)
    np.testing.assert_allclose(env["y1"], full, rtol=0, atol=2e-3 * np.abs(full).max())


def test_small_edges_are_pruned_and_others_kept_as_splines(tmp_path):
    kan = KAN(WIDTHS, 5, 3, RANGES)
    spec = dict(PLANTED)
    spec[(0, 2, 1)] = ("sin", 1e-4, 1.0, 0.0, 0.3)            # negligible variation around 0.3
    theta = plant(kan, spec)
    # an edge no single primitive describes: sin(3η) + 0.5 η² on the basis
    eta = np.linspace(*RANGES[1], 400)
    F = kan.features(eta, 1)[0].reshape(eta.size, kan.n_basis + 1)
    set_edge(kan, theta, 1, 0, 0, np.linalg.lstsq(F, np.sin(3 * eta) + 0.5 * eta ** 2, rcond=None)[0])
    folder = write_folder(tmp_path / "mixed", kan, theta)
    result = explain_folder(folder, r2_threshold=0.99, prune=0.02)
    by_key = {(e["l"], e["j"], e["i"]): e for e in result["edges"]}
    small = by_key[(0, 2, 1)]
    assert small["pruned"] and small["use"]["compact"] == "const"
    assert small["mean"] == pytest.approx(0.3, abs=1e-3)
    wiggly = by_key[(1, 0, 0)]
    assert wiggly["best"]["r2"] < 0.99 and wiggly["use"]["compact"] == "spline"
    (out,) = result["outputs"]
    assert not out["complete"] and out["spline_edges"] == ["φ_{2,1,1}"]
    assert "S2_1_1(" in out["compact"]["formula"] and "S2_1_1" not in out["symbolic"]["formula"]
    assert result["errors"]["compact"]["rms_vs_learned"] < 0.02      # the spline is kept exactly
    assert result["errors"]["compact"]["rms_vs_f"] is None            # no f recorded
    ranking = [tuple(k) for k in result["ranking"]]
    assert ranking[-1] == (0, 2, 1)                                   # the smallest edge is last


def test_fit_edge_library():
    eta = np.linspace(-3, 1, 200)
    fits = {f["name"]: f for f in fit_edge(eta, 2.0 * np.tanh(0.8 * eta - 0.4) + 1.0)}
    assert set(fits) == {"const", "x", "x^2", "|x|", "x^3", "exp", "sin", "tanh", "sigmoid", "gauss"}
    t = fits["tanh"]
    assert t["r2"] > 1 - 1e-10
    assert (t["a"], t["b"], t["c"], t["d"]) == pytest.approx((2.0, 0.8, -0.4, 1.0), abs=1e-5)
    assert fits["sigmoid"]["r2"] > 1 - 1e-10
    assert fits["const"]["r2"] == 0.0
    flat = {f["name"]: f for f in fit_edge(eta, np.full(200, 0.25))}
    assert flat["const"]["r2"] == 1.0 and flat["const"]["d"] == 0.25


def test_written_files(planted, tmp_path):
    _, _, _, result = planted
    json_path, md_path = write_explanation(result, tmp_path / "out")
    assert (json_path.name, md_path.name) == ("explain.json", "explain.md")
    doc = json.loads(json_path.read_text(encoding="utf-8"))
    assert doc["outputs"][0]["compact"]["formula"] == result["outputs"][0]["compact"]["formula"]
    assert len(doc["edges"]) == 9 and doc["errors"]["compact"]["rms_vs_f"] < 0.02
    md = md_path.read_text(encoding="utf-8")
    assert md.startswith("# Explanation of the learned Lb-KAN")
    assert "## Compact formula, layer by layer" in md and result["outputs"][0]["compact"]["formula"] in md
    assert "| φ_{1,1,1} |" in md
    text = format_explanation(result)
    assert "top 9 edges by magnitude" in text and "y1 = " in text and "compact formula vs learned Φ̂" in text


def test_explain_a_real_run(tmp_path):
    from cosim.run.runner import execute, write_results

    s = sc.Scenario().replace(run__duration=2.0, run__steady_from=1.0)
    summary, rec, _, _ = execute(s, 0)
    write_results(tmp_path / "run", s, summary, rec)
    result = explain_folder(tmp_path / "run")
    c = result["counts"]
    assert c["edges"] == 64 and c["fit"] + c["spline"] + c["constant"] == 64
    assert len(result["outputs"]) == 4 and result["has_f"]
    for mode in ("compact", "symbolic"):
        assert np.isfinite(result["errors"][mode]["rms_vs_learned"])
        assert np.isfinite(result["errors"][mode]["rms_vs_f"])
    assert result["errors"]["steady"]["samples"] > 0
    json.dumps(json.loads(write_explanation(result, tmp_path / "run")[0].read_text()))


def test_explain_errors(planted, tmp_path):
    folder, *_ = planted
    with pytest.raises(ConfigError, match="no such folder"):
        explain_folder(tmp_path / "nowhere")
    bare = tmp_path / "bare"
    shutil.copytree(folder, bare, ignore=shutil.ignore_patterns("timeseries.npz", "explain.*"))
    with pytest.raises(ConfigError, match=r"bare: no timeseries\.npz \(is this a run folder\?\)"):
        explain_folder(bare)
    no_snap = tmp_path / "no_snap"
    shutil.copytree(folder, no_snap, ignore=shutil.ignore_patterns("snapshots.npz"))
    with pytest.raises(ConfigError, match=r"no_snap: no snapshots\.npz"):
        explain_folder(no_snap)
    other = tmp_path / "other"
    shutil.copytree(folder, other)
    (other / "summary.json").write_text(json.dumps({"controller": "lqr", "seed": 0, "status": "truncated"}))
    with pytest.raises(ConfigError, match=r"controller is 'lqr'"):
        explain_folder(other)
    with pytest.raises(ConfigError, match="prune"):
        explain_folder(folder, prune=1.5)
