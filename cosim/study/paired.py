"""A configuration beyond the paper against ``augmented``, seed by seed, from a campaign.

Every configuration of a campaign runs on the same evaluation seeds (:mod:`cosim.study.montecarlo`),
so each seed gives a pair. For every configuration marked ``beyond_paper`` in ``scenarios.toml``
and every scenario of the campaign: how many pairs both hold, how many only one holds, and over
the pairs where both hold the ratios ``E_Linf(config) / E_Linf(augmented)`` of V and gamma
(eq. 28; above 1: the configuration tracks worse), as ``OUT/montecarlo/paired.md`` and a figure
``paired_<configuration>_<scenario>.png`` (the two ratios' distributions). Written at the end of
every campaign; read from ``runs.csv`` alone, so ``python -m cosim.study.paired [OUT]`` rewrites
it for a committed campaign.
"""

from __future__ import annotations

import csv
import math
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from cosim.common.files import atomic_write
from cosim.study.judgment import row_verdict
from cosim.study.plots import _pyplot, _save
from cosim.study.scenarios import load_scenarios

REFERENCE = "augmented"


def pairs(rows: Sequence[dict[str, str]], config: str, scenario: str) -> dict[str, Any]:
    """Counts and ratios of one configuration against :data:`REFERENCE` in one scenario."""
    by: dict[str, dict[str, dict[str, str]]] = {}
    for r in rows:
        if r["scenario"] == scenario and r["controller"] in (config, REFERENCE):
            by.setdefault(r["seed"], {})[r["controller"]] = r
    both = [p for p in by.values() if len(p) == 2]
    held = [p for p in both if row_verdict(p[config]) == row_verdict(p[REFERENCE]) == "holds"]
    ratios: dict[str, list[float]] = {"V": [], "gamma": []}
    for p in held:
        for var in ratios:
            a, x = float(p[REFERENCE][f"{var}_Linf"]), float(p[config][f"{var}_Linf"])
            if a > 0 and math.isfinite(a) and math.isfinite(x):
                ratios[var].append(x / a)
    return {"config": config, "scenario": scenario, "pairs": len(both), "both_hold": len(held),
            "only_reference": sum(row_verdict(p[REFERENCE]) == "holds"
                                  and row_verdict(p[config]) != "holds" for p in both),
            "only_config": sum(row_verdict(p[config]) == "holds"
                               and row_verdict(p[REFERENCE]) != "holds" for p in both),
            "ratios": ratios}


def _pct(values: Sequence[float]) -> str:
    if not values:
        return "n/a | n/a | n/a | n/a"
    p5, p50, p95 = np.percentile(values, (5, 50, 95))
    worse = sum(v > 1.0 for v in values) / len(values)
    return f"{p5:.3f} | {p50:.3f} | {p95:.3f} | {100 * worse:.1f} %"


def paired_markdown(results: Sequence[dict[str, Any]]) -> str:
    """``paired.md`` text."""
    lines = ["# Beyond the paper against `augmented`, seed by seed", "",
             "From `runs.csv`: every configuration ran on the same evaluation seeds; a pair is one "
             "seed of one scenario. Ratios `E_Linf(configuration) / E_Linf(augmented)` over the "
             "pairs where both hold (docs/judgment.md; above 1: the configuration tracks worse); "
             "`worse` is the share of those pairs above 1.", "",
             "| configuration | scenario | pairs | both hold | only augmented holds | only the "
             "configuration holds | variable | p5 | median | p95 | worse |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    for res in results:
        for var in ("V", "gamma"):
            lines.append(f"| {res['config']} | {res['scenario']} | {res['pairs']} | "
                         f"{res['both_hold']} | {res['only_reference']} | {res['only_config']} | "
                         f"E_Linf({var}) | {_pct(res['ratios'][var])} |")
    lines.append("")
    return "\n".join(lines)


def plot(res: dict[str, Any], path: Path) -> Path:
    """``paired_<configuration>_<scenario>.png``: the distributions of the two ratios."""
    plt = _pyplot()
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.6))
    for ax, var in zip(axes, ("V", "gamma"), strict=True):
        vals = res["ratios"][var]
        if vals:
            ax.hist(vals, bins=40, color="0.4")
        ax.axvline(1.0, color="red", lw=1.0, ls="--")
        ax.set_xlabel(f"E_Linf({var}) {res['config']} / {REFERENCE}")
        ax.set_ylabel("seeds")
        ax.grid(True, alpha=0.3)
    fig.suptitle(f"Scenario {res['scenario']}: {res['config']} against {REFERENCE}, "
                 f"{res['both_hold']} seeds where both hold (right of the red line: worse)",
                 fontsize=10)
    fig.tight_layout()
    return _save(fig, path)


def write_paired(out: str | Path) -> list[Path]:
    """Write ``paired.md`` and the figures into ``OUT/montecarlo`` (nothing without a campaign
    or without a configuration beyond the paper in it)."""
    where = Path(out) / "montecarlo"
    runs = where / "runs.csv"
    if not runs.is_file():
        return []
    with runs.open(newline="") as f:
        rows = list(csv.DictReader(f))
    present = {r["controller"] for r in rows}
    configs = [k for k, c in load_scenarios().controllers.items()
               if c.beyond_paper and k in present]
    if REFERENCE not in present or not configs:
        return []
    scenarios = sorted({r["scenario"] for r in rows})
    results = [pairs(rows, c, s) for c in configs for s in scenarios]
    paths = [atomic_write(where / "paired.md", paired_markdown(results))]
    paths += [plot(r, where / f"paired_{r['config']}_{r['scenario']}.png") for r in results
              if r["both_hold"]]
    return paths


if __name__ == "__main__":
    for p in write_paired(sys.argv[1] if len(sys.argv) > 1 else "results"):
        print(p)
