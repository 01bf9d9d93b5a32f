"""The design study of the L1 filters (cosim/study/design_study/, issue #22): its pure parts, its
experiment table, and the committed results/study/ re-derived from scratch for one candidate."""

from __future__ import annotations

import csv
import math
from pathlib import Path

import pytest

from cosim.common.types import ConfigError
from cosim.study.design_study import config, selection
from cosim.study.design_study.config import Targets

ROOT = Path(__file__).resolve().parents[2]
COMMITTED = ROOT / "results" / "study"
TARGETS = Targets(6.0, 45.0, 0.10, 0.8)


def _m(holds: bool, v: float, g: float) -> dict[str, object]:
    return {"holds": holds, "V_Linf": v, "V_L2": 10 * v, "gamma_Linf": g, "gamma_L2": 10 * g}


def test_the_packaged_grid_has_both_bandwidths_and_a_predictor_pole_on_every_variant():
    cfg = config.load_study()
    axes = dict(cfg.axes)
    assert {"L1Velocity.k", "L1Velocity.A_m", "L1Pitch.k", "L1Pitch.omega_f"} <= set(axes)
    n = math.prod(len(v) for v in axes.values())
    cands = cfg.candidates()
    assert len(cands) == n * len(cfg.variants)
    assert {c.variant for c in cands} == set(cfg.variants)
    assert len({c.name for c in cands}) == len(cands)


def test_a_variant_that_is_no_configuration_is_refused_by_name(tmp_path):
    text = (ROOT / "cosim" / "study" / "scenarios.toml").read_text()
    bad = tmp_path / "scenarios.toml"
    bad.write_text(text.replace('variants = ["augmented", "augmented-sat"]',
                                'variants = ["augmented", "nonesuch"]'))
    with pytest.raises(ConfigError, match="unknown configuration 'nonesuch'"):
        config.load_study(bad)


def test_the_share_kept_is_the_worst_cell_where_the_baseline_holds():
    base = {"I": _m(True, 5.0, 0.5), "V": _m(False, 9.0, 0.7)}
    paper = {"I": _m(True, 3.0, 0.1), "V": _m(True, 3.0, 0.05)}
    cand = {"I": _m(True, 3.5, 0.2), "V": _m(True, 4.0, 0.1)}
    kept, where = selection.improvement_kept(cand, base, paper)
    assert where == "I gamma_Linf" and kept == pytest.approx((0.5 - 0.2) / 0.4)
    assert selection.holds_where_baseline_fails(cand, base)
    cand["V"] = _m(False, 4.0, 0.1)
    assert not selection.holds_where_baseline_fails(cand, base)
    cand["I"] = _m(False, 3.5, 0.2)
    assert selection.improvement_kept(cand, base, paper)[0] == -math.inf


def test_gain_margins_need_both_sides_and_the_pareto_front_keeps_the_undominated():
    row = {"Phi_gm_upper_dB": 13.0, "Phi_gm_lower_dB": -math.inf, "Phi_pm_deg": 50.0,
           "delta_e_gm_upper_dB": 7.0, "delta_e_gm_lower_dB": -5.0, "delta_e_pm_deg": 46.0}
    ok = selection.linear_ok(row, TARGETS)
    assert ok == {"Phi_gm_ok": True, "Phi_pm_ok": True, "delta_e_gm_ok": False,
                  "delta_e_pm_ok": True}
    assert selection.worst_gm(row) == 5.0 and selection.worst_pm(row) == 46.0
    assert selection.pareto([(1, 1), (2, 0), (0.5, 0.5), (math.nan, 3)]) == [True, True, False,
                                                                            False]


def test_the_choice_needs_tracking_delay_and_loss_and_then_takes_the_largest_phase_margin():
    ref = {"vi_rate": 0.3}
    good = {"kept_min": 0.9, "holds_where_baseline_fails": True, "sim_delay_min_s": 0.12,
            "vi_rate": 0.2, "Phi_pm_deg": 50.0, "delta_e_pm_deg": 30.0,
            "Phi_gm_upper_dB": 10.0, "Phi_gm_lower_dB": -math.inf,
            "delta_e_gm_upper_dB": 3.0, "delta_e_gm_lower_dB": -9.0, "name": "a"}
    better = {**good, "delta_e_pm_deg": 40.0, "name": "b"}
    slow = {**better, "delta_e_pm_deg": 44.0, "sim_delay_min_s": 0.09, "name": "c"}
    lossy = {**better, "delta_e_pm_deg": 44.0, "vi_rate": 0.4, "name": "d"}
    chosen = selection.choose([good, better, slow, lossy], ref, TARGETS)
    assert chosen is not None and chosen["name"] == "b"
    assert selection.choose([slow, lossy], ref, TARGETS) is None


def _committed_rows() -> list[dict[str, str]]:
    path = COMMITTED / "candidates.csv"
    assert path.is_file(), "results/study/candidates.csv is committed (hsvl1-cosim study)"
    return list(csv.DictReader(path.open()))


def _pick(rows: list[dict[str, str]]) -> dict[str, str]:
    chosen = [r for r in rows if r["chosen"] == "True"]
    return chosen[0] if chosen else next(r for r in rows if r["stage"] in ("3", "4")
                                         and r["name"].startswith("c"))


def _values(row: dict[str, str]) -> dict[str, float]:
    return {a: float(row[a]) for a, _ in config.load_study().axes}


def test_one_candidates_linear_margins_re_derived_match_the_committed_table():
    from cosim.study.design_study.linear_screen import margins
    from cosim.study.envelope import linear

    row = _pick(_committed_rows())
    committed = [r for r in csv.DictReader((COMMITTED / "linear.csv").open())
                 if r["condition"] == "nominal"
                 and r["point"] == ";".join(f"{k}={v:g}" for k, v in _values(row).items())]
    assert len(committed) == len(linear.LOOPS)
    fresh = margins(row["variant"], _values(row), "nominal", config.load_study().n_freq)
    for new in fresh:
        old = next(r for r in committed if r["loop"] == new["loop"])
        for key in ("gain_margin_upper_dB", "phase_margin_deg", "crossover_rad_s",
                    "delay_margin_s", "delay_both_s"):
            assert float(new[key]) == pytest.approx(float(old[key]), rel=1e-3, abs=1e-6), key
    # and the candidate's worst case over the conditions is the committed summary's
    worst_pm = min(float(r["phase_margin_deg"]) for r in csv.DictReader(
        (COMMITTED / "linear.csv").open()) if r["point"] == committed[0]["point"]
        and r["loop"] == "delta_e")
    assert float(row["delta_e_pm_deg"]) == pytest.approx(worst_pm, rel=1e-6)


def test_one_simulated_delay_margin_re_derived_matches_the_committed_table(build_dir,
                                                                           monkeypatch):
    """At the committed margin of scenario I the run does not hold; one step less it holds
    (both runs from scratch, direct engine, the judgment's criterion)."""
    from cosim.runner.execution import execute
    from cosim.study.design_study.config import Candidate
    from cosim.study.design_study.simulated import spec_of
    from cosim.study.envelope.command import delay_target
    from cosim.study.envelope.delay_margin import delay_spec
    from cosim.study.run_judgment import holds

    row = _pick(_committed_rows())
    if row["I_sim_delay_beyond_limit"] == "True":
        pytest.skip("the committed margin is beyond the searched limit")
    monkeypatch.chdir(build_dir.parent)
    ssp = str(build_dir / "HypersonicL1Delay.ssp")
    cand = Candidate(row["name"], row["variant"], tuple(_values(row).items()))
    base = spec_of(cand, "I", ssp=ssp)
    n = round(float(row["I_sim_delay_s"]) / base.step)
    target = delay_target(ssp)
    lost, stays = execute([delay_spec(base, target, n), delay_spec(base, target, n - 1)],
                          workers=2, progress=False)
    assert not holds(lost) and holds(stays)


def test_the_robust_configuration_carries_the_committed_chosen_design():
    """``augmented-robust`` = the chosen row's variant with the chosen row's axis values."""
    from cosim.study.scenarios import load_scenarios

    chosen = [r for r in _committed_rows() if r["chosen"] == "True"]
    assert len(chosen) == 1
    name = config.robust_configuration()
    assert name == "augmented-robust"
    book = load_scenarios()
    robust = book.controller(name)
    assert robust.beyond_paper
    variant = dict(book.controller(chosen[0]["variant"]).start_values)
    assert dict(robust.start_values) == {**variant, **_values(chosen[0])}
