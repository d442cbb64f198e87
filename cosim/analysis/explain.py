"""Symbolic read-out of a learned Lb-KAN: a primitive per edge, and a compact formula per output.

``explain_folder(folder)`` takes the final ``θ̂`` of an Lb-KAN run folder
(the last row of ``snapshots.npz``) and

1. fits every edge ``φ_{l,j,i}`` with ``a·g(b·η + c) + d`` for ``g`` in
   :data:`cosim.analysis.symbolic.LIBRARY` (:func:`cosim.analysis.symbolic.fit_edge`: least
   squares, variable projection for ``(a, d)``) on a uniform grid of
   :data:`FIT_POINTS` inputs over the range that edge saw: the recorded
   running ``[eta_min, eta_max]`` joined with the range its input takes on
   the run's recorded states under the final ``θ̂`` (so that the formula is
   never evaluated outside what was fitted);
2. picks per edge the candidate :func:`cosim.analysis.symbolic.choose` reports for
   ``r2_threshold``: among those whose ``R²`` reaches it, the best trade of
   fit and simplicity, and, when none reaches it, the highest ``R²``;
3. measures each edge's *magnitude* (std of ``φ`` over its range, as in
   :mod:`cosim.analysis.decomposition`), ranks the edges by it, and prunes the edges
   below ``prune`` × the largest magnitude in their layer: a pruned edge is
   replaced by its mean value, a constant;
4. composes (:func:`cosim.analysis.symbolic.compose`), for each output ``Φ̂_j``, the
   *compact formula* through the layers: pruned edges as constants, edges
   whose fit passes the threshold as their primitive, the others kept as
   their spline (written ``S<l>_<j>_<i>(…)``, paper indices); linear edges
   are folded into the affine argument of the next primitive and constants
   are summed.  The formula is a Python/NumPy expression in ``x1 … xn``; it
   is also given layer by layer (``h<l>_<k>`` the k-th input of layer l,
   paper indices).  A *symbolic* variant uses every unpruned edge's best
   primitive whatever its R² (no splines left);
5. evaluates the formulas **as printed** (4 significant digits) on the
   run's recorded states ``x`` of ``timeseries.npz`` and reports their RMS
   error against the learned network (``kan.forward(x, θ̂_final)``) and
   against the true drift ``f`` (when recorded), beside the learned
   network's own error against ``f`` on the same states.

The output: :func:`write_explanation` writes the result as ``explain.json``
and ``explain.md`` (:func:`markdown`); :func:`format_explanation` is the
summary printed on the terminal.  The fitting and the formulas themselves
are :mod:`cosim.analysis.symbolic`.

Indices: ``l, j, i`` in the result are 0-based as in
:meth:`lbkan_fmu.networks.kan.KAN.edge_function`; the ``label`` (``φ_{1,2,3}``) and
the names inside formulas are the paper's 1-based ones.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from cosim.analysis.decomposition import kan_run, node_offsets, node_values
from cosim.storage.names import EXPLAIN_JSON, EXPLAIN_MD, SNAPSHOTS, SUMMARY, TIMESERIES, make_dir, write_json
from cosim.storage.run_folder import read_json, read_npz, scenario_values
from cosim.analysis.symbolic import LIBRARY, choose, compose, evaluate_formula, fit_edge, fit_text
from cosim.analysis.zeta_names import input_names
from lbkan_fmu.errors import ConfigError

FIT_POINTS = 200


# --------------------------------------------------------------------------- a run folder
def _rms(a, b) -> float:
    d = np.asarray(a) - np.asarray(b)
    return float(np.sqrt(np.mean(np.sum(d * d, axis=-1)))) if d.size else float("nan")


def _label(l, j, i) -> str:
    return f"φ_{{{l + 1},{j + 1},{i + 1}}}"


def explain_folder(folder, r2_threshold: float = 0.99, prune: float = 0.02, snapshot: int = -1) -> dict:
    """Explain the learned KAN of an Lb-KAN run folder (see the module docstring).

    ``snapshot`` selects the row of ``snapshots.npz`` (default the last, the
    final θ̂).  Returns a JSON-ready dict: ``edges`` (per edge its range,
    magnitude, best fit and R², whether pruned and how the formula uses it),
    ``ranking`` (edges by magnitude), ``layers`` (the compact formula layer
    by layer), ``outputs`` (per output the compact and the symbolic formula
    in ``x1 … xn`` and their RMS errors) and ``errors`` (the same over all
    outputs, with the learned network's own error against f).
    """
    folder = Path(folder)
    if not 0.0 <= prune < 1.0:
        raise ConfigError(f"prune must be in [0, 1), got {prune}")
    if not 0.0 < r2_threshold <= 1.0:
        raise ConfigError(f"r2_threshold must be in (0, 1], got {r2_threshold}")
    kan, snaps = kan_run(folder)
    ts = read_npz(folder / TIMESERIES, ("t", "x"))
    X = np.asarray(ts["x"], dtype=float)
    if X.ndim != 2 or X.shape[1] != kan.widths[0]:
        raise ConfigError(f"{folder / TIMESERIES}: x has shape {X.shape}, expected (R, {kan.widths[0]})")
    valid = np.all(np.isfinite(X), axis=1)
    X = X[valid]
    k = snapshot if snapshot >= 0 else snaps["t"].shape[0] + snapshot
    if not 0 <= k < snaps["t"].shape[0]:
        raise ConfigError(f"{folder / SNAPSHOTS}: no snapshot {snapshot} (it has {snaps['t'].shape[0]})")
    theta = snaps["theta"][k]
    values = node_values(kan, theta, X) if X.size else None
    phi_learned = values[-1] if values is not None else np.empty((0, kan.widths[-1]))

    # fit ranges: the recorded running range joined with the inputs under the final θ̂ on the recorded states
    emin, emax = snaps["eta_min"][k].astype(float).copy(), snaps["eta_max"][k].astype(float).copy()
    offsets = node_offsets(kan)
    for l in range(kan.n_layers):
        for i in range(kan.widths[l]):
            n = offsets[l] + i
            lo, hi = emin[n], emax[n]
            seen = np.isfinite(lo) and np.isfinite(hi) and lo <= hi
            if values is not None and values[l].shape[0]:
                vlo, vhi = float(values[l][:, i].min()), float(values[l][:, i].max())
                lo, hi = (min(lo, vlo), max(hi, vhi)) if seen else (vlo, vhi)
            elif not seen:
                lo, hi = kan.grid_ranges[l]
            emin[n], emax[n] = lo, hi

    edges = []
    for l in range(kan.n_layers):
        layer = []
        for j in range(kan.widths[l + 1]):
            for i in range(kan.widths[l]):
                lo, hi = emin[offsets[l] + i], emax[offsets[l] + i]
                eta = np.linspace(lo, hi, FIT_POINTS)
                phi = kan.edge_function(theta, l, j, i, eta)
                fits = fit_edge(eta, phi)
                best = choose(fits, r2_threshold)
                layer.append({"l": l, "j": j, "i": i, "label": _label(l, j, i), "range": [float(lo), float(hi)],
                              "magnitude": float(np.std(phi)), "mean": float(np.mean(phi)),
                              "max_abs": float(np.max(np.abs(phi))),
                              "best": {**best, "expr": fit_text(best, "η")},
                              "fits": {f["name"]: f["r2"] for f in fits}})
        top = max(e["magnitude"] for e in layer)
        for e in layer:
            e["magnitude_rel"] = e["magnitude"] / top if top > 0 else 0.0
            e["pruned"] = e["magnitude_rel"] < prune or top == 0
            e["passes"] = e["best"]["r2"] >= r2_threshold
            flat = e["best"]["name"] == "const" and e["passes"]
            e["use"] = {"compact": "const" if e["pruned"] or flat else ("fit" if e["passes"] else "spline"),
                        "symbolic": "const" if e["pruned"] or flat else "fit"}
        edges += layer

    compact = compose(kan, edges, "compact")
    symbolic = compose(kan, edges, "symbolic")
    layerwise = compose(kan, edges, "compact", layerwise=True)
    f_true = ts.get("f")
    has_f = f_true is not None and f_true.shape == (ts["x"].shape[0], kan.widths[-1]) and bool(np.any(f_true))
    if has_f:
        f_true = np.asarray(f_true, dtype=float)[valid]

    outputs = []
    pred = {"compact": [], "symbolic": []}
    for j in range(kan.widths[-1]):
        entry = {"name": f"y{j + 1}", "symbol": f"Φ̂_{j + 1}"}
        for mode, nodes in (("compact", compact), ("symbolic", symbolic)):
            formula = nodes[-1][j].text()
            y = evaluate_formula(formula, X, kan, theta) if X.size else np.empty(0)
            pred[mode].append(y)
            entry[mode] = {"formula": formula, "chars": len(formula),
                           "rms_vs_learned": _rms(y[:, None], phi_learned[:, j:j + 1]),
                           "rms_vs_f": _rms(y[:, None], f_true[:, j:j + 1]) if has_f else None}
        entry["spline_edges"] = [e["label"] for e in edges if e["use"]["compact"] == "spline"
                                 and _feeds(kan, edges, e, j)]
        entry["complete"] = not entry["spline_edges"]
        outputs.append(entry)

    summary_path = folder / SUMMARY
    summary = read_json(summary_path) if summary_path.is_file() else {}
    P = {mode: np.column_stack(pred[mode]) if X.size else np.empty((0, kan.widths[-1])) for mode in pred}

    def error_set(mask):
        out = {mode: {"rms_vs_learned": _rms(P[mode][mask], phi_learned[mask]),
                      "rms_vs_f": _rms(P[mode][mask], f_true[mask]) if has_f else None} for mode in P}
        out["learned_vs_f"] = _rms(phi_learned[mask], f_true[mask]) if has_f else None
        out["learned_norm"] = _rms(phi_learned[mask], np.zeros_like(phi_learned[mask]))
        return out

    errors = error_set(slice(None))
    errors["recorded_rms_f"] = summary.get("rms_f")
    sv = scenario_values(folder)
    t_rec = np.asarray(ts["t"], dtype=float)[valid]
    steady_from = sv.get("steady_from")
    t_start = (sv.get("t0") or 0.0) + steady_from if steady_from is not None else None
    mask = t_rec >= t_start - 1e-9 if t_start is not None else np.zeros(t_rec.shape, bool)
    errors["steady"] = ({"from": float(t_start), "samples": int(mask.sum()), **error_set(mask),
                         "recorded_rms_f_ss": summary.get("rms_f_ss")} if mask.any() and X.size else None)
    # the last 1 % of the record up to the snapshot: where an online-adapted θ̂ is expected to fit f
    before = np.flatnonzero(t_rec <= float(snaps["t"][k]) + 1e-9)
    if before.size:
        n_recent = max(10, round(0.01 * t_rec.size))
        recent = np.zeros(t_rec.shape, bool)
        recent[before[-n_recent:]] = True
        errors["recent"] = {"from": float(t_rec[recent][0]), "to": float(t_rec[recent][-1]),
                            "samples": int(recent.sum()), **error_set(recent)}
    else:
        errors["recent"] = None

    layers = []
    for l in range(1, kan.n_layers + 1):
        for j, node in enumerate(layerwise[l]):
            name = f"y{j + 1}" if l == kan.n_layers else f"h{l + 1}_{j + 1}"
            layers.append({"layer": l, "node": name, "expr": node.text()})

    ranking = sorted(range(len(edges)), key=lambda n: -edges[n]["magnitude"])
    counts = {"edges": len(edges), "pruned": sum(e["pruned"] for e in edges),
              "fit": sum(e["use"]["compact"] == "fit" for e in edges),
              "spline": sum(e["use"]["compact"] == "spline" for e in edges)}
    counts["constant"] = sum(e["use"]["compact"] == "const" for e in edges)
    return {
        "folder": str(folder), "controller": "lbkan", "seed": summary.get("seed"),
        "snapshot": int(k), "t": float(snaps["t"][k]), "theta_norm": float(np.linalg.norm(theta)),
        "widths": list(kan.widths), "grid_size": kan.grid_size, "spline_order": kan.spline_order,
        "grid_ranges": [list(r) for r in kan.grid_ranges],
        "r2_threshold": r2_threshold, "prune": prune, "library": list(LIBRARY), "samples": int(X.shape[0]),
        "has_f": bool(has_f), "counts": counts, "edges": edges,
        "ranking": [[edges[n]["l"], edges[n]["j"], edges[n]["i"]] for n in ranking],
        "layers": layers, "outputs": outputs, "errors": errors,
        "inputs": input_names(folder, kan.widths[0]),
    }


def _feeds(kan, edges, edge, j_out) -> bool:
    """Whether ``edge`` lies on a path to output ``j_out`` through unpruned edges (all edges do, in a dense KAN)."""
    reach = {j_out}
    for l in range(kan.n_layers - 1, edge["l"], -1):
        reach = {e["i"] for e in edges if e["l"] == l and e["j"] in reach and e["use"]["compact"] != "const"}
    return edge["j"] in reach


# --------------------------------------------------------------------------- output
def _e(v) -> str:
    return "n/a" if v is None or not math.isfinite(v) else f"{v:.4g}"


def write_explanation(result: dict, folder) -> tuple[Path, Path]:
    """Write ``explain.json`` and ``explain.md`` into ``folder``; return their paths."""
    folder = make_dir(folder)
    json_path, md_path = write_json(folder / EXPLAIN_JSON, result, ensure_ascii=False), folder / EXPLAIN_MD
    md_path.write_text(markdown(result), encoding="utf-8")
    return json_path, md_path


def _header(result: dict) -> list[str]:
    c = result["counts"]
    seed = f", seed {result['seed']}" if result.get("seed") is not None else ""
    return [f"Lb-KAN {result['widths']}{seed}: θ̂ at t = {result['t']:.6g} s (‖θ̂‖ = {result['theta_norm']:.3g}), "
            f"{result['samples']} recorded states",
            f"{c['edges']} edges: {c['fit']} fitted (R² ≥ {result['r2_threshold']:g}), {c['constant']} constant "
            f"({c['pruned']} pruned below {result['prune']:g} × the layer's largest magnitude), "
            f"{c['spline']} kept as splines"] + _inputs_line(result)


def _inputs_line(result: dict) -> list[str]:
    """``inputs: x1 = q1, x2 = q2, x3 = q̇1 …`` when the network's inputs have names (the second-order law's ζ)."""
    names = result.get("inputs") or []
    if all(name == f"x{i + 1}" for i, name in enumerate(names)):
        return []
    return ["inputs (ζ): " + ", ".join(f"x{i + 1} = {name}" for i, name in enumerate(names))]


def _error_table(result: dict) -> tuple[list[str], list[list[str]]]:
    """Header and rows of the error table: one column per window of the record."""
    e = result["errors"]
    cols = [("all", e, e.get("recorded_rms_f"), f"all ({result['samples']})")]
    if e.get("steady"):
        st = e["steady"]
        cols.append(("steady", st, st.get("recorded_rms_f_ss"), f"t ≥ {st['from']:g} s ({st['samples']})"))
    if e.get("recent"):
        r = e["recent"]
        cols.append(("recent", r, None, f"{r['from']:g}–{r['to']:g} s ({r['samples']})"))
    head = ["RMS on the recorded states"] + [c[3] for c in cols]
    rows = [["compact formula vs learned Φ̂"] + [_e(c[1]["compact"]["rms_vs_learned"]) for c in cols],
            ["compact formula vs true f"] + [_e(c[1]["compact"]["rms_vs_f"]) for c in cols],
            ["symbolic formula vs learned Φ̂"] + [_e(c[1]["symbolic"]["rms_vs_learned"]) for c in cols],
            ["symbolic formula vs true f"] + [_e(c[1]["symbolic"]["rms_vs_f"]) for c in cols],
            ["learned Φ̂ (final θ̂) vs true f"] + [_e(c[1]["learned_vs_f"]) for c in cols],
            ["the run's rms_f (with θ̂(t))"] + [_e(c[2]) for c in cols],
            ["RMS of learned Φ̂ itself"] + [_e(c[1]["learned_norm"]) for c in cols]]
    return head, rows


ERROR_NOTES = ("learned Φ̂: the network with the snapshot's θ̂ on the recorded states; compact: the printed formula "
               "(splines kept where no primitive fits); symbolic: every unpruned edge as its best primitive. An "
               "online-adapted θ̂ fits f near the states just before the snapshot, not along the whole record.")


def _error_lines(result: dict) -> list[str]:
    head, rows = _error_table(result)
    widths = [max(len(r[k]) for r in [head, *rows]) for k in range(len(head))]
    fmt = lambda r: "  ".join(c.ljust(w) if k == 0 else c.rjust(w) for k, (c, w) in enumerate(zip(r, widths)))
    return [fmt(head)] + [fmt(r) for r in rows]


def format_explanation(result: dict, top: int = 10, width: int = 240) -> str:
    """A readable summary: the top edges, the compact formulas (layer by layer) and the errors."""
    lines = _header(result) + ["", f"top {min(top, len(result['edges']))} edges by magnitude (std of φ over its inputs):"]
    by_key = {(e["l"], e["j"], e["i"]): e for e in result["edges"]}
    for l, j, i in result["ranking"][:top]:
        e = by_key[(l, j, i)]
        use = {"fit": "", "const": "  [constant]", "spline": "  [spline kept]"}[e["use"]["compact"]]
        lines.append(f"  {e['label']:<12} {e['magnitude']:8.3g}  {e['best']['name']:<8} R² {e['best']['r2']:.4f}  "
                     f"{e['best']['expr']}{use}")
    lines += ["", "compact formula, layer by layer (x: states, h<l>_<k>: k-th input of layer l, y: outputs):"]
    for node in result["layers"]:
        text = f"  {node['node']} = {node['expr']}"
        lines.append(text if len(text) <= width else text[:width - 25] + f" … ({len(node['expr'])} chars)")
    lines += [""] + ["  " + s for s in _error_lines(result)] + ["  " + ERROR_NOTES]
    for out in result["outputs"]:
        c, s = out["compact"], out["symbolic"]
        lines.append(f"  {out['name']}: compact {_e(c['rms_vs_learned'])} / {_e(c['rms_vs_f'])}, "
                     f"symbolic {_e(s['rms_vs_learned'])} / {_e(s['rms_vs_f'])} (vs learned / vs f)"
                     + ("" if out["complete"] else f"; splines kept: {', '.join(out['spline_edges'])}"))
    return "\n".join(lines)


def markdown(result: dict) -> str:
    """The explanation as a Markdown document (every edge, the formulas in full, the errors)."""
    md = [f"# Explanation of the learned Lb-KAN — `{result['folder']}`", ""]
    md += [f"- {s}" for s in _header(result)]
    md += [f"- library: {', '.join(result['library'])}; each edge fitted as `a·g(b·η + c) + d` over the inputs it "
           "saw (uniform grid), variable projection for (a, d)", ""]
    head, rows = _error_table(result)
    md += ["## Errors on the recorded states", "", "| " + " | ".join(head) + " |",
           "|" + "---|" * len(head)] + ["| " + " | ".join(r) + " |" for r in rows] + ["", ERROR_NOTES, ""]
    md += ["Per output, over all recorded states:", "",
           "| output | compact vs Φ̂ | compact vs f | symbolic vs Φ̂ | symbolic vs f | splines kept |",
           "|---|---|---|---|---|---|"]
    for out in result["outputs"]:
        c, s = out["compact"], out["symbolic"]
        md.append(f"| {out['symbol']} | {_e(c['rms_vs_learned'])} | {_e(c['rms_vs_f'])} | {_e(s['rms_vs_learned'])} "
                  f"| {_e(s['rms_vs_f'])} | {', '.join(out['spline_edges']) or '—'} |")
    md += ["", "## Compact formula, layer by layer", "",
           "`x<k>`: states; `h<l>_<k>`: the k-th input of layer l; `y<j>`: the outputs Φ̂_j; "
           "`S<l>_<j>_<i>(·)`: an edge kept as its spline (fit below the R² threshold).", "", "```"]
    md += [f"{node['node']} = {node['expr']}" for node in result["layers"]] + ["```", ""]
    md += ["## Formulas in the states", ""]
    for out in result["outputs"]:
        md += [f"### {out['symbol']}", "", "compact:", "", "```", out["compact"]["formula"], "```", "",
               "symbolic (no splines):", "", "```", out["symbolic"]["formula"], "```", ""]
    md += ["## Edges by magnitude", "",
           "| edge | input range | magnitude | rel. | best | R² | fit | in the compact formula |",
           "|---|---|---|---|---|---|---|---|"]
    by_key = {(e["l"], e["j"], e["i"]): e for e in result["edges"]}
    for l, j, i in result["ranking"]:
        e = by_key[(l, j, i)]
        lo, hi = e["range"]
        use = {"fit": "fit", "const": f"constant {e['mean']:.3g}" + (" (pruned)" if e["pruned"] else ""),
               "spline": "spline"}[e["use"]["compact"]]
        md.append(f"| {e['label']} | [{lo:.3g}, {hi:.3g}] | {e['magnitude']:.3g} | {e['magnitude_rel']:.2f} | "
                  f"{e['best']['name']} | {e['best']['r2']:.4f} | `{e['best']['expr']}` | {use} |")
    return "\n".join(md) + "\n"
