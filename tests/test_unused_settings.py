"""Valid settings the run does not read are listed (the CLI warns), defaults and resolved files never."""

import pytest

from cosim.config import scenario as sc
from cosim.config.unused import unused_settings, without_unused


def test_the_paper_scenario_and_its_resolved_file_have_no_unused_settings(tmp_path):
    s = sc.Scenario()
    assert unused_settings(s) == []
    path = tmp_path / "resolved.toml"
    path.write_text(sc.dumps(s.replace(run__seed=3, plant__d_amp=0.2)))
    assert unused_settings(sc.load(path)) == []


@pytest.mark.parametrize("plant,interface,fragment", [
    ({"inputs": ["u"]}, None, "plant.inputs is set but plant.kind is \"four_state\""),
    ({"max_archive_members": 5}, None, "plant.max_archive_members is set but plant.kind"),
    ({"kind": "fmu", "fmu": "p.fmu", "inputs": ["u"], "states": ["x"], "d_amp": 0.3}, None,
     "plant.d_amp is set but applies to the built-in plant only"),
    ({"kind": "fmu", "fmu": "p.fmu", "inputs": ["u"], "states": ["x"], "integrator": "euler", "interface": "cs"},
     None, "plant.integrator is set but the FMU runs as co-simulation"),
    ({"kind": "fmu", "fmu": "p.fmu", "inputs": ["u"], "states": ["x"], "n_substeps": 4}, "cs",
     "plant.n_substeps is set but the FMU runs as co-simulation"),
    ({"x0": [1, 2, 3, 4], "x0_low": -1.0}, None, "plant.x0_low is set but plant.x0 gives the initial state"),
])
def test_unused_settings_are_named(plant, interface, fragment):
    s = sc.from_dict({"plant": plant})
    found = unused_settings(s, interface)
    assert len(found) == 1 and fragment in found[0][1], found
    assert found[0][1].startswith(f"plant.{found[0][0]} ")
    cleaned = without_unused(s, interface)
    assert unused_settings(cleaned, interface) == []
    assert getattr(cleaned.plant, found[0][0]) == getattr(sc.PlantConfig(), found[0][0])


def test_maps_and_limits_are_used_by_the_built_in_plant_but_state_maps_are_not():
    s = sc.from_dict({"plant": {"u_max": [5.0], "u_min": [-5.0], "input_scale": [2.0]}})
    assert unused_settings(s) == []
    found = unused_settings(sc.from_dict({"plant": {"state_scale": [2.0]}}))
    assert [key for key, _ in found] == ["state_scale"]


def test_solver_keys_are_used_by_model_exchange():
    s = sc.from_dict({"plant": {"kind": "fmu", "fmu": "p.fmu", "inputs": ["u"], "states": ["x"], "n_substeps": 4}})
    assert unused_settings(s, "me") == []
