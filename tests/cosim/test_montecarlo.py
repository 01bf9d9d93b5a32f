"""Monte-Carlo campaigns: CLI output, determinism across processes, interruption."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from cosim.common.types import RunResult, RunSpec
from cosim.study import montecarlo as mc
from cosim.study.montecarlo import read_runs_csv
from cosim.study.reducers import AUTHORITY_AND_METRICS, METRICS_ONLY

METRICS = [f"{v}_{m}" for v, m in mc.METRIC_COLUMNS]


def _ok(proc):
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "Traceback" not in proc.stderr


def _by_key(rows):
    return {(r["scenario"], r["controller"], r["seed"]): r for r in rows}


@pytest.fixture(scope="module")
def campaign_2_workers(tmp_path_factory, real_ssp):
    """``--monte-carlo 2`` over all random scenarios, 2 workers, 2 s horizon."""
    import subprocess
    import sys

    root = Path(__file__).resolve().parents[2]
    out = tmp_path_factory.mktemp("mc2")
    proc = subprocess.run([sys.executable, str(root / "cosim" / "run.py"), "--ssp", str(real_ssp),
                           "--monte-carlo", "2", "--seed", "20", "--t-end", "2", "--workers", "2",
                           "--out", str(out)], cwd=root, capture_output=True, text=True,
                          timeout=300)
    return proc, out


@pytest.mark.slow
def test_campaign_writes_rows_summary_and_box_plots(campaign_2_workers):
    proc, out = campaign_2_workers
    _ok(proc)
    d = out / "montecarlo"
    rows = read_runs_csv(d / "runs.csv")
    assert list(rows[0]) == list(mc.RUN_COLUMNS)
    assert len(rows) == 4 * 4 * 2  # II, III, IV, VI x controllers x seeds
    assert {r["scenario"] for r in rows} == {"II", "III", "IV", "VI"}
    # augmented-robust was chosen on seeds 1-52 (tuned_on): every configuration's evaluation
    # seeds leave them out (one paired set), so --seed 20 starts at 53
    assert {r["seed"] for r in rows} == {"53", "54"}
    assert {r["controller"] for r in rows} == {"baseline", "augmented", "augmented-sat",
                                               "augmented-robust"}
    for r in rows:
        assert r["status"] == "ok"
        assert all(math.isfinite(float(r[m])) and float(r[m]) >= 0.0 for m in METRICS)
    text = (d / "summary.md").read_text()
    for word in ("Scenario II, baseline", "Scenario VI, augmented", "p5", "p95",
                 "loss rate", "Wilson score interval", "departure rate"):
        assert word in text
    for s in ("II", "III", "IV", "VI"):
        assert (d / f"box_{s}.png").stat().st_size > 1000
    assert (d / "campaign.json").exists()
    assert not (out / "timeseries").exists()  # no per-run time series
    # off a terminal the bars are off (tqdm's disable=None, cosim/README.md): the last line only
    assert "32 of 32 Monte-Carlo run(s)" in proc.stderr and "\r" not in proc.stderr


@pytest.mark.slow
def test_same_seed_same_result_on_one_process_or_many(campaign_2_workers, run_cli, real_ssp,
                                                      tmp_path):
    _, out2 = campaign_2_workers
    proc = run_cli("--ssp", str(real_ssp), "--monte-carlo", "2", "--seed", "20", "--t-end", "2",
                   "--workers", "1", "--scenarios", "VI,III", "--no-plots", "--out",
                   str(tmp_path / "one"))
    _ok(proc)
    one = _by_key(read_runs_csv(tmp_path / "one" / "montecarlo" / "runs.csv"))
    many = _by_key(read_runs_csv(out2 / "montecarlo" / "runs.csv"))
    assert len(one) == 16  # 2 scenarios x 4 configurations x 2 seeds (53, 54: tuned_on)
    for key, row in one.items():
        assert [row[m] for m in METRICS] == [many[key][m] for m in METRICS], key
    # ... and a plain single run with that seed in a fresh process gives the same metrics
    proc = run_cli("--ssp", str(real_ssp), "--scenarios", "VI", "--controllers", "augmented",
                   "--seed", "54", "--t-end", "2", "--no-plots", "--out", str(tmp_path / "single"))
    _ok(proc)
    import csv

    with open(tmp_path / "single" / "metrics.csv", newline="") as f:
        single = {f"{r['variable']}_{r['metric']}": float(r["value"]) for r in csv.DictReader(f)}
    for m in METRICS:
        assert float(many[("VI", "augmented", "54")][m]) == pytest.approx(single[m], rel=1e-5)


@pytest.mark.slow
def test_direct_engine_campaign_matches_fmi(campaign_2_workers, run_cli, real_ssp, tmp_path):
    _, out2 = campaign_2_workers
    # the two-worker campaign's seeds start at 53 (every scenario's tuning seeds left out,
    # augmented-robust's VI 1-52 among them); scenario IV alone leaves out only its own: seed 53
    proc = run_cli("--ssp", str(real_ssp), "--monte-carlo", "1", "--seed", "53", "--t-end", "2",
                   "--scenarios", "IV", "--engine", "direct", "--workers", "2", "--no-plots",
                   "--out", str(tmp_path))
    _ok(proc)
    direct = _by_key(read_runs_csv(tmp_path / "montecarlo" / "runs.csv"))
    many = _by_key(read_runs_csv(out2 / "montecarlo" / "runs.csv"))
    for key, row in direct.items():
        assert [row[m] for m in METRICS] == [many[key][m] for m in METRICS], key


def test_is_random_and_seeds():
    assert mc.is_random({"HypersonicVehicle.aero_uncertainty": True})
    assert not mc.is_random({"HypersonicVehicle.reduced_control": True})
    assert not mc.is_random({"HypersonicVehicle.input_disturbance": False})
    assert mc.seeds(3, 5) == [5, 6, 7]
    assert mc.seeds(3, 8, exclude=[9, 2]) == [8, 10, 11]
    tuned = mc.tuning_seeds([RunSpec(ssp="x.ssp", scenario="VI", controller="augmented-sat"),
                             RunSpec(ssp="x.ssp", scenario="II", controller="augmented-sat"),
                             RunSpec(ssp="x.ssp", scenario="VI", controller="augmented")])
    assert tuned == {"augmented-sat": {"VI": [9, 12]}}
    spec = RunSpec(ssp="x.ssp", scenario="II", controller="baseline")
    out = mc.expand([spec], 2, 40)
    assert [(s.seed, s.reduce, s.name) for s in out] == [
        (40, AUTHORITY_AND_METRICS, "II_baseline_seed40"),
        (41, AUTHORITY_AND_METRICS, "II_baseline_seed41")]


def test_statistics():
    st = mc.statistics([1.0, 2.0, 3.0, 4.0, math.nan])
    assert st["n"] == 4 and st["mean"] == 2.5 and st["p50"] == 2.5
    assert st["std"] == pytest.approx(math.sqrt(1.25))
    assert st["p5"] == pytest.approx(1.15) and st["p95"] == pytest.approx(3.85)
    assert math.isnan(mc.statistics([])["mean"])


def _fake(seed: int, status: str = "ok") -> RunResult:
    spec = RunSpec(ssp="x.ssp", scenario="IV", controller="augmented", seed=seed,
                   reduce=METRICS_ONLY)
    return RunResult(spec, status, 1.5 if status == "unstable" else None,
                     info={"metrics": {m: float(seed) for m in METRICS}, "wall_time_s": 0.1})


def test_interrupt_keeps_finished_rows(tmp_path, monkeypatch):
    import cosim.runner.execution

    def fake_execute(specs, *, workers=None, scheduler=None, progress=True, on_result=None,
                     keep=True):
        on_result(_fake(1))
        on_result(_fake(2, "unstable"))
        raise KeyboardInterrupt

    monkeypatch.setattr(cosim.runner.execution, "execute", fake_execute)
    spec = RunSpec(ssp="x.ssp", scenario="IV", controller="augmented")
    status, camp = mc.run_campaign([spec], 5, 1, tmp_path, {"t_end": 2.0})
    assert status == 130
    rows = read_runs_csv(tmp_path / "montecarlo" / "runs.csv")
    assert [(r["seed"], r["status"], r["t_unstable"]) for r in rows] == [
        ("1", "ok", ""), ("2", "unstable", "1.50")]
    summary = (tmp_path / "montecarlo" / "summary.md").read_text()
    # judged without time series: the run that left the envelope is a departure, the other holds
    assert "2 runs: 1 hold, 1 do not (loss rate 50.0 %" in summary
    assert "1 left the envelope (departure rate 50.0 %" in summary


def test_runs_csv_holds_every_result_as_it_arrives_and_is_sorted_at_the_end(tmp_path):
    camp = mc.Campaign(tmp_path)
    for s in (3, 1, 2):
        camp.add(_fake(s))
        rows = read_runs_csv(tmp_path / "runs.csv")
        assert len(rows) == len(camp.rows)
    assert [r["seed"] for r in rows] == ["3", "1", "2"]  # appended in the order of arrival
    appended = (tmp_path / "runs.csv").read_text().splitlines()
    final = mc.runs_csv(camp.rows).splitlines()
    assert appended[0] == final[0] and sorted(appended[1:]) == sorted(final[1:])  # same lines
    camp.finish({"t_end": 300.0}, plots=False)
    assert [r["seed"] for r in read_runs_csv(tmp_path / "runs.csv")] == ["1", "2", "3"]
    assert (tmp_path / "runs.csv").read_text() == mc.runs_csv(camp.rows)
    assert not list(tmp_path.glob(".*tmp"))
