"""The envelope's table text, findings and campaign authority input (pure, no runs but one)."""

from __future__ import annotations

import pytest

from cosim.common.types import ConfigError
from cosim.study.envelope.campaign_authority import lost_rows, rerun_and_classify, summary
from cosim.study.envelope.command import findings, margin_text, table_csv
from cosim.study.envelope.delay_margin import Bracket


def _row(s, c, m):
    return {"scenario": s, "controller": c, "margin_s": m, "searched_up_to_s": "0.50",
            "runs": 6, "engine": "direct"}


def test_margin_text_and_csv():
    b = Bracket(50)
    b.update({50: False})
    assert margin_text(b, 0.01) == ">0.50"
    b = Bracket(50)
    b.update({3: True, 2: False})
    assert margin_text(b, 0.01) == "0.03"
    assert table_csv([_row("I", "baseline", "0.23")]).splitlines() == [
        "scenario,controller,margin_s,verdict_at_margin,margin_departure_s,linear_condition,"
        "linear_margin_s,agreement,searched_up_to_s,runs,engine",
        "I,baseline,0.23,,,,,,0.50,6,direct"]


def test_findings_count_only_scenarios_both_controllers_hold():
    rows = [_row("I", "baseline", "0.23"), _row("I", "augmented", "0.04"),
            _row("II", "baseline", "0.10"), _row("II", "augmented", ">0.50"),
            _row("V", "baseline", "0.00"), _row("V", "augmented", "0.03")]
    text = "\n".join(findings(rows, 0.5))
    assert "Of the 2 scenario(s)" in text and "reduces the time-delay margin in 1 (I)" in text
    assert "increases it in 1" in text and "mixed" in text
    assert "Scenario V: the baseline run is lost already without delay; the augmented margin " \
           "is 0.03 s." in text
    only_lower = "\n".join(findings(rows[:2], 0.5))
    assert "the same direction as here" in only_lower


def test_findings_state_a_third_configuration_against_augmented():
    rows = [_row("I", "baseline", "0.23"), _row("I", "augmented", "0.04"),
            _row("I", "augmented-sat", "0.05"), _row("V", "augmented-sat", "0.00")]
    text = "\n".join(findings(rows, 0.5))
    assert "Of the 1 scenario(s)" in text  # the paper's comparison is unchanged
    assert "- Scenario I: augmented-sat margin 0.05 s (augmented 0.04 s)." in text
    assert "- Scenario V: augmented-sat margin 0.00 s (lost already without delay)." in text


def test_campaign_input_errors(tmp_path):
    with pytest.raises(ConfigError, match="no such file"):
        lost_rows(tmp_path / "runs.csv")
    bad = tmp_path / "bad.csv"
    bad.write_text("seed,scenario\n1,VI\n")
    with pytest.raises(ConfigError, match="missing column.*controller"):
        lost_rows(bad)


def test_a_rerun_that_does_not_reproduce_the_loss_is_refused(build_dir, tmp_path):
    runs = tmp_path / "runs.csv"
    runs.write_text("seed,scenario,controller,status,t_unstable\n1,I,baseline,ok,\n"
                    "1,I,baseline,unstable,1.50\n")
    rows = lost_rows(runs)
    assert len(rows) == 1
    with pytest.raises(ConfigError, match="gave ok .* campaign says unstable at 1.5"):
        rerun_and_classify(rows, t_end=2.0, ssp=build_dir / "HypersonicL1.ssp")


def test_summary_counts_verdicts():
    rows = [{"seed": seed, "scenario": "VI", "controller": "augmented", "verdict": v,
             "t_unstable": "230.00", "t_no_return": nr, "elevator_margin_min_deg": m,
             "recovery": rec}
            for seed, v, nr, m, rec in (("1", "authority-limited", "229.50", "-1.0", "lost"),
                                         ("2", "controller-lost", "228.00", "2.5", "holds"),
                                         ("3", "controller-lost", "229.00", "3", "holds"))]
    assert summary(rows) == ["- scenario VI augmented: 3 lost, of which 1 authority-limited and "
                             "2 controller-lost; point of no return 0.50 .. 2.00 s before the "
                             "loss; smallest elevator static margin in the 10 s before it "
                             "-1.00 .. 3.00 deg; the recovery law, from 1 s before the point of "
                             "no return, holds the vehicle in 2 of 3 (seeds 2, 3)."]

def test_linear_notes_name_both_controllers_per_condition():
    from cosim.study.envelope.command import linear_notes

    rows = [{"condition": "nominal", "controller": "baseline", "delay_both_s": 0.21},
            {"condition": "nominal", "controller": "augmented", "delay_both_s": 0.03},
            {"condition": "only-one", "controller": "baseline", "delay_both_s": 0.1}]
    (note,) = linear_notes(rows)
    assert "nominal: baseline 0.21 s, augmented 0.03 s" in note
    assert "only-one: baseline 0.10 s" in note


def test_linear_notes_gain_factor_against_the_lower_gain_margin():
    from cosim.study.envelope.command import linear_notes

    rows = [{"condition": "c", "controller": "baseline", "loop": "delta_e", "delay_both_s": 0.2,
             "gain_margin_lower_dB": -3.2},
            {"condition": "c", "controller": "augmented", "loop": "delta_e",
             "delay_both_s": 0.03, "gain_margin_lower_dB": -9.3},
            {"condition": "c", "controller": "augmented", "loop": "Phi", "delay_both_s": 0.03,
             "gain_margin_lower_dB": float("-inf")}]
    _, line, caveat = linear_notes(rows, ("delta_e", 0.5, "elevator"))
    assert "gain factor 0.5 (-6.0 dB) on the delta_e loop" in line
    assert "baseline lower gain margin -3.2 dB: OUTSIDE" in line
    assert "augmented lower gain margin -9.3 dB: inside" in line
    assert "full-effectiveness trim" in caveat


def test_campaign_agreement_counts_differences_and_answers_design_md():
    from cosim.study.envelope.command import _campaign_agreement

    camp = {"rows": [{"seed": "1", "scenario": "VI", "controller": "augmented",
                      "authority": "controller-lost"},
                     {"seed": "2", "scenario": "VI", "controller": "augmented",
                      "authority": "controller-lost"}]}
    auth = [{"seed": "1", "scenario": "VI", "controller": "augmented",
             "verdict": "controller-lost"},
            {"seed": "2", "scenario": "VI", "controller": "augmented",
             "verdict": "authority-limited"}]
    agree, design = _campaign_agreement(auth, camp)
    assert "agree with the re-runs' in 1 of 2" in agree and "('2', 'VI', 'augmented')" in agree
    assert "finds 1 of 2 authority-limited" in design and "controller's" in design
    (design_only,) = _campaign_agreement(auth, {"rows": [{"seed": "1", "scenario": "VI",
                                                          "controller": "augmented"}]})
    assert design_only.startswith("`design.md` section 5")
