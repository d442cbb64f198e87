"""``coupling = "jacobi"`` replayed in fmpy's order equals ``fmpy.ssp.simulation.simulate_ssp`` bit for bit
(FMI 2.0 co-simulation, no transformations): the split plant driven through the system's input connectors."""

from __future__ import annotations

import zipfile

import numpy as np
from fmpy.ssp.simulation import simulate_ssp

from plants.ssp.system import SSPOptions, SSPPlant
from tests.ssp_text import HEAD, component, connection, connectors

N = range(1, 5)
H = 2.0 ** -6       # fmpy accumulates time += h: exact for a power of two, as our t0 + k h


def ssp_file(tmp_path, fmu_dir):
    text = (HEAD.format(version="1.0") + '<ssd:System name="top">'
            + connectors([(f"cmd{i}", "input") for i in N])
            + "<ssd:Elements>"
            + component("actuator", "resources/actuator_fmi2.fmu", [f"u{i}" for i in N], [f"tau{i}" for i in N])
            + component("plant", "resources/four_state_fmi2.fmu", [f"u{i}" for i in N], [f"x{i}" for i in N])
            + "</ssd:Elements><ssd:Connections>"
            + "".join(connection("", f"cmd{i}", "actuator", f"u{i}") for i in N)
            + "".join(connection("actuator", f"tau{i}", "plant", f"u{i}") for i in N)
            + "</ssd:Connections></ssd:System></ssd:SystemStructureDescription>\n")
    path = tmp_path / "split.ssp"
    with zipfile.ZipFile(path, "w") as zf:
        zf.writestr("SystemStructure.ssd", text)
        for n in ("actuator_fmi2", "four_state_fmi2"):
            zf.write(fmu_dir[n], f"resources/{n}.fmu")
    return path


def test_jacobi_replayed_in_fmpy_order_equals_simulate_ssp(fmu_dir, tmp_path):
    ssp = ssp_file(tmp_path, fmu_dir)
    signal = [lambda t, i=i: np.sin((i + 1) * 3.0 * t) for i in range(4)]
    n_steps = 64
    rows = simulate_ssp(str(ssp), 0.0, n_steps * H, H, input={f"cmd{i + 1}": signal[i] for i in range(4)})
    theirs = np.column_stack([rows[f"plant.x{i}"] for i in N])
    with SSPPlant(ssp, [f"cmd{i}" for i in N], [f"plant.x{i}" for i in N], options=SSPOptions(coupling="jacobi")) as p:
        p.reset()
        ours, u = [], np.zeros(4)
        for k in range(n_steps):
            # fmpy sets the system's input at the step's start and passes it on after the step: u_k = cmd(t_{k-1})
            ours.append(p.step(k * H, H, u).copy())
            u = np.array([s(k * H) for s in signal])
        p.reset()
        unforced = np.array([p.step(k * H, H, np.zeros(4)).copy() for k in range(n_steps)])
    assert len(theirs) == n_steps
    assert np.array_equal(np.array(ours), theirs)
    assert np.abs(theirs - unforced).max() > 1e-3        # the inputs reached the plant through both couplings
