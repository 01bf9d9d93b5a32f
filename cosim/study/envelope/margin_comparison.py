"""Simulated delay margins beside the linear ones, cell by cell.

The simulated margin of a (scenario, controller) cell (:mod:`cosim.study.envelope.delay_margin`,
the onset by the loss-of-control criterion) is compared with the linear loop's smallest delay on
both commands (``delay_both_s`` of ``linear_margins.csv``, :mod:`cosim.study.envelope.linear`) at
the linear condition that stands for the scenario (``[linear_margins.compare]`` of
``scenarios.toml``: a condition and the reason the two can differ). They agree when they are
within one communication step; otherwise the row names that reason.
"""

from __future__ import annotations

import tomllib
from collections.abc import Mapping, Sequence
from typing import Any

from cosim.study.scenarios import SCENARIO_FILE

COLUMNS = ("linear_condition", "linear_margin_s", "agreement")


def compare_table() -> dict[str, tuple[str, str]]:
    """``{scenario: (condition, reason it may differ)}`` of ``[linear_margins.compare]``."""
    with open(SCENARIO_FILE, "rb") as fh:
        sec = tomllib.load(fh).get("linear_margins", {}).get("compare", {})
    return {str(k): (str(v["condition"]), str(v.get("differs", ""))) for k, v in sec.items()}


def _seconds(text: str) -> float | None:
    try:
        return float(text)
    except ValueError:
        return None   # ">0.50": nothing lost up to the limit


def compare(rows: Sequence[Mapping[str, Any]], linear: Sequence[Mapping[str, Any]],
            step: float, table: Mapping[str, tuple[str, str]] | None = None
            ) -> list[dict[str, Any]]:
    """``rows`` (``delay_margin.csv``) with :data:`COLUMNS` added (empty where there is no
    linear value for the cell)."""
    table = compare_table() if table is None else table
    both = {(str(r["condition"]), str(r["controller"])): float(r["delay_both_s"])
            for r in linear}
    out = []
    for r in rows:
        cond, why = table.get(str(r["scenario"]), ("", ""))
        lin = both.get((cond, str(r["controller"])))
        extra = {"linear_condition": cond, "linear_margin_s": "", "agreement": ""}
        if lin is not None:
            extra["linear_margin_s"] = f"{lin:.2f}"
            sim = _seconds(str(r["margin_s"]))
            if sim is None:
                extra["agreement"] = f"differs: no loss up to the limit; {why}".rstrip("; ")
            else:
                steps = round(abs(sim - lin) / step)
                extra["agreement"] = ("within one step" if steps <= 1 else
                                      f"differs by {steps} steps: {why}".rstrip(": "))
        out.append({**dict(r), **extra})
    return out
