"""design.md section 5 reads the campaign's authority verdicts (cosim/study/design_report.py)."""

from __future__ import annotations

from cosim.study.design_report import _authority_reading, _campaign_lines

HEAD = "seed,scenario,controller,status,t_unstable,authority\n"


def test_reading_counts_verdicts_and_answers_the_controllability_reading(tmp_path):
    p = tmp_path / "runs.csv"
    p.write_text(HEAD + "1,VI,augmented,unstable,201.00,controller-lost\n"
                 "2,VI,augmented,ok,,\n")
    assert "finds 0 of the 1 losses" in _authority_reading(p)
    assert "every loss happened with a trim within reach" in _authority_reading(p)
    p.write_text(HEAD + "1,VI,augmented,unstable,201.00,controller-lost\n"
                 "2,VI,augmented,unstable,202.00,authority-limited\n")
    assert "finds 1 of the 2" in _authority_reading(p) and "the other losses" in \
        _authority_reading(p)
    assert "| VI | augmented | 2 | 0 | 1 / 1 | 1: unstable at 201.00, 2: unstable at 202.00 A |" \
        in _campaign_lines(p)
    p.write_text(HEAD + "2,VI,augmented,unstable,202.00,authority-limited\n")
    assert "every loss is at the controllability limit" in _authority_reading(p)
    p.write_text("seed,scenario,controller,status,t_unstable\n1,VI,augmented,unstable,201.00\n")
    assert "has no authority test" in _authority_reading(p)
    p.write_text(HEAD + "1,VI,augmented,ok,,\n")
    assert _authority_reading(p) == "The campaign lost no run."
