"""Controller configurations with start values (``[controllers.X.start_values]``)."""

import re
from pathlib import Path

import numpy as np
import pytest

from cosim.common.types import ConfigError
from cosim.study import api
from cosim.study.scenarios import ScenarioError, load_scenarios

ROOT = Path(__file__).resolve().parents[2]
TEXT = (ROOT / "cosim" / "study" / "scenarios.toml").read_text()
SAT_KEY = '"L1Velocity.saturation_aware" = true'


def test_the_saturation_aware_configuration_is_data():
    book = load_scenarios()
    sat = book.controller("augmented-sat")
    assert sat.beyond_paper and sat.drop == ()
    assert dict(sat.start_values) == {"L1Velocity.saturation_aware": True,
                                      "L1Velocity.hedge_reference": False,
                                      "L1Velocity.allocation_gain": 0.5,
                                      "L1Velocity.allocation_onset": 0.81,
                                      "L1Velocity.preemptive_gain": 0.25}
    for key in ("baseline", "augmented"):
        assert not book.controller(key).beyond_paper
        assert dict(book.controller(key).start_values) == {}


@pytest.mark.parametrize("old, new, msg", [
    ("\nbeyond_paper = true", "\nbeyond_papr = true", "unknown key(s) beyond_papr"),
    ("\nbeyond_paper = true", '\nbeyond_paper = "yes"', "beyond_paper must be true or false"),
    (SAT_KEY, '"L1Velocity_saturation_aware" = true', "is not Component.variable"),
    (SAT_KEY, '"L1Velocity.saturation_aware" = "on"', "must be a number or boolean"),
    ('drop = ["L1Velocity", "L1FlightPath", "L1Pitch"]',
     'drop = ["L1Velocity", "L1FlightPath", "L1Pitch"]\nstart_values = { "L1Pitch.k" = 1.0 }',
     "sets a component the configuration drops"),
])
def test_malformed_controller_tables_are_refused(tmp_path, old, new, msg):
    assert old in TEXT
    bad = tmp_path / "s.toml"
    bad.write_text(TEXT.replace(old, new, 1))
    with pytest.raises(ScenarioError, match=re.escape(msg)) as info:
        load_scenarios(bad)
    assert "\n" not in str(info.value)


@pytest.mark.parametrize("target, msg", [
    ('"L1Pich.saturation_aware" = true', "no component 'L1Pich'"),
    ('"L1Pitch.saturation_awar" = true', "L1Pitch has no settable variable 'saturation_awar'"),
    ('"L1Pitch.q_c" = 0.1', "is connected"),
    ('"L1Pitch.k" = -1.0', "out of range"),
])
def test_unknown_component_or_variable_in_controller_start_values(tmp_path, real_ssp, target,
                                                                  msg):
    bad = tmp_path / "s.toml"
    bad.write_text(TEXT.replace(SAT_KEY, target, 1))
    with pytest.raises(ConfigError, match=re.escape(msg)) as info:
        api.plan(["I"], ["augmented-sat"], t_end=1.0, ssp=real_ssp, engine="direct",
                 experiment=bad)
    text = str(info.value)
    assert "\n" not in text and text.startswith("controller augmented-sat: ")


@pytest.mark.parametrize("old, new", [
    ('"L1Velocity.allocation_onset" = 0.81', '"L1Velocity.allocation_onset" = 1.5'),
    ('"L1Velocity.allocation_onset" = 0.81', '"L1Velocity.allocation_onset" = 0.0'),
    ('"L1Velocity.preemptive_gain" = 0.25', '"L1Velocity.preemptive_gain" = -0.3'),
    ('"L1Velocity.allocation_gain" = 0.5', '"L1Velocity.allocation_gain" = -0.5'),
])
def test_out_of_range_allocation_settings_are_refused(tmp_path, real_ssp, old, new):
    """The S7 parameters' bounds are declared in the FMU: a bad value in the configuration is
    refused in one line before anything runs."""
    assert old in TEXT
    bad = tmp_path / "s.toml"
    bad.write_text(TEXT.replace(old, new, 1))
    with pytest.raises(ConfigError, match="out of range") as info:
        api.plan(["I"], ["augmented-sat"], t_end=1.0, ssp=real_ssp, engine="direct",
                 experiment=bad)
    text = str(info.value)
    assert "\n" not in text and text.startswith("controller augmented-sat: ")
    assert new.split('"')[1] in text


def test_overrides_win_over_controller_start_values(real_ssp):
    specs, _ = api.plan(["I"], ["augmented", "augmented-sat"], t_end=1.0, ssp=real_ssp,
                        engine="direct", overrides={"L1Velocity.saturation_aware": False,
                                                    "L1Pitch.k": 7.0})
    assert [s.start_values.get("L1Velocity.saturation_aware") for s in specs] == [False, False]
    assert [s.start_values.get("L1Pitch.k") for s in specs] == [7.0, 7.0]
    specs, _ = api.plan(["I"], ["augmented", "augmented-sat"], t_end=1.0, ssp=real_ssp,
                        engine="direct")
    assert "L1Velocity.saturation_aware" not in specs[0].start_values
    assert specs[1].start_values["L1Velocity.saturation_aware"] is True


def test_unsaturated_run_of_augmented_sat_equals_augmented(real_ssp):
    """Scenario I never reaches an actuator limit: the saturation-aware law is the paper's."""
    paper = api.run("I", "augmented", t_end=5.0, ssp=real_ssp, engine="direct")
    sat = api.run("I", "augmented-sat", t_end=5.0, ssp=real_ssp, engine="direct")
    assert paper.status == sat.status == "ok"
    assert set(paper.signals) == set(sat.signals)
    for name, values in paper.signals.items():
        assert np.array_equal(values, sat.signals[name]), name
    assert not np.any(sat["q_h"])


#: An elevator fault (50 % at 1 s) that drives the command into its limit within seconds.
EARLY_ELEVATOR_FAULT = {"HypersonicVehicle.reduced_control": True,
                        "HypersonicVehicle.delta_e_fault_time": 1.0,
                        "HypersonicVehicle.delta_e_effectiveness": 0.5,
                        "HypersonicVehicle.Phi_fault_time": 1000.0}


def test_saturated_run_of_augmented_sat_engages_the_allocation(real_ssp):
    """An early elevator fault (50 % at 1 s) that drives the command into the limit: the
    thrust allocation engages (the commands differ from the paper's law from then on) and the
    run stays in the envelope, where the paper's law leaves it."""
    faults = EARLY_ELEVATOR_FAULT
    sat = api.run("I", "augmented-sat", t_end=8.0, ssp=real_ssp, engine="direct",
                  overrides=faults)
    paper = api.run("I", "augmented", t_end=8.0, ssp=real_ssp, engine="direct",
                    overrides=faults)
    assert sat.status == "ok", sat.message
    assert paper.status == "unstable"                             # the paper's law loses it
    assert np.max(np.abs(sat["delta_e_c"])) > 0.5236              # the limit was reached
    n = len(paper.time)
    differ = sat["Phi_c"][:n] != paper["Phi_c"]
    assert differ.any() and sat.time[int(np.argmax(differ))] > 1.0  # identical until the fault


def test_preemptive_allocation_engages_before_the_elevator_limit(real_ssp):
    """S7 (design.md section 6): with the early elevator fault of the test above, the run of
    `augmented-sat` departs from the same configuration without S7 (``preemptive_gain = 0``)
    at a sample where the elevator command is in the band between the onset and the limit,
    i.e. before S6 could act; identical until then."""
    faults = EARLY_ELEVATOR_FAULT
    s7 = api.run("I", "augmented-sat", t_end=3.0, ssp=real_ssp, engine="direct",
                 overrides=faults)
    s6 = api.run("I", "augmented-sat", t_end=3.0, ssp=real_ssp, engine="direct",
                 overrides={**faults, "L1Velocity.preemptive_gain": 0.0})
    assert s7.status == s6.status == "ok"
    differ = s7["Phi_a"] != s6["Phi_a"]
    assert differ.any()
    k = int(np.argmax(differ))
    de_max = 0.5236
    de_c = np.abs(s6["delta_e_c"][:k + 1])
    assert de_c.max() > 0.8 * de_max                 # the band was entered
    assert de_c.max() <= de_max                      # but the limit not yet reached: S7, not S6
    assert s7.time[k] > 1.0
    for name in ("Phi_c", "delta_e_c", "V", "alpha"):
        assert np.array_equal(s7[name][:k], s6[name][:k]), name
