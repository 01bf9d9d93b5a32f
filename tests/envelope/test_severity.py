"""Fault-severity maps: definition, plan, aggregation, and one small map end
to end through ``cosim/run.py --envelope`` (short horizon, reduced grid)."""

from __future__ import annotations

import csv
import dataclasses
import math

import pytest

from cosim.common.types import ConfigError, RunResult, RunSpec
from cosim.study.envelope import command, severity
from cosim.study.reducers import AUTHORITY_AND_METRICS
from cosim.study.verdicts import AUTHORITY_LIMITED, CONTROLLER_LOST


def test_project_definition_is_the_issue_grid():
    d = severity.load_definition()
    assert d.rows.values == (1.0, 0.9, 0.8, 0.7, 0.6, 0.5, 0.4, 0.3, 0.2)
    assert d.columns.values == (1.0, 0.8, 0.6, 0.4)
    assert d.seeds >= 10
    assert [(s.name, s.scenario) for s in d.settings] == [("nominal", "V"), ("combined", "VI")]
    assert severity.mark_cell(d) == (0.5, 0.8)  # the paper's scenario V (vehicle defaults)


@pytest.mark.parametrize("text, message", [
    ("", "no [severity_map] section"),
    ("[severity_map]\nseeds = 1\nmark = 'V'\n", "malformed [severity_map]"),
    ("[severity_map]\nseeds = 2\nmark = 'V'\n[severity_map.rows]\nname='r'\ntarget='A.x'\n"
     "label='r'\nvalues=[1.0, 1.0]\n[severity_map.columns]\nname='c'\ntarget='A.y'\nlabel='c'\n"
     "values=[1.0]\n[severity_map.settings.a]\nscenario='I'\n", "distinct"),
    ("[severity_map]\nseeds = 2\nmark = 'V'\n[severity_map.rows]\nname='r'\ntarget='A.x'\n"
     "label='r'\nvalues=[1.0]\n[severity_map.columns]\nname='c'\ntarget='A.y'\nlabel='c'\n"
     "values=[1.0]\n[severity_map.settings.a]\nscenario='XII'\n", "scenario 'XII'"),
    ("[severity_map]\nseeds = 0\nmark = 'V'\n[severity_map.rows]\nname='r'\ntarget='A.x'\n"
     "label='r'\nvalues=[1.0]\n[severity_map.columns]\nname='c'\ntarget='A.y'\nlabel='c'\n"
     "values=[1.0]\n[severity_map.settings.a]\nscenario='I'\n", "seeds must be >= 1"),
])
def test_malformed_definition_is_one_line(tmp_path, text, message):
    from cosim.study.scenarios import SCENARIO_FILE

    body = SCENARIO_FILE.read_text().split("[severity_map]")[0]
    p = tmp_path / "scenarios.toml"
    p.write_text(body + "\n" + text)
    with pytest.raises(ConfigError, match=message.replace("[", r"\[").replace("]", r"\]")):
        severity.load_definition(p)


def small(seeds: int = 2) -> severity.MapDefinition:
    d = severity.load_definition()
    return dataclasses.replace(d, rows=dataclasses.replace(d.rows, values=(1.0, 0.2)),
                               columns=dataclasses.replace(d.columns, values=(0.8,)),
                               seeds=seeds)


def test_plan_runs_one_per_nominal_cell_and_seeds_per_random_cell(build_dir):
    d = small(seeds=3)
    plan = severity.plan_map(d, ["baseline", "augmented"], t_end=10.0, seed=4,
                             ssp=build_dir / "HypersonicL1.ssp", engine="direct")
    per = {}
    for cell, spec in plan:
        per.setdefault((cell.setting, cell.controller, cell.row), []).append(spec.seed)
        assert spec.start_values[d.rows.target] == cell.row
        assert spec.start_values[d.columns.target] == cell.column
        assert spec.reduce == AUTHORITY_AND_METRICS and spec.t_end == 10.0
    assert {k: v for k, v in per.items() if k[0] == "nominal"} == {
        ("nominal", c, r): [4] for c in ("baseline", "augmented") for r in (1.0, 0.2)}
    assert all(v == [4, 5, 6] for k, v in per.items() if k[0] == "combined")


def _result(status: str, gamma: float = math.nan, verdict: str = "") -> RunResult:
    spec = RunSpec(ssp="x.ssp", scenario="VI", controller="augmented", engine="direct")
    info = {"metrics": {"gamma_Linf": gamma, "V_Linf": 2 * gamma}}
    if verdict:
        info["authority"] = {"authority": verdict, "elevator_margin_min_deg": "-1.000"}
    return RunResult(spec, status, t_unstable=201.0 if status == "unstable" else None, info=info)


def test_aggregate_fractions_medians_and_verdicts():
    d = small()
    cell = severity.Cell("combined", "augmented", 0.2, 0.8)
    results = [_result("ok", 1.0), _result("ok", 3.0), _result("ok", 2.0),
               _result("unstable", 50.0, AUTHORITY_LIMITED),
               _result("unstable", 60.0, CONTROLLER_LOST), _result("error")]
    rows, losses = severity.aggregate(d, [cell] * len(results), results)
    (r,) = rows
    assert (r["runs"], r["holds"], r["lost"], r["authority_limited"], r["errors"]) == \
        (6, 3, 2, 1, 1)
    assert r["fraction_holds"] == "0.600"  # of the 5 that finished
    assert r["median_gamma_Linf_deg"] == "2" and r["median_V_Linf_ft_s"] == "4"  # ok runs only
    assert [x["authority"] for x in losses] == [AUTHORITY_LIMITED, CONTROLLER_LOST]
    text = severity.map_csv(d, rows)
    assert text.splitlines()[0].startswith("setting,controller,elevator_effectiveness,"
                                           "engine_effectiveness,runs")


def test_small_map_end_to_end(build_dir, tmp_path, capsys, monkeypatch):
    """Elevator at 20 % cannot trim the vehicle (authority-limited for both controllers); at 100 %
    both stay: the map says so, with figures and a README section."""
    reduced = small(seeds=2)
    monkeypatch.setattr(severity, "load_definition", lambda: reduced)
    out = tmp_path / "out"
    status = command.main(["--envelope", "--no-linear", "--scenarios", "I", "--controllers",
                           "baseline,augmented", "--t-end", "1", "--delay-limit", "0.02",
                           "--map-t-end", "205", "--workers", "2", "--no-progress",
                           "--out", str(out), "--ssp", str(build_dir / "HypersonicL1Delay.ssp")])
    assert status == 0, capsys.readouterr().err
    env = out / "envelope"
    rows = list(csv.DictReader((env / "severity_map.csv").open()))
    assert len(rows) == 2 * 2 * 2  # settings x controllers x cells
    by = {(r["setting"], r["controller"], r["elevator_effectiveness"]): r for r in rows}
    for setting, n in (("nominal", 1), ("combined", 2)):
        for ctrl in ("baseline", "augmented"):
            assert by[setting, ctrl, "1"]["fraction_holds"] == "1.000"
            weak = by[setting, ctrl, "0.2"]
            assert (weak["lost"], weak["authority_limited"]) == (str(n), str(n))
    losses = list(csv.DictReader((env / "severity_losses.csv").open()))
    assert len(losses) == 2 * 3 and all(float(x["elevator_margin_min_deg"]) < 0
                                        for x in losses)
    assert (env / "severity_nominal.png").stat().st_size > 10_000
    assert (env / "severity_combined.png").stat().st_size > 10_000
    readme = (env / "README.md").read_text()
    assert "## Fault-severity maps" in readme and "authority-limited" in readme


def test_bad_map_seeds_is_one_line(tmp_path, capsys):
    status = command.main(["--envelope", "--map-seeds", "0", "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err
    assert status == 2 and "--map-seeds must be >= 1" in err and len(err.strip().splitlines()) == 1
