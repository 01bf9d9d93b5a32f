"""The authority test inside a Monte-Carlo campaign: every lost run of
``runs.csv`` carries its verdict and margins, made in the worker along the run's own trajectory;
the summary counts them; a run the test cannot be made on says why instead of failing."""

from __future__ import annotations

from cosim.common.types import RunResult, RunSpec
from cosim.study import api
from cosim.study import montecarlo as mc
from cosim.study.authority import authority_record
from cosim.study.envelope.campaign_authority import rerun_and_classify
from cosim.study.verdicts import RECORD_KEYS, UNTESTED


def test_campaign_rows_carry_the_verdict_of_the_rerun(build_dir, tmp_path):
    ssp = build_dir / "HypersonicL1.ssp"
    specs, options = api.plan(["VI"], ["baseline"], t_end=205.0, seed=1, ssp=ssp,
                              engine="direct", monte_carlo=2)
    status, camp = mc.run_campaign(specs, 2, 1, tmp_path, options, workers=2, plots=False,
                                   progress=False)
    assert status == 0
    rows = mc.read_runs_csv(tmp_path / "montecarlo" / "runs.csv")
    assert [r["status"] for r in rows] == ["unstable", "unstable"]  # VI baseline: lost at ~202 s
    assert all(r[k] for r in rows for k in RECORD_KEYS)
    again = rerun_and_classify(rows, t_end=205.0, ssp=ssp, engine="direct", workers=2)
    assert [r["authority"] for r in rows] == [a["verdict"] for a in again]
    assert [r["elevator_margin_min_deg"] for r in rows] == \
        [a["elevator_margin_min_deg"] for a in again]
    assert [r["t_no_return"] for r in rows] == [a["t_no_return"] for a in again]
    text = (tmp_path / "montecarlo" / "summary.md").read_text()
    n_auth = sum(r["authority"] == "authority-limited" for r in rows)
    assert f"VI baseline: 2 departed, of which {n_auth} authority-limited" in text
    assert "departed (authority-limited)" in text


def test_a_run_without_the_signals_is_untested_with_the_reason():
    spec = RunSpec(ssp="x.ssp", scenario="VI", controller="augmented")
    res = RunResult(spec, "unstable", t_unstable=1.0)  # no time series
    rec = authority_record(res)
    assert rec["authority"] == UNTESTED and "no time series" in rec["authority_error"]
    res.info["authority"] = rec
    res.info["metrics"] = {}
    row = mc.RunRow.of(res)
    assert "authority test not made: " in row.message and "no time series" in row.message
    assert mc.authority_sentence([row]) == "1 departed, of which 0 authority-limited, 1 untested."


def test_the_reading_of_controller_lost_losses_names_them_right():
    from cosim.study.envelope.command import _campaign_agreement

    def auth(n_limited: int, n: int) -> list[dict[str, object]]:
        return [{"seed": str(i), "scenario": "VI", "controller": "augmented",
                 "verdict": "authority-limited" if i < n_limited else "controller-lost"}
                for i in range(n)]

    camp: dict[str, object] = {"rows": []}
    assert "for every one of them" in " ".join(_campaign_agreement(auth(0, 68), camp))
    assert "for the others" in " ".join(_campaign_agreement(auth(2, 68), camp))


def test_the_rerun_classifies_in_the_worker_and_keeps_no_time_series(build_dir):
    """:data:`cosim.study.reducers.CLASSIFIED`: the outcome of ``classify`` on the run's own data,
    then the time series dropped (the envelope's re-run of 1,600 losses held 11 GB otherwise)."""
    import dataclasses

    from cosim.engine.dispatch import run_one
    from cosim.study.authority import classify
    from cosim.study.reducers import classified

    (spec,), _ = api.plan(["VI"], ["baseline"], t_end=205.0, seed=1,
                          ssp=build_dir / "HypersonicL1.ssp", engine="direct")
    full = run_one(spec)
    assert full.status == "unstable" and full.time.size
    want = dataclasses.asdict(classify(full))
    kept = classified(run_one(spec))
    assert kept.info["classified"] == want
    assert kept.time.size == 0 and kept.info["metrics"]
