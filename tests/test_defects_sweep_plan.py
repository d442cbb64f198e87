"""Issue 29 item 6: a sweep too large is refused at once (--max-runs); planning is cheap per point and reports
its progress; the groups of axes it checks together are those the scenario's checks couple."""

import dataclasses
import inspect
import subprocess
import sys

import pytest

from cosim.config import scenario as sc
from cosim.config.sweep_keys import run_id, with_params
from cosim.config.sweep_plan import SCENARIO_READS, groups, plan
from cosim.errors import ConfigError
from cosim.studies.sweep_cli import plan_report

BASE = sc.Scenario().replace(run__duration=0.05, run__steady_from=0.02)
GAMMA = "controller.lbkan.gamma"


def cli(*args):
    return subprocess.run([sys.executable, "-m", "cosim.cli", "sweep", *args], capture_output=True, text=True)


def test_too_many_runs_are_refused_from_the_axis_lengths_before_any_point_is_checked():
    # -1 is not a valid gain: had the planner started, that would be the error.
    axes = {GAMMA: [-1.0] + [1.0 + i for i in range(999)], "controller.k_e": [1.0 + i for i in range(1000)]}
    with pytest.raises(ConfigError, match=r"the sweep has 1,000,000 runs \(axes of 1000 x 1000 values, 1 seeds, "
                                          r"1 controllers\), more than --max-runs 100,000; give --max-runs 1000000"):
        plan(BASE, axes, "product", ["lbkan"], [0], max_runs=100_000)
    # Another controller's axis does not multiply its runs: 2 x 1000 + 1000 x 1000 x ... counted per controller.
    with pytest.raises(ConfigError, match="the sweep has 2,002 runs"):
        plan(BASE, {GAMMA: list(range(1, 1001))}, "product", ["lbkan", "lqr"], [0, 1], max_runs=2001)


def test_the_cli_refuses_a_million_points_at_once(tmp_path):
    values = ",".join(str(1 + i) for i in range(1000))
    res = cli("--set", f"{GAMMA}={values}", "--set", f"controller.k_e={values}", "--out", str(tmp_path / "o"))
    lines = res.stderr.strip().splitlines()
    assert res.returncode == 2 and len(lines) == 1, res.stderr
    assert "the sweep has 1,000,000 runs" in lines[0] and "more than --max-runs 100,000" in lines[0]
    assert not (tmp_path / "o").exists()
    res = cli("--duration", "0.05", "--set", f"{GAMMA}=2,3", "--runs", "2", "--max-runs", "3",
              "--out", str(tmp_path / "o"))
    assert res.returncode == 2 and "the sweep has 4 runs" in res.stderr and "--max-runs 3" in res.stderr


def test_planning_reports_progress_above_ten_thousand_points(capsys):
    calls = []
    specs = plan(BASE, {GAMMA: [1.0 + i for i in range(150)], "run.step": [0.001 * (1 + i / 1000) for i in range(100)]},
                 "product", ["lbkan"], [0, 1], progress=lambda done, total: calls.append((done, total)))
    assert len(specs) == 30_000
    assert calls[0] == (20_000, 30_000) and calls[-1] == (30_000, 30_000)
    assert [d for d, _ in calls] == sorted(d for d, _ in calls)
    assert plan(BASE, {GAMMA: [2, 3]}, "product", ["lbkan"], [0], progress=lambda *a: calls.append(a)) and \
        calls[-1] == (30_000, 30_000)                 # 2 points: no report
    report = plan_report(sys.stdout)
    for done in range(0, 30_001, 1000):
        report(done, 30_000)
    out = capsys.readouterr().out.splitlines()
    assert len(out) == 10 and out[-1].startswith("lbkan-fmu: planning the sweep: 30,000 of 30,000 runs (")


def test_ids_and_values_are_those_of_every_point_built_alone():
    axes = {GAMMA: [2, 4.5], "controller.k_e": [5, 11], "run.step": [0.001, 0.002],
            "plant.integrator": ["rk4", "euler"], "controller.lbkan.grid_ranges": [[[-8, 8], [-2, 2], [-2, 2]]]}
    specs = plan(BASE, axes, "product", ["lbkan", "lqr"], [0, 7])
    assert len(specs) == 2 * 2 * 2 * 2 * 2 + 2 * 2 * 2 * 2        # lqr reads neither gamma nor grid_ranges
    for s in specs:
        assert s.id == run_id(s.controller, s.seed, s.params)
        alone = with_params(BASE, s.controller, s.params)
        for key, value in s.params:
            node = sc.to_dict(alone)
            for part in key.split("."):
                node = node[part]
            assert node == value and type(node) is type(value), (key, value)


def test_coupled_axes_are_checked_together():
    # step and duration are checked together (duration >= step): the bad pair is found.
    with pytest.raises(ConfigError, match=r"sweep point run.step=0.1, run.duration=0.05: .*run.duration: must be "
                                          r"at least one step"):
        plan(BASE, {"run.step": [0.001, 0.1], GAMMA: [2, 3], "run.duration": [1.0, 0.05]}, "product", ["lbkan"], [0])
    # widths (checked with the plant) and the plant's keys are one group, gamma's table another.
    assert groups(BASE, [GAMMA, "controller.k_e", "run.step", "plant.x0_low", "controller.lbkan.widths",
                         "run.duration", "controller.lqr.q", "reference.offset"]) == \
        [[GAMMA, "plant.x0_low", "controller.lbkan.widths", "controller.lqr.q"], ["controller.k_e"],
         ["run.step", "run.duration"], ["reference.offset"]]


class _Spy:
    """Records the dotted names read from a scenario (leaves: what is not a dataclass)."""

    def __init__(self, obj, path, seen):
        self._obj, self._path, self._seen = obj, path, seen

    def __getattr__(self, name):
        value = getattr(self._obj, name)
        path = f"{self._path}.{name}" if self._path else name
        if dataclasses.is_dataclass(value):
            return _Spy(value, path, self._seen)
        if inspect.ismethod(value) and value.__self__ is self._obj:     # a table's own check: record its reads
            return value.__func__.__get__(self)
        self._seen.add(path)
        return value


@pytest.mark.parametrize("scen", [
    sc.Scenario(),
    sc.from_dict({"controller": {"lqr": {"a": [[0.0] * 4] * 4, "b": [[1.0] * 4] * 4, "x_op": [0.0] * 4}}}),
    sc.from_dict({"plant": {"kind": "fmu", "fmu": "p.fmu", "inputs": ["u"], "states": ["x"]}}),
])
def test_the_checks_across_tables_read_only_the_declared_keys(scen):
    seen = set()
    sc.Scenario.__post_init__(_Spy(scen, "", seen))
    assert seen and all(any(k == r or k.startswith(r + ".") for r in SCENARIO_READS) for k in seen), seen


def test_a_dry_run_plans_and_writes_nothing(tmp_path):
    res = cli("--dry-run", "--set", f"{GAMMA}=2,3", "--set", "controller.k_e=5,11", "--controllers", "lbkan,lqr",
              "--runs", "2", "--out", str(tmp_path / "o"))
    assert res.returncode == 0, res.stderr
    assert res.stdout.startswith("12 runs planned: controller.lbkan.gamma (2), controller.k_e (2), product; "
                                 "controllers lbkan, lqr; 2 seeds per point (--dry-run: nothing run, nothing written)")
    assert not (tmp_path / "o").exists()
