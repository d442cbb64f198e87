"""Fitting ``a·g(b·x + c) + d`` to univariate functions and composing the fits into formulas.

:func:`fit_edge` fits samples ``(η, φ(η))`` of one univariate function (a
KAN edge) with ``a·g(b·η + c) + d`` for every ``g`` in :data:`LIBRARY`
(``x, x², x³, sin, tanh, exp, sigmoid, exp(−x²), |x|`` and the constant) by
least squares.  ``b, c`` enter nonlinearly: for each ``(b, c)`` the best
``(a, d)`` is a linear least-squares solve in closed form (variable
projection), so the nonlinear search is only over ``(b, c)`` — first a
coarse grid on the normalised input range, then
:func:`scipy.optimize.least_squares` from the best grid points.  Parameters
that the others absorb are fixed (``b = 1`` for the powers and ``|x|``,
``c = 0`` for ``exp``).  ``tanh`` and ``sigmoid`` are the same family
(``σ(z) = (1 + tanh(z/2))/2``) and fit equally; ``sin`` is reported with
``a > 0`` and ``c ∈ (−π, π]``, the powers and ``|x|`` with ``b = 1``.
:func:`evaluate_fit` evaluates one candidate.

:func:`choose` picks, among the candidates whose ``R²`` reaches the
threshold, the one with the lowest
``log10(1 − R²) + COMPLEXITY_WEIGHT · complexity`` — a simpler primitive
wins unless a more complex one explains the remaining variance at least
~3× better per complexity step — and, when none reaches it, the one with
the highest ``R²``.

:func:`compose` writes the expression of every node of a KAN through its
layers, each edge used as its constant (its mean), its fit or its spline
(``S<l>_<j>_<i>(…)``, paper indices) as the edge says; expressions are
:class:`Lin` sums, so linear edges fold into the affine argument of the
next primitive and constants add up.  Numbers are printed to :data:`SIG`
significant digits (:func:`fit_text` is one fit as text).
:func:`evaluate_formula` evaluates such a formula string with NumPy
(:data:`NAMESPACE`, no builtins), its spline terms through
``kan.edge_function``.
"""

from __future__ import annotations

import math

import numpy as np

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
    """The candidate reported for an edge (see the module docstring).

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


def fit_text(fit: dict, var: str) -> str:
    """One fit ``a·g(b·var + c) + d`` as text, as :func:`compose` would write it."""
    if fit["name"] == "const":
        return _num(fit["d"])
    if fit["name"] == "x":
        return Lin.var(var).scaled(fit["a"] * fit["b"], fit["a"] * fit["c"] + fit["d"]).text()
    inner = Lin.var(var).scaled(fit["b"], fit["c"]).text()
    return Lin(fit["d"], {_render(fit["name"], inner): fit["a"]}).text()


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
