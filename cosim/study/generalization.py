"""Away from its tuning point: what ``augmented-sat`` costs and saves against ``augmented``.

``augmented-sat`` (``scenarios.toml``) was tuned on scenario VI seeds 9 and 12 and scenario V
(``tuned_on``). This study runs both configurations on a factorial grid of conditions around
scenario V that neither was tuned on (``[generalization]`` of ``scenarios.toml``: the velocity
step of the reference, the elevator's fault time and both effectivenesses), one run per cell and
configuration, each judged by the loss-of-control criterion (:mod:`cosim.study.judgment`).

Per cell: each configuration's verdict and E_Linf of V and gamma (eq. 28), and, where both hold,
the ratios ``E_Linf(augmented-sat) / E_Linf(augmented)`` (above 1: ``augmented-sat`` tracks
worse). Output, ``python -m cosim.study.generalization [OUT]`` (default ``results``), in
``OUT/generalization/``: ``grid.csv``, ``ratios.png`` (the ratios against each axis) and
``README.md`` (the loss counts with their Wilson intervals, the ratios' distribution overall and
per axis value, and where it costs).
"""

from __future__ import annotations

import argparse
import dataclasses
import itertools
import math
import statistics
import sys
import time
import tomllib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from cosim.batch.output_dir import BatchOutput, OutputError
from cosim.common.files import atomic_write, csv_text
from cosim.common.types import ConfigError, RunResult, RunSpec
from cosim.runner.execution import execute
from cosim.study import api
from cosim.study.judgment import HOLDS
from cosim.study.montecarlo import wilson_interval
from cosim.study.plots import _pyplot, _save
from cosim.study.reducers import METRICS_ONLY
from cosim.study.scenarios import SCENARIO_FILE

#: Entries of ``OUT`` the study owns.
OWNED = frozenset({"generalization"})
GRID_COLUMNS = ("cell", "{axes}", "controller", "verdict", "t_verdict", "V_Linf", "gamma_Linf")


@dataclass(frozen=True)
class Grid:
    """``[generalization]``: the scenario, the two configurations and the axes."""

    scenario: str
    configuration: str
    reference: str
    axes: tuple[tuple[str, tuple[float, ...]], ...]

    def cells(self) -> list[dict[str, float]]:
        """Every combination of the axes' values, ``{target: value}``."""
        names = [a for a, _ in self.axes]
        return [dict(zip(names, combo, strict=True))
                for combo in itertools.product(*(v for _, v in self.axes))]


def load_grid(path: str | Path = SCENARIO_FILE) -> Grid:
    """``[generalization]`` of the experiment file.

    Raises
    ------
    ConfigError
        The table is missing or malformed (one line naming the key).
    """
    with open(path, "rb") as fh:
        sec = tomllib.load(fh).get("generalization")
    if not isinstance(sec, dict):
        raise ConfigError(f"{Path(path).name}: no [generalization] table")
    try:
        axes = tuple((str(k), tuple(float(x) for x in v)) for k, v in sec["axes"].items())
        grid = Grid(str(sec["scenario"]), str(sec["configuration"]), str(sec["reference"]), axes)
    except (KeyError, TypeError, ValueError, AttributeError) as exc:
        raise ConfigError(f"{Path(path).name}: [generalization]: bad or missing {exc}") from None
    if not grid.axes or any(not v for _, v in grid.axes):
        raise ConfigError(f"{Path(path).name}: [generalization]: every axis needs values")
    return grid


def plan(grid: Grid, *, ssp: str | Path | None = None, engine: str = "direct",
         t_end: float | None = None) -> list[tuple[int, RunSpec]]:
    """``(cell index, spec)`` for every cell and both configurations (metrics and verdict only)."""
    out = []
    for i, cell in enumerate(grid.cells()):
        specs, _ = api.plan([grid.scenario], [grid.reference, grid.configuration],
                            overrides=cell, ssp=ssp, engine=engine, t_end=t_end)
        out += [(i, dataclasses.replace(s, reduce=METRICS_ONLY,
                                        label=f"{s.name}_cell{i}")) for s in specs]
    return out


def _row(grid: Grid, cell: int, res: RunResult) -> dict[str, object]:
    j = res.info.get("judgment") or {}
    m = res.info.get("metrics") or {}
    values = grid.cells()[cell]
    return {"cell": cell, **{k: f"{values[k]:g}" for k, _ in grid.axes},
            "controller": res.spec.controller,
            "verdict": j.get("verdict") or res.status,
            "t_verdict": "" if j.get("t_verdict") is None else f"{j['t_verdict']:.2f}",
            "V_Linf": f"{m.get('V_Linf', math.nan):.6g}",
            "gamma_Linf": f"{m.get('gamma_Linf', math.nan):.6g}"}


def ratios(grid: Grid, rows: Sequence[Mapping[str, object]]) -> list[dict[str, Any]]:
    """Per cell where both configurations hold: the axes' values and the two E_Linf ratios."""
    by: dict[int, dict[str, Mapping[str, object]]] = {}
    for r in rows:
        by.setdefault(int(str(r["cell"])), {})[str(r["controller"])] = r
    out = []
    for cell, pair in sorted(by.items()):
        a, x = pair.get(grid.reference), pair.get(grid.configuration)
        if a is None or x is None or a["verdict"] != HOLDS or x["verdict"] != HOLDS:
            continue
        if not (float(str(a["V_Linf"])) > 0 and float(str(a["gamma_Linf"])) > 0):
            continue  # no tracking error to compare with (a horizon before the steps)
        out.append({"cell": cell, **{k: float(str(a[k])) for k, _ in grid.axes},
                    "V": float(str(x["V_Linf"])) / float(str(a["V_Linf"])),
                    "gamma": float(str(x["gamma_Linf"])) / float(str(a["gamma_Linf"]))})
    return out


def _spread(values: Sequence[float]) -> str:
    if not values:
        return "n/a"
    return (f"median {statistics.median(values):.3f} (min {min(values):.3f}, "
            f"max {max(values):.3f})")


def readme(grid: Grid, rows: Sequence[Mapping[str, object]], wall_s: float) -> str:
    """``README.md`` of the study (module docstring)."""
    n_cells = len(grid.cells())
    rat = ratios(grid, rows)
    lines = [f"# {grid.configuration} away from its tuning point", "",
             f"Produced by `python -m cosim.study.generalization` (`cosim/study/generalization.py`"
             f"): scenario {grid.scenario} on a factorial grid of {n_cells} conditions "
             f"(`[generalization]` of `cosim/study/scenarios.toml`), one run of 300 s per cell "
             f"and configuration, {len(rows)} runs in {wall_s:.0f} s; each run judged by the "
             "loss-of-control criterion (docs/judgment.md). Axes:", ""]
    lines += [f"- `{k}`: {', '.join(f'{x:g}' for x in v)}" for k, v in grid.axes]
    lines += ["", "## Runs that do not hold", "",
              "| configuration | cells | do not hold | rate [95 % Wilson interval] | reasons |",
              "|---|---|---|---|---|"]
    for ctrl in (grid.reference, grid.configuration):
        mine = [r for r in rows if r["controller"] == ctrl]
        lost = [r for r in mine if r["verdict"] != HOLDS]
        lo, hi = wilson_interval(len(lost), len(mine))
        why: dict[str, int] = {}
        for r in lost:
            why[str(r["verdict"])] = why.get(str(r["verdict"]), 0) + 1
        lines.append(f"| {ctrl} | {len(mine)} | {len(lost)} | "
                     f"{100 * len(lost) / max(1, len(mine)):.1f} % [{100 * lo:.1f} .. "
                     f"{100 * hi:.1f} %] | "
                     + (", ".join(f"{n} {w}" for w, n in sorted(why.items())) or "-") + " |")
    only = _one_sided(grid, rows)
    lines += ["", f"Cells where only {grid.reference} holds: {only[grid.reference] or 'none'}; "
              f"only {grid.configuration}: {only[grid.configuration] or 'none'}.", "",
              f"## Tracking where both hold ({len(rat)} cells)", "",
              f"`E_Linf({grid.configuration}) / E_Linf({grid.reference})`, above 1: "
              f"{grid.configuration} tracks worse.", "",
              f"- V: {_spread([r['V'] for r in rat])}",
              f"- gamma: {_spread([r['gamma'] for r in rat])}", "",
              "| axis | value | cells | V ratio (median) | gamma ratio (median) |",
              "|---|---|---|---|---|"]
    for k, vals in grid.axes:
        for v in vals:
            sel = [r for r in rat if r[k] == v]
            if sel:
                lines.append(f"| `{k}` | {v:g} | {len(sel)} | "
                             f"{statistics.median(r['V'] for r in sel):.3f} | "
                             f"{statistics.median(r['gamma'] for r in sel):.3f} |")
    lines += ["", "## Where it costs", ""] + costs(rat) + [
        "", "Figure: `ratios.png` (each ratio against each axis; one point per cell where both "
        "hold, the median per axis value joined).", ""]
    return "\n".join(lines)


def _one_sided(grid: Grid, rows: Sequence[Mapping[str, object]]) -> dict[str, str]:
    by: dict[int, dict[str, str]] = {}
    for r in rows:
        by.setdefault(int(str(r["cell"])), {})[str(r["controller"])] = str(r["verdict"])
    out = {}
    for me, other in ((grid.reference, grid.configuration),
                      (grid.configuration, grid.reference)):
        cells = [c for c, v in sorted(by.items())
                 if v.get(me) == HOLDS and v.get(other, HOLDS) != HOLDS]
        out[me] = ", ".join(str(c) for c in cells)
    return out


def costs(rat: Sequence[Mapping[str, Any]]) -> list[str]:
    """Plain sentences: how often and how much the velocity and flight-path tracking get worse."""
    out = []
    for var, word in (("V", "velocity"), ("gamma", "flight-path")):
        worse = [r[var] for r in rat if r[var] > 1.0]
        if not rat:
            out.append(f"- {word} tracking: no cell where both hold.")
        elif not worse:
            out.append(f"- {word} tracking: never worse than `augmented` in the cells where "
                       "both hold.")
        else:
            out.append(f"- {word} tracking: worse in {len(worse)} of {len(rat)} cells, by "
                       f"{100 * (statistics.median(worse) - 1):.1f} % in the median of those "
                       f"and {100 * (max(worse) - 1):.1f} % at most.")
    return out


def plot(grid: Grid, rat: Sequence[Mapping[str, Any]], path: Path) -> Path:
    """``ratios.png``: the two ratios against each axis (module docstring)."""
    plt = _pyplot()
    fig, axes = plt.subplots(2, len(grid.axes), figsize=(3.4 * len(grid.axes), 6.0),
                             squeeze=False)
    for col, (k, vals) in enumerate(grid.axes):
        for row, var in enumerate(("V", "gamma")):
            ax = axes[row][col]
            xs = [r[k] for r in rat]
            ax.scatter(xs, [r[var] for r in rat], s=12, alpha=0.6)
            med = [(v, statistics.median([r[var] for r in rat if r[k] == v])) for v in vals
                   if any(r[k] == v for r in rat)]
            if med:
                ax.plot([m[0] for m in med], [m[1] for m in med], "k-o", ms=4, lw=1.2)
            ax.axhline(1.0, color="grey", lw=0.8, ls="--")
            ax.set_xlabel(k.split(".")[-1], fontsize=9)
            if col == 0:
                ax.set_ylabel(f"E_Linf({var}) ratio", fontsize=9)
            ax.grid(True, alpha=0.3)
    fig.suptitle(f"{grid.configuration} / {grid.reference}, scenario {grid.scenario} grid "
                 f"({len(rat)} cells where both hold; above 1: worse)", fontsize=11)
    fig.tight_layout()
    return _save(fig, path)


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m cosim.study.generalization [OUT] [--workers N] [--t-end S]``."""
    p = argparse.ArgumentParser(prog="python -m cosim.study.generalization",
                                description=__doc__.splitlines()[0])
    p.add_argument("out", nargs="?", default="results", help="output root (default: results)")
    p.add_argument("--workers", type=int, default=None, help="runs at once (default: cores)")
    p.add_argument("--t-end", type=float, default=None, help="horizon [s] (default: 300)")
    args = p.parse_args(argv)
    try:
        grid = load_grid()
        planned = plan(grid, t_end=args.t_end)
    except ConfigError as exc:
        print(f"{p.prog}: error: {exc}", file=sys.stderr)
        return 2
    try:  # OUT/generalization is replaced as a whole when the study ends (cosim/README.md)
        with BatchOutput(args.out, OWNED) as bo:
            t0 = time.perf_counter()
            results = execute([s for _, s in planned], workers=args.workers, progress=True)
            wall = time.perf_counter() - t0
            failed = [r for r in results if r.status == "error"]
            rows = [_row(grid, cell, r) for (cell, _), r in zip(planned, results, strict=True)]
            where = bo.staging / "generalization"
            where.mkdir(parents=True, exist_ok=True)
            columns = tuple(c for col in GRID_COLUMNS
                            for c in ([k for k, _ in grid.axes] if col == "{axes}" else [col]))
            atomic_write(where / "grid.csv", csv_text(rows, columns))
            plot(grid, ratios(grid, rows), where / "ratios.png")
            atomic_write(where / "README.md", readme(grid, rows, wall))
            bo.carry_over()
            bo.commit()
    except OutputError as exc:
        print(f"{p.prog}: error: {exc}", file=sys.stderr)
        return 2
    print(f"{len(results)} run(s) in {wall:.0f} s; results in {Path(args.out) / 'generalization'}"
          + (f"; {len(failed)} failed" if failed else ""))
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
