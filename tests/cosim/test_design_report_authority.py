"""design.md section 5 reads the campaign's authority verdicts (cosim/study/design_report.py):
the counts of :func:`loss_counts` and :func:`campaign_rows`, and the wording the template gives
them."""

from __future__ import annotations

from pathlib import Path

import pytest

from cosim.study.design_report import campaign_rows, design_report_text, loss_counts

HEAD = "seed,scenario,controller,status,t_unstable,authority\n"


def _runs(out: Path, text: str) -> Path:
    (out / "montecarlo").mkdir(exist_ok=True)
    path = out / "montecarlo" / "runs.csv"
    path.write_text(text)
    return path


def test_counts_of_the_losses(tmp_path):
    p = _runs(tmp_path, HEAD + "1,VI,augmented,unstable,201.00,controller-lost\n"
              "2,VI,augmented,unstable,202.00,authority-limited\n3,VI,augmented,ok,,\n")
    assert loss_counts(p) == {"lost": 2, "tested": True, "authority_limited": 1}
    (row,) = campaign_rows(p)
    low, high = row.pop("interval")
    assert row.pop("rate") == pytest.approx(2 / 3) and 0.2 < low < 2 / 3 < high < 0.95
    assert [row] == [{
        "scenario": "VI", "controller": "augmented", "runs": 3, "ok": 1, "lost": 2,
        "tested": True, "authority_limited": 1, "controller_lost": 1, "recovered": 0,
        "not_ok": [{"seed": "1", "status": "unstable", "t_unstable": "201.00",
                    "authority_limited": False},
                   {"seed": "2", "status": "unstable", "t_unstable": "202.00",
                    "authority_limited": True}]}]
    _runs(tmp_path, "seed,scenario,controller,status,t_unstable\n1,VI,augmented,unstable,201.00\n")
    assert loss_counts(p) == {"lost": 1, "tested": False, "authority_limited": 0}
    assert campaign_rows(p)[0]["tested"] is False


def test_reading_counts_verdicts_and_answers_the_controllability_reading(tmp_path):
    _runs(tmp_path, HEAD + "1,VI,augmented,unstable,201.00,controller-lost\n"
          "2,VI,augmented,ok,,\n")
    text = design_report_text(tmp_path)
    assert "finds 0 of the 1 departures" in text
    assert "every one had a trim within reach up to its point of no return" in text
    _runs(tmp_path, HEAD + "1,VI,augmented,unstable,201.00,controller-lost\n"
          "2,VI,augmented,unstable,202.00,authority-limited\n")
    text = design_report_text(tmp_path)
    assert "finds 1 of the 2" in text and "the others had a trim" in text
    assert ("| VI | augmented | 2 | 0 | 100.0 % [34.2 .. 100.0 %] | 1 / 1 | 0 | 1: unstable at "
            "201.00, 2: unstable at 202.00 A |") in text
    _runs(tmp_path, HEAD + "2,VI,augmented,unstable,202.00,authority-limited\n")
    assert "every loss is at the controllability limit" in design_report_text(tmp_path)
    _runs(tmp_path, "seed,scenario,controller,status,t_unstable\n1,VI,augmented,unstable,201.00\n")
    assert "has no authority test" in design_report_text(tmp_path)
    _runs(tmp_path, HEAD + "1,VI,augmented,ok,,\n")
    assert "\n\nThe campaign lost no run.\n\n## 6." in design_report_text(tmp_path)
