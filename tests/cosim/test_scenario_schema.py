"""The schema of ``scenarios.toml`` (:class:`cosim.study.scenarios.ScenarioFile`): every refusal is
one line naming the file, the table and the key; the experiment file is given to ``plan``."""

from __future__ import annotations

from importlib import resources
from pathlib import Path

import pytest

from cosim.study import api
from cosim.study.scenarios import SCENARIO_FILE, ScenarioError, load_scenarios

ROOT = Path(__file__).resolve().parents[2]
TEXT = (ROOT / "cosim" / "study" / "scenarios.toml").read_text()

BAD = [
    ("wrong type, defaults", "seed = 1 ", 'seed = "1" ',
     "s.toml: [defaults]: seed must be an integer, got '1'"),
    ("wrong type, bool for a number", "limit = 20.0", "limit = true",
     "s.toml: envelope entry 1: limit must be a number > 0, got True"),
    ("wrong type, scenario name", 'name = "nominal"', "name = 1",
     "s.toml: scenario I: name must be a string, got 1"),
    ("wrong type, drop", 'drop = ["L1Velocity", "L1FlightPath", "L1Pitch"]', 'drop = "L1Pitch"',
     "s.toml: controller baseline: drop must be a list of component names, got 'L1Pitch'"),
    ("wrong type, drop entry", 'drop = ["L1Velocity", "L1FlightPath", "L1Pitch"]', "drop = [1]",
     "s.toml: controller baseline: drop must be a list of component names, got [1]"),
    ("wrong type, controller start values", "drop = []", "drop = []\nstart_values = 3",
     's.toml: controller augmented: start_values must be a table of "Component.variable" = '
     'value, got 3'),
    ("wrong type, scenario start value", '"HypersonicVehicle.reduced_control" = true',
     '"HypersonicVehicle.reduced_control" = "yes"',
     "s.toml: scenario V: start value 'HypersonicVehicle.reduced_control' must be a number or "
     "boolean, got 'yes'"),
    ("wrong type, a table", "[defaults]\n", "defaults = 3\n[unused]\n",
     "s.toml: [defaults] must be a table, got 3"),
    ("wrong type, a scenario table", "[scenarios.II]\nname = \"aerodynamic uncertainty\"\n"
     "[scenarios.II.start_values]\n", "[scenarios]\nII = 2\n[scenarios.x]\nname = \"x\"\n",
     "s.toml: scenario II must be a table, got 2"),
    ("unknown key, top level", "[defaults]", "[defualts]",
     "s.toml: unknown key(s) defualts (allowed: controllers, defaults, envelope, "
     "generalization, judgment, linear_margins, montecarlo, scenarios, severity_map, study)"),
    ("unknown key, scenario", 'name = "nominal"', 'name = "nominal"\ntitle = "x"\nnote = 1',
     "s.toml: scenario I: unknown key(s) note, title (allowed: name, start_values)"),
    ("unknown key, defaults", "seed = 1 ", "seed = 1\nsed = 2 ",
     "s.toml: [defaults]: unknown key(s) sed (allowed: seed, step, t_end)"),
    ("missing key, scenario name", 'name = "input disturbances"\n', "",
     "s.toml: scenario III: missing key 'name'"),
    ("missing key, envelope limit", "limit = 2000.0\n", "",
     "s.toml: envelope entry 2: missing key 'limit'"),
    ("misspelt table", "[controllers.baseline]", "[controller.baseline]",
     "s.toml: unknown key(s) controller (allowed: controllers, defaults, envelope, "
     "generalization, judgment, linear_margins, montecarlo, scenarios, severity_map, study)"),
    ("random switch", '"HypersonicVehicle.input_disturbance",\n', '"input_disturbance",\n',
     "s.toml: [montecarlo]: random_switches entry 'input_disturbance' is not "
     "Component.variable"),
    ("scenario start value key", '"HypersonicVehicle.parametric_variation" = true\n\n[scenarios.V]',
     '"parametric_variation" = true\n\n[scenarios.V]',
     "s.toml: scenario IV: start value 'parametric_variation' is not Component.variable"),
    ("envelope minus", 'minus = "ReferenceGenerator.V_ref"', 'minus = "V_ref"',
     "s.toml: envelope entry 2: minus 'V_ref' is not Component.variable"),
    ("non-positive step", "step = 0.01", "step = 0.0",
     "s.toml: [defaults]: step must be a number > 0, got 0.0"),
]


@pytest.mark.parametrize("case, old, new, msg", BAD, ids=[b[0] for b in BAD])
def test_a_malformed_scenario_file_is_refused_in_one_line(tmp_path, case, old, new, msg):
    assert old in TEXT, case
    bad = tmp_path / "s.toml"
    bad.write_text(TEXT.replace(old, new, 1))
    with pytest.raises(ScenarioError) as info:
        load_scenarios(bad)
    assert str(info.value) == msg


def test_a_missing_table_is_named(tmp_path):
    bad = tmp_path / "s.toml"
    bad.write_text('[scenarios.I]\nname = "nominal"\n')
    with pytest.raises(ScenarioError) as info:
        load_scenarios(bad)
    assert str(info.value) == "s.toml: missing key 'controllers'"


def test_an_unreadable_file_is_refused_in_one_line(tmp_path):
    bad = tmp_path / "s.toml"
    bad.write_text("[scenarios.I\n")
    with pytest.raises(ScenarioError) as info:
        load_scenarios(bad)
    assert str(info.value).startswith(f"{bad}: ") and "\n" not in str(info.value)


def test_the_packaged_file_is_package_data():
    assert SCENARIO_FILE == Path(str(resources.files("cosim.study") / "scenarios.toml"))
    assert load_scenarios() is load_scenarios(SCENARIO_FILE)


def test_plan_reads_the_experiment_file_it_is_given(tmp_path, real_ssp):
    """A scenario VII, a shorter default horizon and no envelope exist in the given file only."""
    text = TEXT.replace("t_end = 300.0", "t_end = 2.0", 1).replace(
        "[scenarios.I]", '[scenarios.VII]\nname = "seventh"\n[scenarios.I]', 1)
    head, sep, tail = text.partition("# Start values that switch on a seeded process")
    own = tmp_path / "experiment.toml"
    own.write_text(head.split("[[envelope]]")[0] + sep + tail)
    specs, options = api.plan(["VII"], ["baseline"], ssp=real_ssp, experiment=own)
    assert [s.scenario for s in specs] == ["VII"] and options["t_end"] == 2.0
    assert options["scenario_names"] == {"VII": "seventh"} and specs[0].envelope.checks == ()
    with pytest.raises(ScenarioError, match="unknown scenario 'VII'"):
        api.plan(["VII"], ["baseline"], ssp=real_ssp)
