"""The committed ``results/`` is what the code produces (not stale) and is self-consistent.

This is the suite's one full-length regression run: scenario I, every controller configuration
of the committed results (the paper's two, and ``augmented-sat`` once regenerated), 300 s.
"""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from cosim.study.metrics import METRICS, VARIABLES, e_l2, e_linf
from cosim.study.report import read_metrics
from cosim.study.results_io import read_timeseries
from cosim.study.scenarios import load_scenarios

ROOT = Path(__file__).resolve().parent.parent.parent
RESULTS = ROOT / "results"


def test_committed_results_exist():
    for name in ("metrics.csv", "metrics.md", "README.md", "design.md", "run_metadata.json"):
        assert (RESULTS / name).is_file(), f"results/{name} missing: run `make run`"
    ctrls = {k[1] for k in read_metrics(RESULTS / "metrics.csv")}
    assert {"baseline", "augmented"} <= ctrls <= set(load_scenarios().controllers)
    assert len(list((RESULTS / "timeseries").glob("*.csv"))) == 6 * len(ctrls)
    assert (RESULTS / "figures" / "fig04_reference.png").is_file()


def test_metrics_recomputed_from_committed_timeseries():
    committed = read_metrics(RESULTS / "metrics.csv")
    assert committed, "results/metrics.csv is empty"
    checked = 0
    for (scen, ctrl, var, metric), row in committed.items():
        ts = read_timeseries(RESULTS / "timeseries" / f"{scen}_{ctrl}.csv")
        ref, scale = {v[0]: (v[1], v[2]) for v in VARIABLES}[var]
        err = (ts[var] - ts[ref]) * scale
        t = ts["time"]
        if row["status"] == "unstable":
            keep = t <= row["t_unstable"] + 1e-9
            t, err = t[keep], err[keep]
        value = e_linf(err) if metric == "Linf" else e_l2(t, err)
        # time series carry 12 significant digits: errors of V (~1e4 ft/s) keep about 1e-8 ft/s
        assert value == pytest.approx(row["value"], rel=1e-6, abs=1e-7), (scen, ctrl, var, metric)
        checked += 1
    assert checked == len(committed) and set(METRICS) == {"Linf", "L2"}


@pytest.mark.slow
def test_fresh_scenario_I_reproduces_committed_metrics(real_ssp, run_cli, tmp_path):
    """A fresh full-length run of scenario I gives the committed metrics to 1e-9 relative and
    the committed time-series files byte for byte."""
    proc = run_cli("--scenarios", "I", "--out", str(tmp_path), "--no-plots", "--workers", "2",
                   timeout=600)
    assert proc.returncode == 0, proc.stderr[-2000:]
    fresh = read_metrics(tmp_path / "metrics.csv")
    committed = read_metrics(RESULTS / "metrics.csv")
    keys = [k for k in committed if k[0] == "I"]
    assert len(keys) == 4 * len({k[1] for k in committed})
    for k in keys:
        assert fresh[k]["status"] == committed[k]["status"], k
        a, b = fresh[k]["value"], committed[k]["value"]
        assert math.isclose(a, b, rel_tol=1e-9, abs_tol=1e-12), (k, a, b)
    # the time series are written from the logged arrays by results_io.format_rows: the files
    # are the committed ones byte for byte
    for name in ("I_baseline.csv", "I_augmented.csv"):
        assert (tmp_path / "timeseries" / name).read_bytes() == \
            (RESULTS / "timeseries" / name).read_bytes(), f"timeseries/{name} differs"


def test_committed_design_report_is_what_the_code_computes():
    """results/design.md is regenerated from the design and results/ (``make run``), not pasted."""
    from cosim.study.design_report import design_report_text

    assert (RESULTS / "design.md").read_text() == design_report_text(RESULTS), \
        "results/design.md is stale: run `make run`"
