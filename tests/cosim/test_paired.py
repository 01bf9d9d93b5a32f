"""A configuration beyond the paper against augmented, seed by seed (cosim/study/paired.py)."""

from __future__ import annotations

import csv

import pytest

from cosim.study import paired

HEAD = ["seed", "scenario", "controller", "V_Linf", "gamma_Linf", "status", "verdict"]


def _runs(tmp_path, rows):
    (tmp_path / "montecarlo").mkdir(exist_ok=True)
    with (tmp_path / "montecarlo" / "runs.csv").open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(HEAD)
        w.writerows(rows)
    return tmp_path


def test_pairs_count_and_ratios_where_both_hold(tmp_path):
    out = _runs(tmp_path, [
        [1, "VI", "augmented", 2.0, 0.1, "ok", "holds"],
        [1, "VI", "augmented-sat", 3.0, 0.05, "ok", "holds"],
        [2, "VI", "augmented", 2.0, 0.1, "unstable", "departure"],
        [2, "VI", "augmented-sat", 2.0, 0.1, "ok", "holds"],
        [3, "VI", "augmented", 2.0, 0.1, "ok", "holds"],
        [3, "VI", "augmented-sat", 9.0, 9.0, "ok", "wind-up"],
        [4, "VI", "baseline", 2.0, 0.1, "ok", "holds"]])
    rows = list(csv.DictReader((out / "montecarlo" / "runs.csv").open()))
    res = paired.pairs(rows, "augmented-sat", "VI")
    assert (res["pairs"], res["both_hold"], res["only_reference"], res["only_config"]) == \
        (3, 1, 1, 1)
    assert res["ratios"]["V"] == [pytest.approx(1.5)] and res["ratios"]["gamma"] == [0.5]
    paths = paired.write_paired(out)
    assert [p.name for p in paths] == ["paired.md", "paired_augmented-sat_VI.png"]
    text = (out / "montecarlo" / "paired.md").read_text()
    assert "| augmented-sat | VI | 3 | 1 | 1 | 1 | E_Linf(V) | 1.500 | 1.500 | 1.500 | 100.0 % |" \
        in text


def test_nothing_without_a_campaign_or_a_configuration_beyond_the_paper(tmp_path):
    assert paired.write_paired(tmp_path) == []
    out = _runs(tmp_path, [[1, "VI", "augmented", 2.0, 0.1, "ok", "holds"]])
    assert paired.write_paired(out) == []
