"""SSP systems as plants (plants/ssp): the project's plant split in two FMUs, Gauss–Seidel and Jacobi, model
exchange in a sub-system, the plant contract."""

from __future__ import annotations

import numpy as np

from cosim.config import scenario as sc
from cosim.run.runner import execute
from plants.fmu.plant import FMUPlant
from plants.protocol import check_plant
from plants.ssp.system import SSPOptions, SSPPlant
from tests.ssp_text import CTRL, nested_me, ssp_scenario, system_folder
from tests.scenario_text import paper_fmu

K = 2.0     # actuator_fmi2's gain (its start value)
X0 = (1.0, -2.0, 0.5, 3.0)


def single_fmu(tmp_path, fmu, duration, interface="cs"):
    path = tmp_path / "single.toml"
    path.write_text(paper_fmu(fmu, duration, interface=interface, record_every=1) + f"x0 = [{', '.join(map(str, X0))}]\n"
                    f"input_scale = [{K}]\n")
    return sc.load(path)


def test_gauss_seidel_equals_the_single_fmu_with_input_scale(fmu_dir, tmp_path):
    ssd = system_folder(tmp_path, fmu_dir)
    scen = sc.load(ssp_scenario(tmp_path / "gs.toml", ssd, 2.0))
    got, rec_s, out_s, _ = execute(scen, 0)
    ref, rec_r, out_r, _ = execute(single_fmu(tmp_path, fmu_dir["four_state_fmi2"], 2.0), 0)
    assert out_s.status == out_r.status
    a, b = rec_s.arrays(), rec_r.arrays()
    assert a["x"].shape == (2000, 4)       # every step recorded
    for key in ("t", "x", "e", "phi_hat", "f"):
        assert np.array_equal(a[key], b[key]), key
    assert got["rms_e"] == ref["rms_e"] and got["rms_f"] == ref["rms_f"]


def test_jacobi_lags_one_step_as_a_replay_says(fmu_dir, tmp_path):
    """Jacobi: the plant gets tau of the step before, K u_{k-1} (tau = K·0 at the start), nothing else changes."""
    ssd = system_folder(tmp_path, fmu_dir)
    scen = sc.load(ssp_scenario(tmp_path / "j.toml", ssd, 1.0, 'coupling = "jacobi"\n'))
    _, rec, _, _ = execute(scen, 0)
    a = rec.arrays()
    u, x = a["u"], a["x"]
    h = scen.run.step
    names = [f"{v}{i}" for v in ("u", "x", "f") for i in range(1, 5)]
    with FMUPlant(fmu_dir["four_state_fmi2"], names[:4], names[4:8], names[8:]) as plant:
        xs = [plant.reset(X0).copy()]
        held = np.zeros(4)
        for k in range(len(x) - 1):
            xs.append(plant.step(0.0 + k * h, h, K * held).copy())
            held = u[k]
    assert np.array_equal(np.array(xs), x)
    _, rec_gs, _, _ = execute(sc.load(ssp_scenario(tmp_path / "g.toml", ssd, 1.0)), 0)
    assert not np.array_equal(rec_gs.arrays()["x"][2:], x[2:])     # the lag shows: the couplings differ


def test_model_exchange_in_a_sub_system_equals_the_single_me_fmu(fmu_dir, tmp_path):
    """Nested: root cmd -> sub.c -> actuator (CS) -> plant (ME) -> sub.y -> root y; the actuator steps first,
    its tau held over the plant's RK4 step: the single ME FMU with input_scale = K, bit for bit."""
    ssd = system_folder(tmp_path, fmu_dir, nested_me(), resources=True)
    ctrl = {"inputs": [f"cmd{i}" for i in range(1, 5)], "states": [f"y{i}" for i in range(1, 5)],
            "drift": [f"sub.plant.f{i}" for i in range(1, 5)]}
    scen = sc.load(ssp_scenario(tmp_path / "me.toml", ssd, 1.0, ctrl=ctrl))
    _, rec_s, out_s, s = execute(scen, 0)
    _, rec_r, out_r, _ = execute(single_fmu(tmp_path, fmu_dir["four_state_fmi3"], 1.0, "me"), 0)
    assert out_s.status == out_r.status
    a, b = rec_s.arrays(), rec_r.arrays()
    for key in ("x", "e", "phi_hat", "f"):
        assert np.array_equal(a[key], b[key]), key


def test_two_model_exchange_components_are_integrated_together(fmu_dir, tmp_path):
    """A.x_i -> B.u_i, both ME: one RK4 over the 8 states with the connection evaluated at every stage,
    against the same RK4 written out here over f(x) + u + d."""
    from tests.fmu_access import rhs
    from tests.ssp_text import HEAD, component, connection

    n = range(1, 5)
    text = (HEAD.format(version="2.0") + '<ssd:System name="two"><ssd:Elements>'
            + component("a", "four_state_fmi2.fmu", [f"u{i}" for i in n], [f"x{i}" for i in n], "ModelExchange")
            + component("b", "four_state_fmi3.fmu", [f"u{i}" for i in n], [f"x{i}" for i in n], "ModelExchange")
            + "</ssd:Elements><ssd:Connections>" + "".join(connection("a", f"x{i}", "b", f"u{i}") for i in n)
            + "</ssd:Connections></ssd:System></ssd:SystemStructureDescription>")
    ssd = system_folder(tmp_path, fmu_dir, text)
    plant = SSPPlant(ssd, [f"a.u{i}" for i in n], [f"a.x{i}" for i in n] + [f"b.x{i}" for i in n])
    h, u = 0.01, np.array([0.3, -0.7, 1.1, -0.2])
    y = plant.reset(np.r_[X0, X0]).copy()

    def F(t, z):
        return np.r_[rhs(t, z[:4], u), rhs(t, z[4:], z[:4])]
    z = np.r_[X0, X0]
    for k in range(20):
        t = k * h
        k1 = F(t, z); k2 = F(t + h / 2, z + k1 * (h / 2)); k3 = F(t + h / 2, z + k2 * (h / 2)); k4 = F(t + h, z + k3 * h)
        z = z + (((k1 + k2 * 2.0) + k3 * 2.0) + k4) * (h / 6)
        y = plant.step(t, h, u)
    np.testing.assert_allclose(y, z, rtol=1e-13, atol=1e-13)
    plant.close()


def test_the_system_meets_the_plant_contract(fmu_dir, tmp_path):
    ssd = system_folder(tmp_path, fmu_dir)
    check_plant(SSPPlant(ssd, CTRL["inputs"], CTRL["states"], CTRL["drift"]))
    check_plant(SSPPlant(ssd, CTRL["inputs"], CTRL["states"], CTRL["drift"], SSPOptions(coupling="jacobi")))
    nested = system_folder(tmp_path / "n", fmu_dir, nested_me(), resources=True)
    check_plant(SSPPlant(nested, [f"cmd{i}" for i in range(1, 5)], [f"sub.plant.x{i}" for i in range(1, 5)]))


def test_gauss_seidel_order_follows_feed_through_not_the_ssd_order(fmu_dir, tmp_path):
    """The SSD lists the plant first; the actuator (tau feeds through from u) still steps first."""
    from fmus.systems import actuator_system

    text = actuator_system()
    a, p = text.index("<ssd:Component name=\"actuator\""), text.index("<ssd:Component name=\"plant\"")
    end = text.index("</ssd:Elements>")
    swapped = text[:a] + text[p:end] + text[a:p] + text[end:]
    ssd = system_folder(tmp_path, fmu_dir, swapped)
    with SSPPlant(ssd, CTRL["inputs"], CTRL["states"]) as plant:
        assert plant.components == ("plant", "actuator") and plant.order == ("actuator", "plant")
    with SSPPlant(ssd, CTRL["inputs"], CTRL["states"],
                  options=SSPOptions(no_feedthrough=[f"actuator.tau{i}" for i in range(1, 5)])) as plant:
        assert plant.order == ("actuator", "plant")     # a soft edge still orders them when nothing is cyclic
