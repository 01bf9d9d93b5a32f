"""Eq. 28 on synthetic signals with known E_Linf and E_L2, and the metric files."""

from __future__ import annotations

import csv
import io
import math

import numpy as np
import pytest

from cosim.common.types import RunResult, RunSpec
from cosim.study.metrics import (
    ACTIVITY_ROWS,
    e_l2,
    e_linf,
    metrics_csv,
    metrics_markdown,
    run_metrics,
)


def test_sine_error_has_amplitude_and_rms_energy():
    t = np.arange(0, 30001) * 0.01          # 300 s, a whole number of periods of 0.1 Hz
    e = 2.5 * np.sin(2 * np.pi * 0.1 * t)
    assert e_linf(e) == pytest.approx(2.5, rel=1e-9)
    # integral of A^2 sin^2 over whole periods = A^2 T / 2
    assert e_l2(t, e) == pytest.approx(2.5 * math.sqrt(300.0 / 2), rel=1e-9)


def test_constant_and_ramp_errors():
    t = np.arange(0, 1001) * 0.01
    assert e_l2(t, np.full_like(t, -3.0)) == pytest.approx(3.0 * math.sqrt(10.0), rel=1e-12)
    assert e_linf(np.full_like(t, -3.0)) == 3.0
    ramp = t.copy()                          # integral t^2 = T^3/3; trapezoid error O(h^2)
    assert e_l2(t, ramp) == pytest.approx(math.sqrt(1000.0 / 3), rel=1e-5)


def test_nan_samples_are_ignored():
    t = np.arange(5) * 1.0
    e = np.array([0.0, 1.0, np.nan, 1.0, 0.0])
    assert e_linf(e) == 1.0
    assert math.isfinite(e_l2(t, e))


def _result(status="ok", t_unstable=None, scenario="V", controller="baseline"):
    t = np.arange(0, 1001) * 0.01
    names = ("V", "V_ref", "gamma", "gamma_ref")
    data = np.column_stack([7700 + np.sin(t), np.full_like(t, 7700.0),
                            np.radians(0.2) * np.ones_like(t), np.zeros_like(t)])
    spec = RunSpec(ssp="x.ssp", scenario=scenario, controller=controller)
    return RunResult(spec, status, t_unstable, "", t, names, data)


def test_run_metrics_units_v_in_ft_s_gamma_in_deg():
    rows = {(r.variable, r.metric): r.value for r in run_metrics(_result())}
    assert rows[("V", "Linf")] == pytest.approx(1.0, rel=1e-6)
    assert rows[("gamma", "Linf")] == pytest.approx(0.2, rel=1e-12)       # deg, not rad
    assert rows[("gamma", "L2")] == pytest.approx(0.2 * math.sqrt(10.0), rel=1e-12)


def test_metrics_csv_columns_and_unstable_rows():
    rows = run_metrics(_result()) + run_metrics(_result("unstable", 7.68, controller="augmented"))
    table = list(csv.DictReader(io.StringIO(metrics_csv(rows))))
    assert list(table[0]) == ["scenario", "controller", "variable", "metric", "value", "status",
                              "t_unstable", "verdict", "t_verdict"]
    assert len(table) == 2 * (4 + 6)   # the four tracking metrics, the six activity rows
    assert {r["status"] for r in table} == {"ok", "unstable"}
    unstable = [r for r in table if r["status"] == "unstable"]
    assert all(r["t_unstable"] == "7.68" for r in unstable)
    assert all(r["t_unstable"] == "" for r in table if r["status"] == "ok")


def test_error_runs_give_no_metric_rows():
    r = _result()
    r.status = "error"
    assert run_metrics(r) == []


def test_markdown_tables_beside_the_paper():
    paper = {"Linf": {"baseline": {"V": {"V": "unstable", "gamma": "unstable"}},
                      "augmented": {"V": {"V": 0.126, "gamma": 0.0267}}},
             "L2": {"baseline": {"V": {"V": "unstable", "gamma": "unstable"}},
                    "augmented": {"V": {"V": 0.34, "gamma": 0.0844}}}}
    rows = run_metrics(_result("unstable", 212.34)) + run_metrics(
        _result(controller="augmented"))
    md = metrics_markdown(rows, paper)
    assert "Table 4" in md and "Table 5" in md
    assert "unstable at t = 212.34 s" in md
    assert "| V | V [ft/s] |" in md and "gamma [deg]" in md
    assert "0.126" in md and "0.0844" in md


@pytest.mark.parametrize("where", [0, 1, 500, -2, -1])
@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_linf_finds_the_largest_error_wherever_it_is(where, sign):
    """The largest |e| on the first, an interior or the last sample (an unstable run's largest
    error is usually its last logged sample), of either sign."""
    t = np.arange(0, 1001) * 0.01
    e = 0.1 * np.sin(t)
    e[where] = sign * 7.25
    assert e_linf(e) == 7.25


@pytest.mark.parametrize("where,weight", [(0, 0.5), (-1, 0.5), (1, 1.0), (-2, 1.0), (400, 1.0)])
def test_l2_of_a_single_spike_is_its_trapezoid_share(where, weight):
    """A lone error sample A: the trapezoidal rule gives A^2 h/2 at either end of the run, A^2 h
    inside, so the first and the last interval both count, each once."""
    h = 0.01
    t = np.arange(0, 1001) * h
    e = np.zeros_like(t)
    e[where] = 3.0
    assert e_l2(t, e) == pytest.approx(3.0 * math.sqrt(weight * h), rel=1e-12)


def test_l2_uses_the_actual_sample_spacing():
    """Uneven samples (a run cut short): each interval weighs its own length."""
    t = np.array([0.0, 0.01, 0.03, 0.06, 0.1])
    e = np.array([1.0, 2.0, -1.0, 3.0, -2.0])
    expected = sum(0.5 * (e[i] ** 2 + e[i + 1] ** 2) * (t[i + 1] - t[i]) for i in range(4))
    assert e_l2(t, e) == pytest.approx(math.sqrt(expected), rel=1e-14)


def test_degenerate_series():
    assert math.isnan(e_linf(np.array([])))
    assert math.isnan(e_linf(np.array([np.nan, np.nan])))
    assert e_l2(np.array([0.0]), np.array([5.0])) == 0.0
    assert math.isnan(e_l2(np.array([0.0, 1.0]), np.array([np.nan, np.nan])))
    # NaN samples are dropped, the finite ones on either side still span their interval
    assert e_l2(np.array([0.0, 1.0, 2.0]), np.array([2.0, np.nan, 2.0])) == \
        pytest.approx(2.0 * math.sqrt(2.0), rel=1e-14)


def test_run_metrics_of_an_unstable_run_count_its_last_sample():
    """The error grows to its largest at the last logged sample (the stop): E_Linf is that
    sample's error, in both variables, with the units of eq. 28 (ft/s, deg)."""
    t = np.arange(0, 501) * 0.01
    dV = 0.5 * np.sin(t)
    dV[-1] = 40.0
    dg = np.radians(0.01) * np.cos(t)
    dg[-1] = -np.radians(3.0)
    names = ("V", "V_ref", "gamma", "gamma_ref")
    data = np.column_stack([7700.0 + dV, np.full_like(t, 7700.0), dg, np.zeros_like(t)])
    res = RunResult(RunSpec(ssp="x.ssp", scenario="V", controller="baseline"), "unstable", 5.0,
                    "", t, names, data)
    rows = {(r.variable, r.metric): r for r in run_metrics(res)}
    assert rows[("V", "Linf")].value == pytest.approx(40.0, rel=1e-12)
    assert rows[("gamma", "Linf")].value == pytest.approx(3.0, rel=1e-12)
    l2 = e_l2(t, dV)
    assert rows[("V", "L2")].value == pytest.approx(l2, rel=1e-9)
    assert l2 > 40.0 * math.sqrt(0.005)
    assert all(r.status == "unstable" and r.t_unstable == 5.0 for r in rows.values())


def test_reduce_result_keeps_the_metrics_and_drops_the_series():
    from cosim.study.metrics import reduce_result

    r = _result()
    reduced = reduce_result(r)
    assert reduced.info["metrics"] == {f"{row.variable}_{row.metric}": row.value
                                       for row in run_metrics(r, activity=False)}
    assert reduced.data.shape[0] == 0
    failed = _result()
    failed.status = "error"
    assert all(math.isnan(v) for v in reduce_result(failed).info["metrics"].values())


def _short(n_rows: int, status: str = "ok") -> RunResult:
    t = np.arange(n_rows) * 0.01
    data = np.column_stack([7700.0 + 2.0 + 0.0 * t, np.full_like(t, 7700.0),
                            np.full_like(t, np.radians(0.5)), np.zeros_like(t)])
    return RunResult(RunSpec(ssp="x.ssp", scenario="I", controller="baseline"), status, None, "",
                     t, ("V", "V_ref", "gamma", "gamma_ref"), data.reshape(n_rows, 4))


def test_a_run_with_no_sample_has_no_metric_rows_and_one_sample_has_them():
    assert run_metrics(_short(0)) == []
    rows = {(r.variable, r.metric): r.value for r in run_metrics(_short(1), activity=False)}
    assert rows == {("V", "Linf"): 2.0, ("V", "L2"): 0.0,
                    ("gamma", "Linf"): pytest.approx(0.5, rel=1e-12), ("gamma", "L2"): 0.0}


def test_reduce_result_keeps_the_first_20_unit_messages():
    from cosim.study.metrics import reduce_result

    r = _short(3)
    r.fmu_messages = [f"message {i}" for i in range(30)]
    assert reduce_result(r).fmu_messages == r.fmu_messages[:20]


def test_metrics_csv_rows_in_table_order():
    """Scenarios in the paper's order (others after), baseline first, then the other controllers
    by name; V before gamma; E_Linf before E_L2."""
    rows = []
    for scen, ctrl in (("VI", "augmented"), ("A", "baseline"), ("II", "augmented-sat"),
                       ("II", "baseline"), ("II", "augmented")):
        r = _result(scenario=scen, controller=ctrl)
        rows += run_metrics(r)[::-1]
    table = list(csv.DictReader(io.StringIO(metrics_csv(rows))))
    order = [(r["scenario"], r["controller"], r["variable"], r["metric"]) for r in table]
    runs = [(s, c) for s, c, _, _ in order[::10]]   # 4 tracking + 6 activity rows per run
    assert runs == [("II", "baseline"), ("II", "augmented"), ("II", "augmented-sat"),
                    ("VI", "augmented"), ("A", "baseline")]
    assert [(v, m) for _, _, v, m in order[:4]] == [("V", "Linf"), ("V", "L2"),
                                                    ("gamma", "Linf"), ("gamma", "L2")]
    assert [(v, m) for _, _, v, m in order[4:10]] == [(v, m) for v, m, _u, _k in ACTIVITY_ROWS]
