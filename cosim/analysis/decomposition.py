"""The KAN's functional decomposition (the paper's Fig. 4): every edge's learned univariate function.

An Lb-KAN run folder holds ``snapshots.npz``: ``t`` (S,), ``theta`` (S, p)
and ``eta_min``, ``eta_max`` (S, n_nodes), the running minimum and maximum
since t0 of every node's input, nodes layer by layer (layer l's ``n_l``
inputs, layer 0's being the state).  :func:`edge_curves` turns one snapshot
into data: each edge ``φ_{l,j,i}`` evaluated on a uniform grid over the
inputs that edge actually saw, with its *magnitude* (the standard deviation
of ``φ`` over that range — how much the edge varies, what it contributes
beyond a constant) and that magnitude relative to the largest in its layer.

:func:`plot_decomposition` draws it: one block of small panels per layer,
placed left to right as the signal flows (block l is an ``n_{l+1} × n_l``
matrix: column i is input node i, row j is output node j, so each panel sits
between the two nodes it connects).  Each panel's x axis is the range of
inputs the edge saw, its curve ``φ`` there, with opacity and width growing
with the edge's relative magnitude; the faint grey background is the part
inside the layer's grid range ``[a_l, b_l]`` (where the B-splines live; white
beyond it, where only the SiLU term acts), and a bar along the bottom shows
the grid range (grey) with the seen range in it (colour).  The y ticks are the edge's least and largest φ over the seen range, the x
ticks under each column the seen range of its input node (the drawing:
:mod:`cosim.analysis.decomposition_figure`).  Indices in the figure are
the paper's (1-based, layer 1 = the input layer); the data use 0-based
``l, j, i`` as :meth:`lbkan_fmu.networks.kan.KAN.edge_function` does.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from cosim.analysis.decomposition_figure import figure_size
from cosim.analysis.figures import save
from cosim.analysis.zeta_names import input_names
from cosim.storage.batch import is_batch
from cosim.storage.names import SCENARIO, SNAPSHOTS, SUMMARY
from cosim.storage.run_folder import read_json, read_npz, scenario_controller
from lbkan_fmu import registry
from lbkan_fmu.errors import ConfigError
from lbkan_fmu.networks.kan import KAN


# --------------------------------------------------------------------------- reading a run
def run_controller(folder: Path) -> str | None:
    """The controller of a run folder, from ``summary.json`` or else ``scenario.toml``."""
    folder = Path(folder)
    path = folder / SUMMARY
    if path.is_file():
        kind = read_json(path).get("controller")
        if kind:
            return kind
    return scenario_controller(folder)


def load_kan(folder: Path) -> KAN:
    """The run's KAN, ``KAN(c.widths, c.grid_size, c.spline_order, c.grid_ranges)`` with
    ``c = load(folder/"scenario.toml").controller.lbkan``.

    If the scenario no longer loads as a whole (e.g. its FMU was moved), the
    ``[controller.lbkan]`` table is read on its own.
    """
    from cosim.config import scenario as sc

    path = Path(folder) / SCENARIO
    if not path.is_file():
        raise ConfigError(f"{folder}: no scenario.toml (is this a run folder?)")
    try:
        c = sc.load(path).controller.lbkan
        return KAN(c.widths, c.grid_size, c.spline_order, c.grid_ranges)
    except ConfigError as exc:
        import tomllib

        try:
            table = tomllib.loads(path.read_text(encoding="utf-8"))["controller"][registry.KAN]
            d = sc.KANConfig()
            return KAN(tuple(table.get("widths", d.widths)), int(table.get("grid_size", d.grid_size)),
                       int(table.get("spline_order", d.spline_order)),
                       tuple(tuple(r) for r in table.get("grid_ranges", d.grid_ranges)))
        except (KeyError, TypeError, ValueError, tomllib.TOMLDecodeError):
            raise exc from None


def read_snapshots(folder: Path) -> dict:
    """``snapshots.npz`` of a run folder (``t``, ``theta`` and, for a KAN, ``eta_min``, ``eta_max``)."""
    return read_npz(Path(folder) / SNAPSHOTS, ("t", "theta"), what="a run folder written by lbkan-fmu run")


def kan_run(folder: Path) -> tuple[KAN, dict]:
    """``(kan, snapshots)`` of an Lb-KAN run folder, checked against each other.

    ConfigError for a batch folder, a run of another controller, a missing
    ``snapshots.npz`` or arrays of the wrong shape, each naming the problem.
    """
    folder = Path(folder)
    if not folder.is_dir():
        raise ConfigError(f"{folder}: no such folder")
    if is_batch(folder) and not (folder / SNAPSHOTS).is_file():
        kan_runs = sorted((folder / "runs" / registry.KAN).glob("seed*"))
        hint = f", e.g. {kan_runs[0]}" if kan_runs else " (it has no runs/lbkan/)"
        raise ConfigError(f"{folder}: a compare folder; give one of its Lb-KAN run folders{hint}")
    kind = run_controller(folder)
    if kind is None:
        raise ConfigError(f"{folder}: no summary.json or scenario.toml (is this a run folder?)")
    if kind != registry.KAN:
        raise ConfigError(f"{folder}: controller is {kind!r}; the functional decomposition needs an Lb-KAN run "
                          "(controller lbkan)")
    kan = load_kan(folder)
    snaps = read_snapshots(folder)
    path = folder / SNAPSHOTS
    missing = [k for k in ("eta_min", "eta_max") if k not in snaps]
    if missing:
        raise ConfigError(f"{path}: no array {', '.join(missing)} (the KAN node input ranges; written by an "
                          "older version?)")
    S = snaps["t"].shape[0]
    if S == 0:
        raise ConfigError(f"{path}: no snapshots (the run recorded none)")
    if snaps["theta"].shape != (S, kan.num_params):
        raise ConfigError(f"{path}: theta has shape {snaps['theta'].shape}, expected ({S}, {kan.num_params}) "
                          f"for the KAN {list(kan.widths)} of scenario.toml")
    for k in ("eta_min", "eta_max"):
        if snaps[k].shape != (S, kan.n_nodes):
            raise ConfigError(f"{path}: {k} has shape {snaps[k].shape}, expected ({S}, {kan.n_nodes})")
    return kan, snaps


def snapshot_index(t: np.ndarray, time: float) -> int:
    """Index of the snapshot nearest to ``time``."""
    return int(np.argmin(np.abs(np.asarray(t) - time)))


def default_times(t: np.ndarray) -> list[float]:
    """An early (near 10 % of the run), a middle and the final snapshot time, without repeats.

    The snapshot at t0 (θ̂(0) after one update, every range a single point)
    is used only when it is the only one.
    """
    t = np.asarray(t)
    t0, t1 = float(t[0]), float(t[-1])
    later = t[1:] if t.size > 1 else t
    idx = []
    for frac in (0.1, 0.5, 1.0):
        i = snapshot_index(later, t0 + frac * (t1 - t0)) + (t.size > 1)
        if i not in idx:
            idx.append(i)
    return [float(t[i]) for i in idx]


# --------------------------------------------------------------------------- the network as data
def node_offsets(kan: KAN) -> list[int]:
    """Offset of layer l's input nodes in the ``eta_min``/``eta_max`` rows, l = 0 … L−1."""
    return [int(v) for v in np.cumsum([0, *kan.widths[:-2]])]


def node_values(kan: KAN, theta, X) -> list[np.ndarray]:
    """Every node's value for each row of ``X`` (R, n_1): a list of ``L + 1`` arrays (R, n_l).

    ``[0]`` is ``X`` itself, ``[L]`` the network output ``Φ̂`` (equal to
    :meth:`KAN.forward` row by row); ``[l]`` for ``0 < l < L`` are the inputs
    of layer l, the quantities whose ranges ``snapshots.npz`` records.
    """
    theta = np.asarray(theta, dtype=float)
    eta = np.atleast_2d(np.asarray(X, dtype=float))
    out = [eta]
    for l in range(kan.n_layers):
        nxt = np.zeros((eta.shape[0], kan.widths[l + 1]))
        for j in range(kan.widths[l + 1]):
            for i in range(kan.widths[l]):
                nxt[:, j] += kan.edge_function(theta, l, j, i, eta[:, i])
        out.append(nxt)
        eta = nxt
    return out


def edge_curves(kan: KAN, theta, eta_min, eta_max, points: int = 100) -> list[dict]:
    """Every edge's function over the inputs it saw, as data.

    Parameters
    ----------
    kan : KAN
    theta : ndarray (p,)
        The parameters (one snapshot).
    eta_min, eta_max : ndarray (n_nodes,)
        The range of each node's input (nodes layer by layer, layer 0 first).
        A node whose range is empty (never visited: min > max, or not
        finite) is drawn over its layer's grid range and marked ``seen = False``.
    points : int
        Samples per edge, uniform over the range.

    Returns
    -------
    list of dict, edges in the order ``l, j, i``, each with
        ``l, j, i`` (0-based), ``eta`` (points,), ``phi`` (points,) =
        ``kan.edge_function(theta, l, j, i, eta)``, ``magnitude`` (std of
        ``phi`` over ``eta``), ``magnitude_rel`` (over the largest in the
        layer, in [0, 1]), ``max_abs``, ``mean``, ``range`` (lo, hi),
        ``grid_range`` (a_l, b_l) and ``seen``.
    """
    theta = np.asarray(theta, dtype=float)
    eta_min = np.asarray(eta_min, dtype=float).ravel()
    eta_max = np.asarray(eta_max, dtype=float).ravel()
    if theta.shape != (kan.num_params,):
        raise ConfigError(f"theta has shape {theta.shape}, expected ({kan.num_params},) for the KAN {list(kan.widths)}")
    if eta_min.shape != (kan.n_nodes,) or eta_max.shape != (kan.n_nodes,):
        raise ConfigError(f"eta_min/eta_max must have {kan.n_nodes} entries (one per node), "
                          f"got {eta_min.shape[0]} and {eta_max.shape[0]}")
    offsets = node_offsets(kan)
    edges = []
    for l in range(kan.n_layers):
        grid = kan.grid_ranges[l]
        layer = []
        for j in range(kan.widths[l + 1]):
            for i in range(kan.widths[l]):
                lo, hi = eta_min[offsets[l] + i], eta_max[offsets[l] + i]
                seen = bool(np.isfinite(lo) and np.isfinite(hi) and lo <= hi)
                if not seen:
                    lo, hi = grid
                eta = np.linspace(lo, hi, points)
                phi = kan.edge_function(theta, l, j, i, eta)
                layer.append({"l": l, "j": j, "i": i, "eta": eta, "phi": phi,
                              "magnitude": float(np.std(phi)), "max_abs": float(np.max(np.abs(phi))),
                              "mean": float(np.mean(phi)), "range": (float(lo), float(hi)),
                              "grid_range": tuple(grid), "seen": seen})
        top = max(e["magnitude"] for e in layer)
        for e in layer:
            e["magnitude_rel"] = e["magnitude"] / top if top > 0 else 0.0
        edges += layer
    return edges


# --------------------------------------------------------------------------- the figure
def draw_decomposition(kan: KAN, theta, eta_min, eta_max, title: str, path: Path, points: int = 100,
                       inputs=None) -> Path:
    """Draw one snapshot's decomposition into ``path`` (PNG; :func:`decomposition_figure.draw`, the input
    nodes named ``inputs``)."""
    from cosim.analysis.decomposition_figure import draw

    return save(draw(kan, edge_curves(kan, theta, eta_min, eta_max, points), title, inputs), path)


def plot_decomposition(folder: Path, out: Path | None = None, times=None, prefix: str = "decomposition",
                       points: int = 100) -> list[Path]:
    """Draw the decomposition of an Lb-KAN run at snapshot times; return the PNG paths.

    ``times`` (s): the snapshots nearest to these; default an early (10 % of
    the run), a middle and the final one.  Files ``<prefix>_t<time>.png`` in
    ``out`` (default ``folder/plots``).  ConfigError (naming the file or the
    controller) for a folder without ``snapshots.npz`` or of another controller.
    """
    folder = Path(folder)
    kan, snaps = kan_run(folder)
    out = Path(out) if out is not None else folder / "plots"
    t = snaps["t"]
    times = default_times(t) if times is None else [float(v) for v in np.atleast_1d(times)]
    summary_path = folder / SUMMARY
    seed = read_json(summary_path).get("seed") if summary_path.is_file() else None
    written, done = [], set()
    names = input_names(folder, kan.widths[0])
    inputs = names if names != [f"x{i + 1}" for i in range(kan.widths[0])] else None     # the paper's x_i
    for time in times:
        k = snapshot_index(t, time)
        if k in done:
            continue
        done.add(k)
        who = f"Lb-KAN{f', seed {seed}' if seed is not None else ''}"
        title = (f"Functional decomposition — {who}, θ̂ at t = {t[k]:.6g} s "
                 f"(‖θ̂‖ = {np.linalg.norm(snaps['theta'][k]):.3g}; widths {list(kan.widths)})")
        name = f"{prefix}_t{_time_tag(t[k])}.png"
        written.append(draw_decomposition(kan, snaps["theta"][k], snaps["eta_min"][k], snaps["eta_max"][k], title,
                                          out / name, points, inputs))
    return written


def _time_tag(t: float) -> str:
    """``12.5`` → ``12.5``, ``99.999`` → ``99.999``; no characters that trouble file names."""
    text = f"{t:.6g}"
    return text.replace("-", "m").replace("+", "")


__all__ = ["draw_decomposition", "edge_curves", "kan_run", "load_kan", "node_offsets", "node_values",
           "plot_decomposition", "read_snapshots", "snapshot_index", "default_times", "figure_size"]
