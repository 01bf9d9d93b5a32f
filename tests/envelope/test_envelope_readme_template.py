"""``OUT/envelope/README.md`` is a template over a computed context
(``cosim/study/templates/envelope.md.j2``, ``envelope_parts.j2``): rendered from the committed
envelope's CSVs, it is the committed ``results/envelope/README.md`` byte for byte (the wall
times and run counts, and the severity findings of :mod:`cosim.study.envelope.severity`, are
taken as the committed file states them)."""

from __future__ import annotations

import csv
import os
import re
from pathlib import Path

from cosim.study.envelope import command
from cosim.study.envelope.campaign_authority import lost_rows

ROOT = Path(__file__).resolve().parents[2]
RESULTS = ROOT / "results"


def _rows(path: Path) -> list[dict[str, str]]:
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def _number(pattern: str, text: str) -> float:
    found = re.search(pattern, text)
    assert found, pattern
    return float(found.group(1))


def test_the_readme_renders_the_committed_envelope(monkeypatch):
    monkeypatch.setattr(os, "cpu_count", lambda: 2)  # the committed file's machine
    env = RESULTS / "envelope"
    expected = (env / "README.md").read_text()
    maps_text = expected.split("## Fault-severity maps")[1]
    maps_bullets = [line[2:] for line in maps_text.splitlines() if line.startswith("- ")]
    sections = [
        ("Linear margins", command.linear_notes(
            _rows(env / "linear_margins.csv"),
            ("delta_e", 0.5, "elevator effectiveness of scenario V"))),
    ]
    if "## Authority test of a campaign's lost runs" in expected:
        camp = {"rows": lost_rows(RESULTS / "montecarlo" / "runs.csv"),
                "path": "results/montecarlo/runs.csv"}
        sections.append(("Authority test of a campaign's lost runs", command._authority_notes(
            _rows(env / "authority.csv"), camp,
            _number(r"re-run with data \(direct engine, (\d+) s\)", expected), "direct")))
    sections.append(("Fault-severity maps", command._lines("maps", {
        "figures": ["severity_nominal.png", "severity_combined.png"],
        "runs": int(_number(r"(\d+) runs of 300 s", maps_text)), "t_end": 300.0,
        "engine": "direct", "ssp": "build/HypersonicL1.ssp",
        "wall_s": _number(r"in (\d+) s on \d+ worker", maps_text), "workers": 2,
        "seeds": int(_number(r"(\d+) seeds per cell", maps_text)), "findings": maps_bullets,
        "failed": []})))
    options = {"t_end": 300.0, "seed": 1, "step": 0.01, "limit_s": 0.5, "engine": "direct",
               "ssp": "build/HypersonicL1Delay.ssp",
               "total_runs": int(_number(r"(\d+) runs on \d+ worker\(s\) in", expected)),
               "workers": 2,
               "command": re.search(r"Produced by one command, `([^`]+)`", expected).group(1)}
    if "## Authority test of a campaign's lost runs" in expected:  # the committed campaign's
        assert "--campaign results/montecarlo/runs.csv" in options["command"]
    text = command.readme(_rows(env / "delay_margin.csv"), options,
                          _number(r"worker\(s\) in (\d+) s wall time", expected), [], sections,
                          _number(r"Whole regeneration: (\d+) s", expected))
    assert text == expected


def test_a_search_note_and_a_failed_map_run_are_listed():
    rows = [{"scenario": "I", "controller": "baseline", "margin_s": "0.23",
             "searched_up_to_s": "0.50", "runs": 6, "engine": "direct"}]
    options = {"t_end": 5.0, "seed": 1, "step": 0.01, "limit_s": 0.5, "engine": "direct",
               "ssp": "x.ssp", "total_runs": 6, "workers": 1,
               "command": "hsvl1-cosim envelope"}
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
