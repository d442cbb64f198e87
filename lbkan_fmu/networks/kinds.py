"""The network kinds of the compiled step (``network.kind``), one integer each.

:mod:`lbkan_fmu.lyapunov` dispatches on them (compiled code folds them as constants); the registry of
controller kinds (:mod:`lbkan_fmu.registry`) maps each to its name, label and exporter source, and
``tests/test_registry.py`` checks that every network description carries its entry's integer.
A module of its own, importing nothing, so that the registry (read by the CLI's parser) and the
network descriptions (which need numpy) both import it without importing each other.
"""

#: The paper's KAN and the two baselines of docs/method.md §4.
KIND_KAN = 0
KIND_DNN = 1
KIND_LSTM = 2

#: Controller kernels that are not networks, dispatched by :mod:`lbkan_fmu.control_step` on the same
#: integer: the linear rivals' state-space law (:mod:`lbkan_fmu.linear.kernels`, issue 26) and MRAC
#: (:mod:`lbkan_fmu.mrac_kernels`).  Far from the network kinds so that a new network keeps its slot.
KIND_LINEAR = 8
KIND_MRAC = 9
#: The second-order (filtered-error) law of a network kind ``k`` runs as the kind ``KIND_ORDER2 + k``
#: (:mod:`lbkan_fmu.filtered_error`): the same network kernels, another law around them.
KIND_ORDER2 = 16
