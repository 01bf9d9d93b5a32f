"""The committed delay-margin table (results/envelope/delay_margin.csv) holds: for two
of its cells, a 300-s run at the reported margin minus 0.01 s holds by the loss-of-control
criterion (docs/judgment.md) and a run at the margin does not, for the reason the table gives.
Direct engine (bit-identical to the FMI engine), as the table was made."""

from __future__ import annotations

import csv
import dataclasses
from pathlib import Path

import pytest

from cosim.runner.execution import execute
from cosim.study import api
from cosim.study.envelope.command import delay_target
from cosim.study.reducers import METRICS_ONLY
from cosim.study.run_judgment import holds

TABLE = Path(__file__).resolve().parents[2] / "results" / "envelope" / "delay_margin.csv"
CELLS = [("I", "augmented"), ("III", "baseline")]


@pytest.mark.slow
def test_two_committed_cells_hold(build_dir):
    rows = {(r["scenario"], r["controller"]): r for r in csv.DictReader(TABLE.open())}
    ssp = build_dir / "HypersonicL1Delay.ssp"
    target = delay_target(str(ssp))
    checks = []
    for scen, ctrl in CELLS:
        row = rows[scen, ctrl]
        assert row["searched_up_to_s"] == "0.50" and row["engine"] == "direct"
        margin = float(row["margin_s"])
        assert margin >= 0.02, (scen, ctrl, margin)
        (base,), _ = api.plan([scen], [ctrl], t_end=300.0, seed=1, ssp=ssp, engine="direct",
                              overrides={target: 0.0})
        for delay in (round(margin - 0.01, 2), margin):
            checks.append(dataclasses.replace(
                base, reduce=METRICS_ONLY, label=f"{scen}_{ctrl}_{delay}",
                start_values={**base.start_values, target: delay}))
    results = execute(checks, workers=2, progress=False)
    assert [holds(r) for r in results] == [True, False] * len(CELLS), \
        [(r.spec.name, r.status, r.info.get("judgment", {}).get("verdict")) for r in results]
    for (scen, ctrl), at_margin in zip(CELLS, results[1::2], strict=True):
        j = at_margin.info["judgment"]
        why = j["verdict"] + (f" of {j['verdict_signal']}" if j["verdict_signal"] else "")
        assert why == rows[scen, ctrl]["verdict_at_margin"], (scen, ctrl, why)
