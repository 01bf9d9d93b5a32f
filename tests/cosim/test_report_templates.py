"""The study's reports are templates over computed contexts (cosim/study/rendering.py,
cosim/study/templates/): the contexts' numbers, the templates' environment, and the rendered text
against what the line-by-line code wrote before, for the fixture in ``report_fixture/``
(``results/``: inputs trimmed from the committed results, one failed run, an interrupted batch;
``expected/``: the output of the line-by-line code the templates replaced, for these inputs)."""

from __future__ import annotations

import csv
import json
import math
import shutil
import tomllib
from importlib import resources
from pathlib import Path

import jinja2
import pytest

from cosim.study import design_report, montecarlo, rendering, report
from cosim.study.montecarlo import RunRow

FIXTURE = Path(__file__).parent / "report_fixture"
ROOT = Path(__file__).resolve().parents[2]


def run_rows(path: Path) -> list[RunRow]:
    """``runs.csv`` read back into rows (the campaign's metrics at their 9 written digits)."""
    def num(s: str) -> float:
        return float(s) if s else math.nan

    return [RunRow(int(d["seed"]), d["scenario"], d["controller"],
                   {f"{v}_{m}": num(d[f"{v}_{m}"]) for v, m in montecarlo.METRIC_COLUMNS},
                   d["status"], float(d["t_unstable"]) if d["t_unstable"] else None,
                   float(d["wall_time_s"]) if d["wall_time_s"] else None, d["message"],
                   {k: d[k] for k in montecarlo.RECORD_KEYS if d.get(k)})
            for d in montecarlo.read_runs_csv(path)]


def _options() -> dict:
    return json.loads((FIXTURE / "results" / "montecarlo" / "campaign.json").read_text())["options"]


# -- the rendered text is the previous code's -----------------------------------------------------
def test_readme_is_the_previous_output(tmp_path):
    out = tmp_path / "results"
    shutil.copytree(FIXTURE / "results", out)
    report.write_report(out)
    assert (out / "README.md").read_bytes() == (FIXTURE / "expected" / "README.md").read_bytes()


def test_design_report_is_the_previous_output():
    """Section 5, the part read from the directory (sections 1-4 and 6 are computed from the
    design: ``tests/cosim/test_freshness.py`` compares the whole of ``results/design.md``)."""
    text = design_report.design_report_text(FIXTURE / "results")
    section5 = "## 5." + text.split("## 5.")[1].split("## 6.")[0]
    assert section5.encode() == (FIXTURE / "expected" / "design_section5.md").read_bytes()


def test_campaign_summary_is_the_previous_output():
    rows = run_rows(FIXTURE / "results" / "montecarlo" / "runs.csv")
    opts = _options()
    assert montecarlo.summary_markdown(rows, opts).encode() == \
        (FIXTURE / "expected" / "summary.md").read_bytes()
    assert montecarlo.summary_markdown(rows[:7], {**opts, "interrupted": True,
                                                  "signal": "SIGINT"}).encode() == \
        (FIXTURE / "expected" / "summary_interrupted.md").read_bytes()


# -- the contexts: numbers in, numbers out --------------------------------------------------------
PAPER = {m: {c: {s: {"V": 2.0, "gamma": 0.5} for s in report.SCENARIOS}
             for c in ("baseline", "augmented")} for m in ("Linf", "L2")}
PAPER["Linf"]["baseline"]["V"]["V"] = "unstable"


def _rows(values: dict[tuple[str, str], tuple[float, str]]) -> dict:
    """metrics rows: the same value for every variable and metric of a (scenario, controller)."""
    return {(s, c, var, m): {"value": v, "status": st,
                             "t_unstable": 201.5 if st == "unstable" else None}
            for (s, c), (v, st) in values.items() for var in ("V", "gamma")
            for m in ("Linf", "L2")}


def test_comparison_rows_ratios_and_tally():
    rows = _rows({("I", "baseline"): (4.0, "ok"), ("I", "augmented"): (1.0, "ok"),
                  ("V", "baseline"): (9.0, "unstable"), ("V", "augmented"): (3.0, "ok")})
    table, tally = report.comparison_rows(rows, PAPER)
    assert [(r["scenario"], r["variable"], r["metric"]) for r in table][:2] == \
        [("I", "V", "Linf"), ("I", "V", "L2")]
    first = table[0]
    assert first["ratio"] == 0.25 and first["paper_ratio"] == 1.0 and first["unit"] == "ft/s"
    v_linf = next(r for r in table if r["scenario"] == "V" and r["variable"] == "V"
                  and r["metric"] == "Linf")
    assert v_linf["ratio"] is None and v_linf["paper_ratio"] == "baseline unstable"
    assert v_linf["baseline"] == {"value": 9.0, "status": "unstable", "t_unstable": 201.5}
    assert tally == {"compared": 4, "augmented_better": 4, "worse": []}


def test_pattern_and_magnitudes():
    rows = _rows({("V", "baseline"): (9.0, "unstable"), ("V", "augmented"): (3.0, "ok"),
                  ("I", "baseline"): (1.0, "error"), ("I", "augmented"): (1.0, "ok")})
    pattern = report.pattern_rows(rows, PAPER)
    assert [(r["scenario"], r["same"]) for r in pattern] == [("I", None), ("V", True)]
    assert pattern[1]["baseline"] == {"status": "unstable", "t_unstable": 201.5}
    assert pattern[1]["paper_baseline"] == "unstable" and pattern[1]["paper_augmented"] == "ok"
    # augmented: ours / paper = 1/2, 1/0.5 (I), 3/2, 3/0.5 (V)
    assert report.magnitude_ratios(rows, PAPER) == [
        {"controller": "augmented", "min": 0.5, "max": 6.0, "median": 2.0}]


def test_batch_context_counts_and_cleans_the_reasons():
    meta = {"batch": {"state": "interrupted", "signal": "SIGTERM", "runs_planned": 4, "id": "b1"},
            "runs": [{"name": "I_baseline", "status": "ok", "wall_time_s": 1.25},
                     {"name": "I_augmented", "status": "error", "wall_time_s": math.nan,
                      "message": "a | b\nc"}]}
    ctx = report.batch_context(meta)
    assert (ctx["state"], ctx["stop"], ctx["planned"], ctx["present"], ctx["failed"]) == \
        ("interrupted", "Terminated (SIGTERM)", 4, 2, 1)
    assert [r["wall_time_s"] for r in ctx["runs"]] == [1.25, None]
    assert ctx["runs"][1]["reason"] == "a / b c"


def test_summary_context_statistics_and_losses():
    def row(seed, status, v, authority=None):
        auth = {"authority": authority, "elevator_margin_min_deg": f"{seed / 10}"} \
            if authority else {}
        return RunRow(seed, "VI", "augmented", {f"{a}_{m}": v for a, m in
                                                montecarlo.METRIC_COLUMNS},
                      status, 201.0 if status == "unstable" else None, 1.0, "", auth)

    rows = [row(1, "ok", 1.0), row(2, "ok", 3.0), row(3, "unstable", 50.0, "authority-limited"),
            row(4, "unstable", 60.0, "controller-lost"), row(5, "error", math.nan)]
    ctx = montecarlo.summary_context(rows)
    assert ctx["header"] is None
    (g,) = ctx["groups"]
    assert (g["runs"], g["holds"], g["unstable"], g["errors"], g["fraction_unstable"]) == \
        (5, 2, 2, 1, 0.5)
    assert (g["loss"]["n"], g["loss"]["lost"], g["loss"]["departed"]) == (4, 2, 2)
    low, high = g["loss"]["interval"]
    assert low == pytest.approx(0.15004, abs=1e-4) and high == pytest.approx(0.84996, abs=1e-4)
    assert g["stats"][0]["n"] == 2 and g["stats"][0]["mean"] == 2.0 and g["stats"][0]["std"] == 1.0
    assert g["losses"] == {"lost": 2, "authority_limited": 1, "others": [("controller-lost", 1)],
                           "margin_min": 0.3, "margin_max": 0.4}
    assert montecarlo.authority_sentence(rows) == (
        "2 departed, of which 1 authority-limited, 1 controller-lost; smallest elevator static "
        "margin before the point of no return 0.30 .. 0.40 deg.")
    head = montecarlo.summary_context(rows[:2], {"runs_planned": 4, "groups": 1,
                                                 "interrupted": True})["header"]
    assert (head["complete"], head["finished"], head["planned"], head["ran"]) == \
        (False, 2, 4, "1..2")


def test_closed_loop_context_reads_the_directory(tmp_path):
    assert design_report.closed_loop_context(tmp_path)["metrics"] is None
    with (tmp_path / "metrics.csv").open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["scenario", "controller", "variable", "metric", "value", "status",
                    "t_unstable"])
        w.writerow(["VI", "augmented", "V", "Linf", "3.5", "unstable", "250.5"])
        w.writerow(["VI", "augmented", "gamma", "L2", "0.25", "unstable", "250.5"])
    ctx = design_report.closed_loop_context(tmp_path)
    assert ctx["metrics"] == [{"scenario": "VI", "controller": "augmented", "status": "unstable",
                               "t_unstable": "250.5", "values": [3.5, None, None, 0.25]}]
    assert ctx["campaign"] is None and ctx["losses"] is None
    assert ctx["de_max_deg"] == pytest.approx(30.0, abs=1e-3)


def test_design_context_numbers():
    from hsvl1 import design

    ctx = design_report.design_context()
    assert ctx["v_pole"] == design.VELOCITY["omega_0"] * design.VELOCITY["k"]
    assert ctx["p_zeta"] == pytest.approx(design.PITCH["omega_f"] / (2 * ctx["p_wn"]))
    assert ctx["short_period"] > 0  # the unstable short period of the 4-state model
    assert ctx["failed"] == [r.name for r in ctx["checks"] if not r.satisfied]
    assert [b["name"] for b in ctx["beyond"]] == ["augmented-sat"]


# -- the environment ------------------------------------------------------------------------------
def test_environment_is_strict_and_formats_numbers():
    env = rendering.environment()
    with pytest.raises(jinja2.UndefinedError):
        env.from_string("{{ missing }}").render()
    text = env.from_string('{{ x | fmt(".3f") }} {{ -0.0 | g4 }} {{ z | eigenvalues | join }} '
                           '{{ "n/a" if y is finite else "inf" }}\n').render(
                               x=1.23456, z=[1e-20 + 2j], y=math.inf)
    assert text == "1.235 0 0 + 2j inf\n"


def test_templates_are_package_data():
    """Loaded from the installed package (jinja2.PackageLoader), listed as package data."""
    templates = resources.files("cosim.study") / "templates"
    names = {p.name for p in templates.iterdir()}
    assert {"design.md.j2", "design_saturation.md.j2", "report.md.j2", "summary.md.j2",
            "losses.j2", "report_discussion.md"} <= names
    setup = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
    assert {"templates/*.j2", "templates/*.md"} <= set(setup["package-data"]["cosim.study"])
    deps = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["dependencies"]
    assert any(d.replace(" ", "").startswith("jinja2>=") for d in deps)
