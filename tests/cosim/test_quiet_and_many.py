"""``--quiet`` (no bars, no phase lines, the last line kept), ``--dashboard`` without a
scheduler (said, not ignored), and the API's ``run_many`` (order, checks up front, a failing run
kept among the others) and ``compare``."""

from __future__ import annotations

import pytest

from cosim.api import compare, run, run_many
from cosim.common.types import ConfigError


def test_quiet_writes_only_the_last_line(run_cli, tmp_path, build_dir):
    args = ("--scenarios", "I", "--controllers", "baseline,augmented", "--t-end", "1",
            "--no-plots", "--out")
    loud = run_cli(*args, str(tmp_path / "a"))
    quiet = run_cli(*args, str(tmp_path / "b"), "--quiet")
    assert loud.returncode == quiet.returncode == 0, quiet.stderr
    assert "I_baseline: ok" in loud.stderr  # the phase line of each finished run
    lines = quiet.stderr.strip().splitlines()
    assert len(lines) == 1 and "2 run(s) in" in lines[0], lines
    assert (tmp_path / "a" / "metrics.csv").read_bytes() == \
        (tmp_path / "b" / "metrics.csv").read_bytes()


def test_quiet_and_progress_exclude_each_other(run_cli, tmp_path):
    proc = run_cli("--quiet", "--progress", "--out", str(tmp_path / "o"))
    assert proc.returncode == 2 and "not allowed with argument" in proc.stderr
    assert not (tmp_path / "o").exists()


def test_dashboard_without_a_scheduler_says_there_is_none(run_cli, tmp_path, build_dir):
    proc = run_cli("--scenarios", "I", "--controllers", "augmented", "--t-end", "0.05",
                   "--no-plots", "--dashboard", "--out", str(tmp_path / "o"))
    assert proc.returncode == 0, proc.stderr
    assert "--dashboard: no dask dashboard for local runs" in proc.stderr


def test_run_many_keeps_the_order_asked_and_matches_run(build_dir):
    pairs = [("II", "augmented"), ("I", "baseline"), ("II", "augmented")]
    sims = run_many(pairs, t_end=2.0, workers=2)
    assert [(s.result.spec.scenario, s.result.spec.controller) for s in sims] == pairs
    assert [s.name for s in sims] == ["II_augmented", "I_baseline", "II_augmented_2"]
    alone = run("I", "baseline", t_end=2.0)
    assert sims[1].metrics == alone.metrics and sims[1].verdict == alone.verdict == "holds"
    assert (sims[0]["V"] == sims[2]["V"]).all()
    fig = compare(sims[:2], "V")
    assert [t.get_text() for t in fig.axes[0].get_legend().get_texts()][:2] == \
        ["II_augmented", "I_baseline"]


def test_run_many_checks_every_pair_before_running(build_dir):
    with pytest.raises(ConfigError, match=r"item 1 must be a \(scenario, controller\) pair"):
        run_many([("I", "augmented"), "I"], t_end=1.0)
    with pytest.raises(Exception, match="IX"):
        run_many([("I", "augmented"), ("IX", "augmented")], t_end=1.0)
    with pytest.raises(ConfigError, match="workers must be >= 1"):
        run_many([("I", "augmented")], t_end=1.0, workers=0)


def test_a_lost_run_does_not_stop_the_others(build_dir):
    sims = run_many([("VI", "baseline"), ("I", "augmented")], t_end=205.0, workers=2,
                    engine="direct")
    assert [s.status for s in sims] == ["unstable", "ok"]  # VI baseline: lost at about 202 s
    assert sims[0].t_unstable is not None and sims[0].verdict != "holds"
    assert sims[1].verdict == "holds" and sims[1].time[-1] == pytest.approx(205.0)
