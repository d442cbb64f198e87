"""Issue 27 item 1, bad input of the second-order law: one line naming the file and key, exit 2.

And the keys that are right: ``[plant] order = 2`` on the built-in linear plant, ``positions`` /
``velocities`` in place of ``states``, the order-2 network widths ``len(ζ) … n``.
"""

from pathlib import Path

import pytest

from cosim import cli
from cosim.config import scenario as sc

DOUBLE_INTEGRATOR = """
[run]
duration = 0.01
[plant]
kind = "linear"
order = 2
a = [[0.0, 1.0], [0.0, 0.0]]
b = [[0.0], [1.0]]
"""

FMU_PLANT = """
[run]
duration = 0.01
[plant]
kind = "fmu"
fmu = "arm.fmu"
order = 2
inputs = ["tau1", "tau2"]
"""


def one_line_exit_2(capsys, tmp_path: Path, text: str, command=("run",), out: str = "out") -> str:
    """The one error line of ``lbkan-fmu <command> <scenario text> --out ...`` (exit 2, naming the file)."""
    path = tmp_path / "s.toml"
    path.write_text(text)
    code = cli.main([*command, str(path), "--out", str(tmp_path / out)])
    err = capsys.readouterr().err
    lines = [line for line in err.splitlines() if not line.startswith("lbkan-fmu: warning:")]
    assert code == 2 and len(lines) == 1 and "Traceback" not in err, err
    assert str(path) in lines[0]
    return lines[0]


@pytest.mark.parametrize("extra,fragment", [
    ('positions = ["q1", "q2"]\nvelocities = ["w1"]\n', "plant.velocities: expected one velocity per position (2), got 1"),
    ('positions = ["q1"]\nvelocities = ["w1"]\n', "plant.positions: expected one position per input (2: q̈ = f + B τ), got 1"),
    ('states = ["q1", "q2", "w1", "w2"]\n', "plant.states: an order-2 FMU plant names positions = [...] and velocities"),
    ('positions = ["q1", "q2"]\nvelocities = ["w1", "w2"]\nstates = ["q1"]\n', "plant.states: give positions and velocities, or states, not both"),
])
def test_positions_and_velocities_checked(capsys, tmp_path, extra, fragment):
    assert fragment in one_line_exit_2(capsys, tmp_path, FMU_PLANT + extra)


def test_positions_need_order_2(capsys, tmp_path):
    text = FMU_PLANT.replace("order = 2", "order = 1") + 'positions = ["q1", "q2"]\nvelocities = ["w1", "w2"]\n'
    assert "plant.positions: applies to kind = \"fmu\" with order = 2 only" in one_line_exit_2(capsys, tmp_path, text)


@pytest.mark.parametrize("alpha,fragment", [
    ("0.0", "controller.alpha: expected a number > 0 or one per position, all > 0, got 0.0"),
    ("-1.0", "controller.alpha: expected a number > 0"),
    ("[1.0, 2.0]", "controller.alpha: expected 1 or 1 values (one per position), got 2"),
])
def test_alpha_checked(capsys, tmp_path, alpha, fragment):
    assert fragment in one_line_exit_2(capsys, tmp_path, DOUBLE_INTEGRATOR + f"[controller]\nalpha = {alpha}\n")


@pytest.mark.parametrize("table", ['kind = "step"', 'kind = "square"'])
def test_step_and_square_refused_with_order_2(capsys, tmp_path, table):
    line = one_line_exit_2(capsys, tmp_path, DOUBLE_INTEGRATOR + f"[reference]\n{table}\n")
    assert "reference.kind:" in line and "has no second derivative (q̈d) for a second-order plant (order = 2)" in line


def test_linear_file_refused_with_order_2_derivative_columns_taken(capsys, tmp_path):
    (tmp_path / "ref.csv").write_text("t,xd1\n0,0\n1,1\n2,0\n")
    line = one_line_exit_2(capsys, tmp_path, DOUBLE_INTEGRATOR + '[reference]\nkind = "file"\nfile = "ref.csv"\n')
    assert "reference.file:" in line and "a linearly interpolated reference has no q̈d" in line
    (tmp_path / "ref2.csv").write_text("t,xd1,xd_dot1\n0,0,1\n1,1,0\n2,0,-1\n")
    scen = sc.load(_write(tmp_path, DOUBLE_INTEGRATOR + '[reference]\nkind = "file"\nfile = "ref2.csv"\n'))
    assert scen.plant.order == 2 and scen.reference.kind == "file"


@pytest.mark.parametrize("table,fragment", [
    ("[controller.lbkan]\nwidths = [3, 6, 1]\ngrid_ranges = [[-8.0, 8.0], [-2.0, 2.0]]\n",
     "controller.lbkan.widths: expected the first width len(ζ) = 2 (network_input = 'state') and the last n = 1"),
    ("[controller]\nnetwork_input = \"state+reference\"\n[controller.lbdnn]\nwidths = [2, 5, 1]\n",
     "controller.lbdnn.widths: expected the first width len(ζ) = 5 (network_input = 'state+reference')"),
    ("[controller]\nnetwork_input = \"reference\"\n", "controller.network_input: expected one of 'state', 'state+reference'"),
])
def test_network_widths_are_zeta_to_n(capsys, tmp_path, table, fragment):
    assert fragment in one_line_exit_2(capsys, tmp_path, DOUBLE_INTEGRATOR + table)


@pytest.mark.parametrize("plant,fragment", [
    ('a = [[1.0, 1.0], [1.0, 0.0]]\nb = [[0.0], [1.0]]', "plant.a: expected the first 1 rows [0 I] for order = 2"),
    ('a = [[0.0, 1.0], [0.0, 0.0]]\nb = [[1.0], [1.0]]', "plant.b: expected the first 1 rows zero for order = 2"),
    ('a = [[0.0, 1.0], [0.0, 0.0]]\nb = [[0.0, 0.0], [1.0, 0.0]]', "plant.b: expected a 2x1 matrix for order = 2"),
    ('a = [[0.0]]\nb = [[1.0]]', "plant.a: expected a 2n x 2n matrix for order = 2"),
])
def test_linear_plant_of_order_2_checked(capsys, tmp_path, plant, fragment):
    assert fragment in one_line_exit_2(capsys, tmp_path, DOUBLE_INTEGRATOR.replace(
        'a = [[0.0, 1.0], [0.0, 0.0]]\nb = [[0.0], [1.0]]', plant))


def test_four_state_is_first_order(capsys, tmp_path):
    line = one_line_exit_2(capsys, tmp_path, "[plant]\norder = 2\n")
    assert "plant.order: the four_state plant is first order" in line


def test_order_2_defaults():
    scen = sc.from_dict({"plant": {"kind": "linear", "order": 2, "a": [[0, 0, 1, 0], [0, 0, 0, 1], [1, 2, 3, 4],
                                                                       [5, 6, 7, 8]],
                                   "b": [[0, 0], [0, 0], [2, 0], [0, 1]]},
                         "controller": {"network_input": "state+reference", "alpha": [1.0, 3.0]}})
    assert (scen.plant.n, scen.plant.n_q, scen.plant.n_u) == (4, 2, 2)
    assert scen.controller.lbkan.widths == (10, 6, 4, 2) and scen.controller.lbdnn.widths == (10, 5, 5, 5, 2)
    assert scen.controller.alpha_values(2) == (1.0, 3.0)
    act = scen.plant.actuation()        # the controller's B is the lower block of b
    assert not act.identity and [list(row) for row in act.input_matrix] == [[2.0, 0.0], [0.0, 1.0]]


def _write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "ok.toml"
    path.write_text(text)
    return path


@pytest.mark.parametrize("text,fragment", [
    (DOUBLE_INTEGRATOR, "plant.order: cannot export the second-order law (order = 2)"),
    ("[controller]\nadapt = false\n", "controller.adapt: the exported controller always adapts"),
])
def test_export_refuses_what_the_c_generator_lacks(capsys, tmp_path, text, fragment):
    assert fragment in one_line_exit_2(capsys, tmp_path, text, ("fmu", "export"), "c.fmu")
