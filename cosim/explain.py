"""Symbolic read-out of a learned Lb-KAN: a primitive per edge, and a compact formula per output.

``explain_folder(folder)`` takes the final ``θ̂`` of an Lb-KAN run folder
(the last row of ``snapshots.npz``) and

1. fits every edge ``φ_{l,j,i}`` with ``a·g(b·η + c) + d`` for ``g`` in
   :data:`LIBRARY` (``x, x², x³, sin, tanh, exp, sigmoid, exp(−x²), |x|``
   and the constant) by least squares on a uniform grid of
   :data:`FIT_POINTS` inputs over the range that edge saw: the recorded
   running ``[eta_min, eta_max]`` joined with the range its input takes on
   the run's recorded states under the final ``θ̂`` (so that the formula is
   never evaluated outside what was fitted).  ``b, c`` enter nonlinearly:
   for each ``(b, c)`` the best ``(a, d)`` is a linear least-squares solve
   in closed form (variable projection), so the nonlinear search is only
   over ``(b, c)`` — first a coarse grid on the edge's normalised input
   range, then :func:`scipy.optimize.least_squares` from the best grid points.
   Parameters that the others absorb are fixed (``b = 1`` for the powers and
   ``|x|``, ``c = 0`` for ``exp``);
2. picks per edge, among the candidates whose ``R²`` reaches
   ``r2_threshold``, the one with the lowest
   ``log10(1 − R²) + COMPLEXITY_WEIGHT · complexity`` — a simpler primitive
   wins unless a more complex one explains the remaining variance at least
   ~3× better per complexity step — and, when none reaches it, the one with
   the highest ``R²``.  ``tanh`` and ``sigmoid`` are the same family
   (``σ(z) = (1 + tanh(z/2))/2``) and fit equally; ``sin`` is reported with
   ``a > 0`` and ``c ∈ (−π, π]``, the powers and ``|x|`` with ``b = 1``;
3. measures each edge's *magnitude* (std of ``φ`` over its range, as in
   :mod:`cosim.decomposition`), ranks the edges by it, and prunes the edges
   below ``prune`` × the largest magnitude in their layer: a pruned edge is
   replaced by its mean value, a constant;
4. composes, for each output ``Φ̂_j``, the *compact formula* through the
   layers: pruned edges as constants, edges whose fit passes the threshold
   as their primitive, the others kept as their spline (written
   ``S<l>_<j>_<i>(…)``, paper indices); linear edges are folded into the
   affine argument of the next primitive and constants are summed.  The
   formula is a Python/NumPy expression in ``x1 … xn``; it is also given
   layer by layer (``h<l>_<k>`` the k-th input of layer l, paper indices).
   A *symbolic* variant uses every unpruned edge's best primitive whatever
   its R² (no splines left);
5. evaluates the formulas **as printed** (4 significant digits) on the
   run's recorded states ``x`` of ``timeseries.npz`` and reports their RMS
   error against the learned network (``kan.forward(x, θ̂_final)``) and
   against the true drift ``f`` (when recorded), beside the learned
   network's own error against ``f`` on the same states.

Indices: ``l, j, i`` in the result are 0-based as in
:meth:`lbkan_fmu.kan.KAN.edge_function`; the ``label`` (``φ_{1,2,3}``) and
the names inside formulas are the paper's 1-based ones.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from cosim.decomposition import kan_run, node_offsets, node_values
from cosim.plots import scenario_values, read_json, read_npz
from lbkan_fmu.errors import ConfigError

FIT_POINTS = 200
COMPLEXITY_WEIGHT = 0.5
SIG = 4                      # significant digits of the printed formulas


def _sigmoid(z):
    return 0.5 * (1.0 + np.tanh(0.5 * z))          # = 1 / (1 + exp(-z)), without overflow


#: name → (complexity, g, template of g applied to the string s)
LIBRARY = {
    "const": (0, None, None),
    "x": (1, lambda z: z, "{s}"),
    "x^2": (2, lambda z: z * z, "({s})**2"),          # "(…)" dropped around a single name (_render)
    "|x|": (2, np.abs, "abs({s})"),
    "x^3": (3, lambda z: z * z * z, "({s})**3"),
    "exp": (3, lambda z: np.exp(np.clip(z, -700, 700)), "exp({s})"),
    "sin": (3, np.sin, "sin({s})"),
    "tanh": (3, np.tanh, "tanh({s})"),
    "sigmoid": (3, _sigmoid, "sigmoid({s})"),
    "gauss": (3, lambda z: np.exp(-z * z), "exp(-({s})**2)"),
}

#: The names a formula string may use (evaluated with NumPy and no builtins).
NAMESPACE = {"sin": np.sin, "tanh": np.tanh, "exp": np.exp, "abs": np.abs, "sigmoid": _sigmoid}


# --------------------------------------------------------------------------- fitting one edge
def _closed_form(Z, y):
    """For each row z of Z: the least-squares ``(a, d)`` of ``y ≈ a z + d`` and its SSE."""
    zc = Z - Z.mean(axis=-1, keepdims=True)
    yc = y - y.mean()
    szz = np.einsum("...p,...p->...", zc, zc)
    szy = zc @ yc
    sst = float(yc @ yc)
    ok = szz > 1e-300
    a = np.where(ok, szy / np.where(ok, szz, 1.0), 0.0)
    sse = np.where(ok, sst - a * szy, sst)
    d = y.mean() - a * Z.mean(axis=-1)
    return a, d, np.maximum(sse, 0.0)


def _grid(name):
    """Start grid ``(beta, gamma)`` pairs on the normalised input ``x̃ ∈ [−1, 1]``, ``u = β x̃ + γ``."""
    if name == "sin":
        B, G = np.meshgrid(np.geomspace(0.3, 12.0, 25), np.linspace(-np.pi, np.pi, 16, endpoint=False))
    elif name in ("tanh", "sigmoid"):
        beta = np.geomspace(0.1, 20.0, 20) * (2.0 if name == "sigmoid" else 1.0)
        B, X0 = np.meshgrid(beta, np.linspace(-1.5, 1.5, 13))
        G = -B * X0
    elif name == "gauss":
        B, X0 = np.meshgrid(np.geomspace(0.1, 10.0, 20), np.linspace(-2.0, 2.0, 17))
        G = -B * X0
    elif name == "exp":
        B = np.concatenate([-np.geomspace(0.05, 10.0, 15), np.geomspace(0.05, 10.0, 15)])
        G = np.zeros_like(B)
    elif name == "|x|":
        G = -np.linspace(-1.5, 1.5, 61)
        B = np.ones_like(G)
    elif name == "x^3":
        G = -np.linspace(-2.0, 2.0, 41)
        B = np.ones_like(G)
    else:
        raise KeyError(name)
    return np.ravel(B), np.ravel(G)


#: which of (beta, gamma) are free, and their bounds, per nonlinear candidate
_FREE = {
    "sin": ((True, True), ([1e-3, -4 * np.pi], [15.0, 4 * np.pi])),
    "tanh": ((True, True), ([1e-3, -200.0], [50.0, 200.0])),
    "sigmoid": ((True, True), ([1e-3, -400.0], [100.0, 400.0])),
    "gauss": ((True, True), ([1e-3, -100.0], [30.0, 100.0])),
    "exp": ((True, False), ([-20.0], [20.0])),
    "|x|": ((False, True), ([-5.0], [5.0])),
    "x^3": ((False, True), ([-10.0], [10.0])),
}


def _fit_nonlinear(name, xt, y, sst, starts: int = 2):
    from scipy.optimize import least_squares

    g = LIBRARY[name][1]
    B, G = _grid(name)
    Z = g(B[:, None] * xt[None, :] + G[:, None])
    _, _, sse = _closed_form(Z, y)
    (free_b, free_g), (lo, hi) = _FREE[name]
    order = np.argsort(sse)
    best = (float(sse[order[0]]), float(B[order[0]]), float(G[order[0]]))

    def unpack(p, b0, g0):
        k = 0
        b = p[k] if free_b else b0
        k += free_b
        gg = p[k] if free_g else g0
        return b, gg

    def residual(p, b0, g0):
        b, gg = unpack(p, b0, g0)
        z = g(b * xt + gg)
        a, d, _ = _closed_form(z[None, :], y)
        return a[0] * z + d[0] - y

    tried = 0
    for idx in order:
        if tried >= starts:
            break
        b0, g0 = float(B[idx]), float(G[idx])
        p0 = np.array([v for v, f in ((b0, free_b), (g0, free_g)) if f])
        p0 = np.clip(p0, np.array(lo) + 1e-9, np.array(hi) - 1e-9)
        tried += 1
        try:
            res = least_squares(residual, p0, args=(b0, g0), bounds=(lo, hi), method="trf", x_scale="jac",
                                max_nfev=200, xtol=1e-12, ftol=1e-12)
        except (ValueError, FloatingPointError):
            continue
        sse_r = float(res.fun @ res.fun)
        if np.isfinite(sse_r) and sse_r < best[0]:
            b, gg = unpack(res.x, b0, g0)
            best = (sse_r, float(b), float(gg))
    _, b, gg = best
    z = g(b * xt + gg)
    a, d, sse = _closed_form(z[None, :], y)
    return float(a[0]), float(b), float(gg), float(d[0]), float(sse[0])


def fit_edge(eta, phi) -> list[dict]:
    """Fit ``phi ≈ a·g(b·eta + c) + d`` for every ``g`` in :data:`LIBRARY`.

    Returns one dict per candidate, ``name, complexity, a, b, c, d, r2, rmse``
    in the original coordinates of ``eta``, in library order.
    """
    x = np.asarray(eta, dtype=float)
    y = np.asarray(phi, dtype=float)
    m, s = 0.5 * (x.max() + x.min()), 0.5 * (x.max() - x.min())
    mean = float(y.mean())
    sst = float(((y - mean) ** 2).sum())
    n = y.size
    flat = s <= 0 or sst <= 1e-24 * max(1.0, float((y ** 2).sum()))
    out = []
    for name, (cx, g, _) in LIBRARY.items():
        if name == "const" or flat:
            out.append({"name": name, "complexity": cx, "a": 0.0, "b": 0.0, "c": 0.0, "d": mean,
                        "r2": 1.0 if flat else 0.0, "rmse": math.sqrt(sst / n)})
            if flat and name != "const":
                out[-1]["r2"] = 0.0            # a constant is described by "const" alone
            continue
        xt = (x - m) / s
        if name == "x":
            p1, p0 = np.polyfit(xt, y, 1)
            a, beta, gamma, d = float(p1), 1.0, 0.0, float(p0)
            pred = p1 * xt + p0
            sse = float(((pred - y) ** 2).sum())
            # in the original coordinates: a·(η/s − m/s) + d  =  (a/s)·η + (d − a m/s)
            a, b, c, d = a / s, 1.0, 0.0, d - a * m / s
            out.append({"name": name, "complexity": cx, "a": a, "b": b, "c": c, "d": d,
                        "r2": 1.0 - sse / sst, "rmse": math.sqrt(sse / n)})
            continue
        if name == "x^2":
            p2, p1, p0 = np.polyfit(xt, y, 2)
            sse = float(((np.polyval([p2, p1, p0], xt) - y) ** 2).sum())
            if abs(p2) > 1e-14 * max(1.0, abs(p1), abs(p0)):
                a, beta, gamma, d = float(p2), 1.0, float(p1 / (2 * p2)), float(p0 - p1 * p1 / (4 * p2))
            else:                                   # no curvature at all: a flat parabola
                a, beta, gamma, d = 0.0, 1.0, 0.0, float(y.mean())
                sse = sst
        else:
            a, beta, gamma, d, sse = _fit_nonlinear(name, xt, y, sst)
        b, c = beta / s, gamma - beta * m / s        # u = β (η − m)/s + γ = b η + c
        if name == "sin":                            # a sin(u) = −a sin(u + π): keep a > 0, c in (−π, π]
            if a < 0:
                a, c = -a, c + math.pi
            c = math.pi - (math.pi - c) % (2 * math.pi)
        power = {"x^2": 2, "x^3": 3, "|x|": 1}.get(name)
        if power and b != 0:                         # a·(bη + c)^p = a b^p (η + c/b)^p: show b = 1
            a, c, b = a * (abs(b) if name == "|x|" else b ** power), c / b, 1.0
        out.append({"name": name, "complexity": cx, "a": a, "b": b, "c": c, "d": d,
                    "r2": 1.0 - sse / sst, "rmse": math.sqrt(max(sse, 0.0) / n)})
    return out


def evaluate_fit(fit: dict, eta) -> np.ndarray:
    """``a·g(b·eta + c) + d`` of one candidate."""
    eta = np.asarray(eta, dtype=float)
    g = LIBRARY[fit["name"]][1]
    if g is None:
        return np.full(eta.shape, fit["d"])
    return fit["a"] * g(fit["b"] * eta + fit["c"]) + fit["d"]


def choose(fits: list[dict], r2_threshold: float) -> dict:
    """The candidate reported for an edge (see the module docstring, step 2).

    Among the candidates reaching the threshold, the best trade of fit and
    simplicity; when none does, simply the highest R² (the closest description).
    """
    passing = [f for f in fits if f["r2"] >= r2_threshold]
    if not passing:
        return max(fits, key=lambda f: (f["r2"], -f["complexity"]))
    score = lambda f: math.log10(max(1.0 - f["r2"], 1e-10)) + COMPLEXITY_WEIGHT * f["complexity"]
    return min(passing, key=lambda f: (score(f), f["complexity"]))


# --------------------------------------------------------------------------- formulas
def _num(v: float) -> str:
    if abs(v) < 1e-6:                 # round-off of the fits (e.g. the zero phase of an odd function)
        return "0"
    text = f"{v:.{SIG}g}"
    return "0" if text in ("-0", "0") else text


class Lin:
    """``const + Σ coef · atom``, atoms keyed by their text (like atoms add up)."""

    def __init__(self, const: float = 0.0, terms: dict | None = None):
        self.const = float(const)
        self.terms = dict(terms or {})        # text → coef

    @staticmethod
    def var(name: str) -> "Lin":
        return Lin(0.0, {name: 1.0})

    def scaled(self, k: float, shift: float = 0.0) -> "Lin":
        return Lin(k * self.const + shift, {t: k * c for t, c in self.terms.items()})

    def add(self, other: "Lin") -> None:
        self.const += other.const
        for t, c in other.terms.items():
            self.terms[t] = self.terms.get(t, 0.0) + c

    def text(self) -> str:
        parts = []
        for t, c in self.terms.items():
            cs = _num(c)
            if cs == "0":
                continue
            if cs == "1":
                parts.append(("+", t))
            elif cs == "-1":
                parts.append(("-", t))
            elif cs.startswith("-"):
                parts.append(("-", f"{cs[1:]}*{t}"))
            else:
                parts.append(("+", f"{cs}*{t}"))
        k = _num(self.const)
        if k != "0" or not parts:
            parts.append(("-", k[1:]) if k.startswith("-") else ("+", k))
        head_sign, head = parts[0]
        out = ("-" if head_sign == "-" else "") + head
        for sign, p in parts[1:]:
            out += f" {sign} {p}"
        return out


def _apply(edge: dict, inner: Lin, mode: str) -> Lin:
    """The contribution of one edge to its output node, given its input's expression."""
    kind = edge["use"][mode]
    if kind == "const":
        return Lin(edge["mean"])
    if kind == "spline":
        return Lin(0.0, {f"S{edge['l'] + 1}_{edge['j'] + 1}_{edge['i'] + 1}({inner.text()})": 1.0})
    fit = edge["best"]
    if fit["name"] == "x":
        return inner.scaled(fit["a"] * fit["b"], fit["a"] * fit["c"] + fit["d"])
    atom = _render(fit["name"], inner.scaled(fit["b"], fit["c"]).text())
    return Lin(fit["d"], {atom: fit["a"]})


def _render(name: str, arg: str) -> str:
    """``g(arg)`` as text, without parentheses around a bare name (``x1**2``, not ``(x1)**2``)."""
    text = LIBRARY[name][2].format(s=arg)
    if arg.isidentifier():
        text = text.replace(f"({arg})**", f"{arg}**")
    return text


def compose(kan, edges: list[dict], mode: str, inputs: list[Lin] | None = None, layerwise: bool = False):
    """Expressions of every node, layer by layer.

    ``mode`` is ``"compact"`` or ``"symbolic"`` (which of ``edge["use"]`` to
    follow).  With ``layerwise`` each layer's inputs are the symbols
    ``h<l>_<k>`` (``x<k>`` for layer 1) instead of the expressions below.
    Returns a list of ``L + 1`` lists of :class:`Lin`.
    """
    by_key = {(e["l"], e["j"], e["i"]): e for e in edges}
    nodes = [inputs or [Lin.var(f"x{i + 1}") for i in range(kan.widths[0])]]
    for l in range(kan.n_layers):
        below = nodes[-1]
        if layerwise and l > 0:
            below = [Lin.var(f"h{l + 1}_{i + 1}") for i in range(kan.widths[l])]
        layer = []
        for j in range(kan.widths[l + 1]):
            acc = Lin()
            for i in range(kan.widths[l]):
                acc.add(_apply(by_key[(l, j, i)], below[i], mode))
            layer.append(acc)
        nodes.append(layer)
    return nodes


def evaluate_formula(formula: str, X, kan=None, theta=None) -> np.ndarray:
    """Evaluate a formula string on the rows of ``X`` (R, n); ``kan, theta`` for its ``S…`` spline terms."""
    X = np.atleast_2d(np.asarray(X, dtype=float))
    ns = dict(NAMESPACE)
    ns.update({f"x{i + 1}": X[:, i] for i in range(X.shape[1])})
    if kan is not None:
        for l in range(kan.n_layers):
            for j in range(kan.widths[l + 1]):
                for i in range(kan.widths[l]):
                    ns[f"S{l + 1}_{j + 1}_{i + 1}"] = (lambda v, l=l, j=j, i=i:
                                                      kan.edge_function(theta, l, j, i,
                                                                        np.broadcast_to(v, X.shape[:1])))
    with np.errstate(all="ignore"):
        value = eval(compile(formula, "<formula>", "eval"), {"__builtins__": {}}, ns)   # our own output only
    return np.broadcast_to(np.asarray(value, dtype=float), X.shape[:1]).copy()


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
    ts = read_npz(folder / "timeseries.npz", ("t", "x"))
    X = np.asarray(ts["x"], dtype=float)
    if X.ndim != 2 or X.shape[1] != kan.widths[0]:
        raise ConfigError(f"{folder / 'timeseries.npz'}: x has shape {X.shape}, expected (R, {kan.widths[0]})")
    valid = np.all(np.isfinite(X), axis=1)
    X = X[valid]
    k = snapshot if snapshot >= 0 else snaps["t"].shape[0] + snapshot
    if not 0 <= k < snaps["t"].shape[0]:
        raise ConfigError(f"{folder / 'snapshots.npz'}: no snapshot {snapshot} (it has {snaps['t'].shape[0]})")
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
                              "best": {**best, "expr": _fit_text(best, "η")},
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

    summary_path = folder / "summary.json"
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
    }


def _feeds(kan, edges, edge, j_out) -> bool:
    """Whether ``edge`` lies on a path to output ``j_out`` through unpruned edges (all edges do, in a dense KAN)."""
    reach = {j_out}
    for l in range(kan.n_layers - 1, edge["l"], -1):
        reach = {e["i"] for e in edges if e["l"] == l and e["j"] in reach and e["use"]["compact"] != "const"}
    return edge["j"] in reach


def _fit_text(fit: dict, var: str) -> str:
    if fit["name"] == "const":
        return _num(fit["d"])
    if fit["name"] == "x":
        return Lin.var(var).scaled(fit["a"] * fit["b"], fit["a"] * fit["c"] + fit["d"]).text()
    inner = Lin.var(var).scaled(fit["b"], fit["c"]).text()
    return Lin(fit["d"], {_render(fit["name"], inner): fit["a"]}).text()


# --------------------------------------------------------------------------- output
def _jsonable(obj):
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, (np.floating, np.integer, np.bool_)):
        return _jsonable(obj.item())
    return obj


def _e(v) -> str:
    return "n/a" if v is None or not math.isfinite(v) else f"{v:.4g}"


def write_explanation(result: dict, folder) -> tuple[Path, Path]:
    """Write ``explain.json`` and ``explain.md`` into ``folder``; return their paths."""
    folder = Path(folder)
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ConfigError(f"{folder}: cannot create output folder ({exc.strerror})") from None
    json_path, md_path = folder / "explain.json", folder / "explain.md"
    json_path.write_text(json.dumps(_jsonable(result), indent=2, ensure_ascii=False) + "\n", encoding="utf-8")
    md_path.write_text(markdown(result), encoding="utf-8")
    return json_path, md_path


def _header(result: dict) -> list[str]:
    c = result["counts"]
    seed = f", seed {result['seed']}" if result.get("seed") is not None else ""
    return [f"Lb-KAN {result['widths']}{seed}: θ̂ at t = {result['t']:.4g} s (‖θ̂‖ = {result['theta_norm']:.3g}), "
            f"{result['samples']} recorded states",
            f"{c['edges']} edges: {c['fit']} fitted (R² ≥ {result['r2_threshold']:g}), {c['constant']} constant "
            f"({c['pruned']} pruned below {result['prune']:g} × the layer's largest magnitude), "
            f"{c['spline']} kept as splines"]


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
