"""augmented-sat away from its tuning point (cosim/study/generalization.py)."""

from __future__ import annotations

import csv

import pytest

from cosim.study import generalization as gen

GRID = gen.Grid("V", "augmented-sat", "augmented",
                (("ReferenceGenerator.V_step", (400.0, 800.0)),
                 ("HypersonicVehicle.delta_e_effectiveness", (0.5,))))


def _rows(verdicts: dict[tuple[int, str], tuple[str, float, float]]) -> list[dict[str, object]]:
    cells = GRID.cells()
    return [{"cell": c, "ReferenceGenerator.V_step": f"{cells[c]['ReferenceGenerator.V_step']:g}",
             "HypersonicVehicle.delta_e_effectiveness": "0.5", "controller": ctrl,
             "verdict": v, "t_verdict": "", "V_Linf": str(vl), "gamma_Linf": str(gl)}
            for (c, ctrl), (v, vl, gl) in verdicts.items()]


def test_the_packaged_grid_is_factorial_around_scenario_v():
    grid = gen.load_grid()
    assert (grid.scenario, grid.configuration, grid.reference) == ("V", "augmented-sat",
                                                                   "augmented")
    n = 1
    for _, values in grid.axes:
        n *= len(values)
    assert len(grid.cells()) == n >= 27


def test_ratios_only_where_both_hold_and_the_costs_in_words():
    rows = _rows({(0, "augmented"): ("holds", 2.0, 0.10),
                  (0, "augmented-sat"): ("holds", 3.0, 0.05),
                  (1, "augmented"): ("holds", 2.0, 0.10),
                  (1, "augmented-sat"): ("wind-up", 9, 9)})
    rat = gen.ratios(GRID, rows)
    assert [(r["cell"], r["V"], r["gamma"]) for r in rat] == [(0, 1.5, 0.5)]
    words = gen.costs(rat)
    assert words[0] == ("- velocity tracking: worse in 1 of 1 cells, by 50.0 % in the median of "
                        "those and 50.0 % at most.")
    assert "never worse" in words[1]
    text = gen.readme(GRID, rows, 1.0)
    assert "| augmented-sat | 2 | 1 | 50.0 %" in text and "1 wind-up" in text
    assert "Cells where only augmented holds: 1" in text


@pytest.mark.slow
def test_the_study_end_to_end(tmp_path, monkeypatch, build_dir):
    monkeypatch.setattr(gen, "load_grid", lambda: GRID)
    monkeypatch.chdir(build_dir.parent)
    assert gen.main([str(tmp_path), "--t-end", "75", "--workers", "2"]) == 0  # steps at 70 s
    rows = list(csv.DictReader((tmp_path / "generalization" / "grid.csv").open()))
    assert len(rows) == 2 * len(GRID.cells())
    assert {r["verdict"] for r in rows} == {"holds"}
    assert (tmp_path / "generalization" / "ratios.png").stat().st_size > 10_000
    assert "## Where it costs" in (tmp_path / "generalization" / "README.md").read_text()
