"""Delay margin by simulation, end to end on a short horizon (cosim/run.py --envelope).

The search runs with the direct engine; the two runs that define each margin (margin - 0.01 s
stays, margin leaves) are then run again, independently, with the FMI engine and full data.
"""

from __future__ import annotations

import csv
import dataclasses
import re

import pyarrow.parquet as pq

from cosim.runner.execution import execute
from cosim.study import api
from cosim.study.envelope import command

T_END = 15.0
LIMIT = 0.12


def test_margin_minus_one_step_stays_and_margin_leaves(build_dir, tmp_path, capsys):
    out = tmp_path / "out"
    status = command.main(["--envelope", "--no-linear", "--no-maps", "--scenarios", "I,III",
                           "--controllers",
                           "augmented",
                           "--t-end", str(T_END), "--delay-limit", str(LIMIT), "--workers", "2",
                           "--no-progress", "--out", str(out),
                           "--ssp", str(build_dir / "HypersonicL1Delay.ssp")])
    err = capsys.readouterr().err
    assert status == 0, err
    last = err.strip().splitlines()[-1]  # the number of runs and the total wall time
    assert re.search(r"\d+ runs, \d+ s in all", last), last
    rows = list(csv.DictReader((out / "envelope" / "delay_margin.csv").open()))
    assert [(r["scenario"], r["controller"]) for r in rows] == [("I", "augmented"),
                                                                ("III", "augmented")]
    assert all(r["engine"] == "direct" and r["searched_up_to_s"] == "0.12" for r in rows)
    margins = {r["scenario"]: float(r["margin_s"]) for r in rows}  # both cells have a margin
    assert all(0.01 <= m <= LIMIT for m in margins.values())
    specs, _ = api.plan(list(margins), ["augmented"], t_end=T_END, seed=1, engine="fmi",
                        ssp=build_dir / "HypersonicL1Delay.ssp",
                        overrides={"TransportDelay.delay": 0.0})
    checks = [dataclasses.replace(s, start_values={**s.start_values, "TransportDelay.delay":
                                                   round(margins[s.scenario] - d, 2)},
                                  label=f"{s.name}_{d}")
              for s in specs for d in (0.01, 0.0)]
    results = execute(checks, workers=2, progress=False)
    assert [r.status for r in results] == ["ok", "unstable"] * len(margins)
    readme = (out / "envelope" / "README.md").read_text()
    assert "### Findings" in readme and "ref. [37]" in readme and "wall time" in readme
    # the exact command (options that differ from their defaults), to reproduce the batch
    assert (f"`hsvl1-cosim envelope --scenarios I,III --controllers augmented --t-end 15 --out "
            f"{out} --workers 2 --ssp {build_dir / 'HypersonicL1Delay.ssp'} --delay-limit 0.12 "
            f"--no-linear --no-maps`") in readme
    # a Parquet copy of each table, the same values (an empty cell null)
    table = pq.read_table(out / "envelope" / "delay_margin.parquet").to_pylist()
    assert [{k: "" if v is None else str(v) for k, v in r.items()} for r in table] == [
        {k: str(v) for k, v in r.items()} for r in _typed(rows)]


def _typed(rows: list[dict[str, str]]) -> list[dict[str, object]]:
    """The CSV rows with numbers as numbers (what Parquet keeps)."""
    def cell(v: str) -> object:
        try:
            return int(v)
        except ValueError:
            try:
                return float(v)
            except ValueError:
                return v
    return [{k: cell(v) for k, v in r.items()} for r in rows]
