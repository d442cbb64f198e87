"""The one registry of controller kinds: every name a scenario, the CLI or a results file uses.

A kind is a :class:`ControllerKind` in :data:`KINDS` (the order ``compare`` lists them in); every
other module asks this one instead of spelling a kind's name (``tests/test_registry.py`` fails on a
comparison with a kind-name literal anywhere else).  It holds what the lower layers need — the
network kind of the compiled step (``kernel``: the integers of :mod:`lbkan_fmu.networks.kinds`,
which the network descriptions carry too), whether the C exporter covers the kind
(``c_source``), the human labels, how the network is built from its scenario table — and no
``cosim`` import, so ``fmus.export`` reads it too.
The scenario side (the ``[controller.<name>]`` dataclasses, which are the ``ControllerConfig``
fields of the same names) and the builders of each role (``cosim.run.build``) sit in ``cosim`` and
look kinds up here by name.

The module imports nothing but the standard library and the integers (the CLI's parser reads it
for its choices): the network descriptions are imported when a network is built.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

# The network kinds of the compiled step (``network.kind``), which each network entry points at.
from lbkan_fmu.networks.kinds import KIND_DNN, KIND_KAN, KIND_LSTM  # noqa: E402,F401

#: Roles: how a kind is built (``cosim.run.build`` has one builder per role).  ``network``: a
#: Lyapunov-based controller over a network description; ``linear``: the LQR, designed on a model;
#: ``constant``: inputs held (observe-only); ``fmu``: an exported controller FMU run in our master;
#: ``adaptive``: a classical adaptive law with its own design (MRAC), no network, no θ̂(0) search;
#: ``mechanical``: a classical law for second-order plants (``x = [q; q̇]``, order 2: computed torque
#: with the nominal model, PD + feedforward, :mod:`lbkan_fmu.mechanical`), no θ̂.
NETWORK, LINEAR, CONSTANT, FMU, ADAPTIVE = "network", "linear", "constant", "fmu", "adaptive"
MECHANICAL = "mechanical"


@dataclass(frozen=True)
class ControllerKind:
    """One controller kind.

    Parameters
    ----------
    name : str
        What a scenario's ``[controller] kind``, ``--controllers`` and results files call it; also
        the name of its ``[controller.<name>]`` table when ``table``.
    label : str
        The label tables and figures print (``Lb-KAN``).
    role : str
        One of :data:`NETWORK`, :data:`LINEAR`, :data:`CONSTANT`, :data:`FMU`, :data:`ADAPTIVE`,
        :data:`MECHANICAL`.
    table : bool
        It has its own ``[controller.<name>]`` table (a sweep axis under it is read by it only).
    estimates : bool
        It adapts an estimate ``Φ̂`` of the drift with a parameter vector ``θ̂`` (compare's
        "% lower than" lines and ``run``'s ``|theta|`` line are only about these).
    default : bool
        ``compare`` runs it when ``--controllers`` is not given.
    kernel : int or None
        The network kind of the compiled step (``network`` role only).
    short : str
        The network's name alone (Table I's "network" column: ``KAN``).
    network : callable or None
        ``network(table, n)``: the network description from the kind's scenario table and the
        plant's state dimension (``network`` role only; it imports the network's module).
    architecture : callable or None
        ``architecture(table, n)``: the network as a JSON-ready dict, what an initialisation file
        records and must match (``network`` role only).
    c_source : str
        The exporter's C file of the network's kernels; empty: ``fmu export`` refuses the kind.
    """

    name: str
    label: str
    role: str
    table: bool = False
    estimates: bool = False
    default: bool = False
    kernel: int | None = None
    short: str = ""
    network: Callable | None = None
    architecture: Callable | None = None
    c_source: str = ""

    @property
    def exportable(self) -> bool:
        """``fmu export`` covers it (the C generator has its network)."""
        return bool(self.c_source)


def _kan(table, n: int, n_out: int = 0):
    from lbkan_fmu.networks.kan import KAN

    return KAN(table.widths, table.grid_size, table.spline_order, table.grid_ranges)


def _dnn(table, n: int, n_out: int = 0):
    from lbkan_fmu.networks.dnn import DNN

    return DNN(table.widths)


def _lstm(table, n: int, n_out: int = 0):
    """The LSTM on n inputs (len(ζ) for the second-order law) with ``n_out`` outputs (0: n)."""
    from lbkan_fmu.networks.lstm import LSTM

    return LSTM(n, table.units, n_out)


def _kan_arch(table, n: int, n_out: int = 0) -> dict:
    return {"widths": list(table.widths), "grid_size": table.grid_size, "spline_order": table.spline_order,
            "grid_ranges": [list(r) for r in table.grid_ranges]}


def _dnn_arch(table, n: int, n_out: int = 0) -> dict:
    return {"widths": list(table.widths)}


def _lstm_arch(table, n: int, n_out: int = 0) -> dict:
    return {"n": n, "units": table.units} if n_out in (0, n) else {"n": n, "units": table.units, "n_out": n_out}


#: Every kind, in the order ``compare`` lists them.
KINDS: tuple[ControllerKind, ...] = (
    ControllerKind("lbkan", "Lb-KAN", NETWORK, table=True, estimates=True, default=True, kernel=KIND_KAN,
                   short="KAN", network=_kan, architecture=_kan_arch, c_source="kan.c"),
    ControllerKind("lbdnn", "Lb-DNN", NETWORK, table=True, estimates=True, default=True, kernel=KIND_DNN,
                   short="DNN", network=_dnn, architecture=_dnn_arch, c_source="dnn.c"),
    ControllerKind("lblstm", "Lb-LSTM", NETWORK, table=True, estimates=True, default=True, kernel=KIND_LSTM,
                   short="LSTM", network=_lstm, architecture=_lstm_arch, c_source="lstm.c"),
    ControllerKind("lqr", "LQR", LINEAR, table=True, default=True),
    ControllerKind("lqi", "LQI", LINEAR, table=True),
    ControllerKind("pid", "PID", LINEAR, table=True),
    ControllerKind("place", "place", LINEAR, table=True),
    ControllerKind("gain_scheduled", "gain-sched.", LINEAR, table=True),
    ControllerKind("hinf", "Hinf", LINEAR, table=True),
    ControllerKind("mrac", "MRAC", ADAPTIVE, table=True, estimates=True),
    ControllerKind("computed_torque", "computed torque", MECHANICAL, table=True),
    ControllerKind("pd_ff", "PD+ff", MECHANICAL, table=True),
    ControllerKind("none", "none", CONSTANT),
    ControllerKind("fmu", "fmu", FMU, estimates=True),
)

#: The kind whose network has the functional decomposition (``plot``, ``explain``): the KAN.
KAN = KINDS[0].name


def names() -> tuple[str, ...]:
    """Every kind's name, in :data:`KINDS` order."""
    return tuple(k.name for k in KINDS)


def get(name: str) -> ControllerKind | None:
    """The kind called ``name``, or None."""
    return next((k for k in KINDS if k.name == name), None)


def networks() -> tuple[str, ...]:
    """The Lyapunov-based kinds (a network, a ``θ̂(0)`` to initialise, a search)."""
    return tuple(k.name for k in KINDS if k.role == NETWORK)


def exportable() -> tuple[str, ...]:
    """The kinds ``fmu export`` covers."""
    return tuple(k.name for k in KINDS if k.exportable)


def tables() -> tuple[str, ...]:
    """The kinds with their own ``[controller.<name>]`` table."""
    return tuple(k.name for k in KINDS if k.table)


def defaults() -> tuple[str, ...]:
    """The kinds ``compare`` runs without ``--controllers``."""
    return tuple(k.name for k in KINDS if k.default)


def has_role(name: str, role: str) -> bool:
    """Kind ``name`` exists and has ``role``."""
    kind = get(name)
    return kind is not None and kind.role == role


def estimates(name: str) -> bool:
    """Kind ``name`` adapts an estimate ``Φ̂`` (a ``θ̂``)."""
    kind = get(name)
    return kind is not None and kind.estimates


def label(name: str) -> str:
    """The printed label of ``name`` (the name itself for one not registered)."""
    kind = get(name)
    return kind.label if kind is not None else name


def by_kernel(kernel: int) -> ControllerKind:
    """The network kind of the compiled step's ``kernel`` integer."""
    return next(k for k in KINDS if k.kernel == kernel)
