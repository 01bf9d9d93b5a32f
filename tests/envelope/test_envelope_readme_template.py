"""``OUT/envelope/README.md`` is a template over a computed context
(``cosim/study/templates/envelope.md.j2``, ``envelope_parts.j2``): rendered from the committed
envelope's CSVs, it is the committed ``results/envelope/README.md`` byte for byte
(``readme_fixture/`` holds that file with the paths of the modules moved since it was generated
written as they are now; the wall times, and the severity findings of
:mod:`cosim.study.envelope.severity`, are taken as the committed file states them)."""

from __future__ import annotations

import csv
import os
from pathlib import Path

from cosim.study.envelope import command
from cosim.study.envelope.campaign_authority import lost_rows

ROOT = Path(__file__).resolve().parents[2]
RESULTS = ROOT / "results"
EXPECTED = Path(__file__).parent / "readme_fixture" / "README.md"


def _rows(path: Path) -> list[dict[str, str]]:
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def test_the_readme_renders_the_committed_envelope(monkeypatch):
    monkeypatch.setattr(os, "cpu_count", lambda: 2)  # the committed file's machine
    expected = EXPECTED.read_text()
    env = RESULTS / "envelope"
    maps_bullets = [line[2:] for line in expected.split("## Fault-severity maps")[1].splitlines()
                    if line.startswith("- ")]
    camp = {"rows": lost_rows(RESULTS / "montecarlo" / "runs.csv"),
            "path": "results/montecarlo/runs.csv"}
    sections = [
        ("Linear margins", command.linear_notes(
            _rows(env / "linear_margins.csv"),
            ("delta_e", 0.5, "elevator effectiveness of scenario V"))),
        ("Authority test of a campaign's lost runs",
         command._authority_notes(_rows(env / "authority.csv"), camp, 30.0, "direct")),
        ("Fault-severity maps", command._lines("maps", {
            "figures": ["severity_nominal.png", "severity_combined.png"], "runs": 1188,
            "t_end": 300.0, "engine": "direct", "ssp": "build/HypersonicL1.ssp", "wall_s": 565.0,
            "workers": 2, "seeds": 10, "findings": maps_bullets, "failed": []})),
    ]
    options = {"t_end": 300.0, "seed": 1, "step": 0.01, "limit_s": 0.5, "engine": "direct",
               "ssp": "build/HypersonicL1Delay.ssp", "total_runs": 108, "workers": 2}
    text = command.readme(_rows(env / "delay_margin.csv"), options, 26.0, [], sections, 637.0)
    assert text == expected


def test_the_fixture_is_the_committed_readme_with_the_moved_paths():
    committed = (RESULTS / "envelope" / "README.md").read_text()
    moved = (committed.replace("`cosim/envelope/", "`cosim/study/envelope/")
             .replace("`cosim/study/envelope/authority.py`", "`cosim/study/authority.py`")
             .replace("`cosim/scenarios.toml`", "`cosim/study/scenarios.toml`"))
    assert EXPECTED.read_text() == moved


def test_a_search_note_and_a_failed_map_run_are_listed():
    rows = [{"scenario": "I", "controller": "baseline", "margin_s": "0.23",
             "searched_up_to_s": "0.50", "runs": 6, "engine": "direct"}]
    options = {"t_end": 5.0, "seed": 1, "step": 0.01, "limit_s": 0.5, "engine": "direct",
               "ssp": "x.ssp", "total_runs": 6, "workers": 1}
    maps = command._lines("maps", {"figures": ["a.png"], "runs": 2, "t_end": 5.0,
                                   "engine": "direct", "ssp": "x.ssp", "wall_s": 1.0,
                                   "workers": 1, "seeds": 1, "findings": [],
                                   "failed": [("run-1", "boom")]})
    text = command.readme(rows, options, 1.0, ["I baseline: not monotone"],
                          [("Fault-severity maps", maps)])
    assert "\n- I baseline: not monotone\n" in text
    assert text.endswith("\n- FAILED map run run-1: boom\n")
    assert "Sections: time-delay margin by simulation, then fault-severity maps." in text
    assert "Whole regeneration" not in text
    assert "then nothing else." in command.readme(rows, options, 1.0, [])
