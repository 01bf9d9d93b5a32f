"""Fault-severity maps: where on the actuator-fault grid each controller holds.

The grid and its settings are data: ``[severity_map]`` of ``cosim/study/scenarios.toml`` gives two
axes (a start value each, e.g. the elevator effectiveness after its fault time and the engine
effectiveness after its own), the settings (a scenario of the same file each: one run per cell when
the scenario has no random process, ``seeds`` seeds per cell when it has one) and the scenario whose
cell is marked (the paper's scenario V). Every run is metrics-only, with the authority test of a
lost run made in the worker (``RunSpec.authority_test``,
:mod:`cosim.study.authority`).

Per cell (setting, controller, row value, column value) the map reports: runs, runs that hold
by the loss-of-control criterion (:mod:`cosim.study.judgment`) and their fraction (of the runs
that finished: ``ok`` or ``unstable``), runs that do not hold (``lost``), of which those that
left the envelope (``departed``) and how many of those are authority-limited, errors, and the
median E_Linf of gamma [deg] and V [ft/s] (eq. 28) over the runs that hold.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from cosim.common.files import csv_text
from cosim.common.types import ConfigError, RunResult, RunSpec
from cosim.study import api
from cosim.study.montecarlo import is_random
from cosim.study.reducers import AUTHORITY_AND_METRICS
from cosim.study.run_judgment import holds
from cosim.study.scenarios import SCENARIO_FILE, load_scenarios
from cosim.study.verdicts import AUTHORITY_LIMITED, RECORD_KEYS

MAP_COLUMNS = ("setting", "controller", "{row}", "{column}", "runs", "holds",
               "fraction_holds", "lost", "departed", "authority_limited", "errors",
               "median_gamma_Linf_deg", "median_V_Linf_ft_s", "engine")
LOSS_COLUMNS = ("setting", "controller", "{row}", "{column}", "seed", "verdict", "t_verdict",
                "t_unstable", *RECORD_KEYS)


@dataclass(frozen=True)
class Axis:
    """One axis of the grid: the start value it sets and its values (in the order shown)."""

    name: str
    target: str
    label: str
    values: tuple[float, ...]


@dataclass(frozen=True)
class Setting:
    """A map setting: the scenario whose start values every cell starts from."""

    name: str
    scenario: str
    description: str


@dataclass(frozen=True)
class MapDefinition:
    """``[severity_map]`` of ``scenarios.toml``."""

    rows: Axis
    columns: Axis
    settings: tuple[Setting, ...]
    seeds: int
    mark: str

    def columns_for(self, template: Sequence[str]) -> tuple[str, ...]:
        """``template`` with ``{row}``/``{column}`` replaced by the axes' names."""
        return tuple(c.format(row=self.rows.name, column=self.columns.name) for c in template)


def _axis(sec: Mapping[str, Any], key: str) -> Axis:
    a = sec[key]
    values = tuple(float(v) for v in a["values"])
    if not values or len(set(values)) != len(values):
        raise ValueError(f"{key}.values must be distinct and not empty")
    return Axis(str(a["name"]), str(a["target"]), str(a["label"]), values)


def load_definition(path: Path = SCENARIO_FILE) -> MapDefinition:
    """Read and check ``[severity_map]`` (scenarios must exist in the same file).

    Raises
    ------
    ConfigError
        The section is missing or malformed (one line naming what).
    """
    with open(path, "rb") as fh:
        sec = tomllib.load(fh).get("severity_map")
    if sec is None:
        raise ConfigError(f"{path.name}: no [severity_map] section")
    try:
        settings = tuple(Setting(str(k), str(v["scenario"]), str(v.get("description", "")))
                         for k, v in sec["settings"].items())
        defn = MapDefinition(_axis(sec, "rows"), _axis(sec, "columns"), settings,
                             int(sec["seeds"]), str(sec["mark"]))
    except (KeyError, TypeError, ValueError, AttributeError) as exc:
        raise ConfigError(f"{path.name}: malformed [severity_map] ({exc})") from None
    book = load_scenarios(path)
    for s in (*(x.scenario for x in defn.settings), defn.mark):
        if s not in book.scenarios:
            raise ConfigError(f"{path.name}: [severity_map] names scenario {s!r}, which is not "
                              "defined")
    if defn.seeds < 1:
        raise ConfigError(f"{path.name}: [severity_map] seeds must be >= 1, got {defn.seeds}")
    return defn


def with_seeds(defn: MapDefinition, seeds: int | None) -> MapDefinition:
    """``defn`` with ``seeds`` seeds per random cell (None: unchanged)."""
    if seeds is None:
        return defn
    if seeds < 1:
        raise ConfigError(f"--map-seeds must be >= 1, got {seeds}")
    return dataclasses.replace(defn, seeds=seeds)


def mark_cell(defn: MapDefinition) -> tuple[float, float]:
    """``(row, column)`` values of the marked scenario: its start values for the two targets,
    else the vehicle's defaults (:func:`cosim.study.run_judgment.vehicle_setup`)."""
    from cosim.study.run_judgment import vehicle_setup

    starts = load_scenarios().scenario(defn.mark).start_values
    _, settings = vehicle_setup(starts)

    def value(axis: Axis) -> float:
        if axis.target in starts:
            return float(starts[axis.target])
        return float(getattr(settings, axis.target.rpartition(".")[2]))
    return (value(defn.rows), value(defn.columns))


@dataclass(frozen=True)
class Cell:
    """Key of one map cell."""

    setting: str
    controller: str
    row: float
    column: float


def plan_map(defn: MapDefinition, controllers: Sequence[str], *, t_end: float | None,
             seed: int, ssp: str | Path, engine: str) -> list[tuple[Cell, RunSpec]]:
    """Every run of the maps, each with its cell; every value checked before anything runs.

    The runs of a random setting use the seeds ``seed .. seed + defn.seeds - 1``; a setting
    without a random process has one run per cell (seed ``seed``).
    """
    book = load_scenarios()
    out: list[tuple[Cell, RunSpec]] = []
    for st in defn.settings:
        random = is_random(book.scenario(st.scenario).start_values)
        seeds = range(seed, seed + (defn.seeds if random else 1))
        for r in defn.rows.values:
            for c in defn.columns.values:
                specs, _ = api.plan([st.scenario], controllers, t_end=t_end, seed=seed,
                                    overrides={defn.rows.target: r, defn.columns.target: c},
                                    ssp=ssp, engine=engine,
                                    origins={defn.rows.target: f"severity map {defn.rows.name}",
                                             defn.columns.target: f"severity map "
                                                                  f"{defn.columns.name}"})
                for spec in specs:
                    for s in seeds:
                        out.append((Cell(st.name, spec.controller, r, c), dataclasses.replace(
                            spec, seed=s, reduce=AUTHORITY_AND_METRICS,
                            label=f"map_{st.name}_{spec.controller}_{defn.rows.name}{r:g}_"
                                  f"{defn.columns.name}{c:g}_seed{s}")))
    return out


def _median(values: Sequence[float]) -> float:
    a = [v for v in values if v is not None and math.isfinite(v)]
    return float(np.median(a)) if a else math.nan


def _num(x: float, fmt: str) -> str:
    return "" if not math.isfinite(x) else format(x, fmt)


def aggregate(defn: MapDefinition, cells: Sequence[Cell], results: Sequence[RunResult]
              ) -> tuple[list[dict[str, object]], list[dict[str, object]]]:
    """Rows of ``severity_map.csv`` and ``severity_losses.csv`` (module docstring).

    ``cells[i]`` is the cell of ``results[i]``; cells come out in the order first seen.
    """
    groups: dict[Cell, list[RunResult]] = {}
    for cell, res in zip(cells, results, strict=True):
        groups.setdefault(cell, []).append(res)
    rn, cn = defn.rows.name, defn.columns.name
    rows, losses = [], []
    for cell, rs in groups.items():
        done_runs = [r for r in rs if r.status in ("ok", "unstable")]
        held = [r for r in done_runs if holds(r)]
        lost = [r for r in done_runs if not holds(r)]
        departed = [r for r in done_runs if r.status == "unstable"]
        done = len(done_runs)
        metrics = [r.info.get("metrics", {}) for r in held]
        rows.append({
            "setting": cell.setting, "controller": cell.controller, rn: f"{cell.row:g}",
            cn: f"{cell.column:g}", "runs": len(rs), "holds": len(held),
            "fraction_holds": _num(len(held) / done if done else math.nan, ".3f"),
            "lost": len(lost), "departed": len(departed),
            "authority_limited": sum((r.info.get("authority") or {}).get("authority")
                                     == AUTHORITY_LIMITED for r in departed),
            "errors": len(rs) - done,
            "median_gamma_Linf_deg": _num(_median([m.get("gamma_Linf", math.nan)
                                                   for m in metrics]), ".4g"),
            "median_V_Linf_ft_s": _num(_median([m.get("V_Linf", math.nan) for m in metrics]),
                                       ".4g"),
            "engine": rs[0].spec.engine})
        for r in lost:
            auth = r.info.get("authority") or {}
            j = r.info.get("judgment") or {}
            losses.append({"setting": cell.setting, "controller": cell.controller,
                           rn: f"{cell.row:g}", cn: f"{cell.column:g}", "seed": r.spec.seed,
                           "verdict": j.get("verdict", "departure"),
                           "t_verdict": "" if j.get("t_verdict") is None
                           else f"{j['t_verdict']:.2f}",
                           "t_unstable": "" if r.t_unstable is None else f"{r.t_unstable:.2f}",
                           **{k: auth.get(k, "") for k in RECORD_KEYS}})
    return rows, losses


def map_csv(defn: MapDefinition, rows: Sequence[dict[str, object]]) -> str:
    """``severity_map.csv`` text."""
    return csv_text(rows, defn.columns_for(MAP_COLUMNS))


def losses_csv(defn: MapDefinition, rows: Sequence[dict[str, object]]) -> str:
    """``severity_losses.csv`` text: one line per lost run of the maps."""
    return csv_text(rows, defn.columns_for(LOSS_COLUMNS))


def _grid(defn: MapDefinition, rows: Sequence[dict[str, object]], setting: str,
          controller: str, key: str) -> np.ndarray:
    rn, cn = defn.rows.name, defn.columns.name
    by = {(float(str(r[rn])), float(str(r[cn]))): r for r in rows
          if r["setting"] == setting and r["controller"] == controller}
    g = np.full((len(defn.rows.values), len(defn.columns.values)), math.nan)
    for i, rv in enumerate(defn.rows.values):
        for j, cv in enumerate(defn.columns.values):
            r = by.get((rv, cv))
            if r is not None and str(r[key]) != "":
                g[i, j] = float(str(r[key]))
    return g


def _cell_text(ax, i: int, j: int, frac: float, held: float, runs: float, gamma: float) -> None:
    """A map cell's text: ``holds/runs`` and the median ``E_Linf(gamma)``, in white on the dark
    ends of the colour map and black elsewhere, 8 pt."""
    if math.isnan(frac):
        ax.text(j, i, "n/a", ha="center", va="center", fontsize=8, color="0.3")
        return
    text = f"{held:.0f}/{runs:.0f}" if not (math.isnan(held) or math.isnan(runs)) \
        else f"{frac:.2g}"
    if not math.isnan(gamma):
        text += f"\n{gamma:.2g} deg"
    from matplotlib import patheffects

    dark = frac < 0.2 or frac > 0.85  # RdYlGn: dark red and dark green at the ends
    ax.text(j, i, text, ha="center", va="center", fontsize=8,
            color="white" if dark else "black", fontweight="bold" if dark else "normal",
            path_effects=[patheffects.withStroke(linewidth=2.2,  # legible over the hatching
                                                 foreground="black" if dark else "white")])


def plot_maps(defn: MapDefinition, rows: Sequence[dict[str, object]], out: Path
              ) -> list[Path]:
    """``severity_<setting>.png``: per setting the controllers side by side; colour = fraction
    of runs that hold, text = that fraction and the median E_Linf(gamma) [deg]; hatched:
    every loss of the cell a departure and authority-limited; framed: the marked scenario's
    cell."""
    from matplotlib.patches import Rectangle

    from cosim.study.plots import _pyplot, _save

    plt = _pyplot()
    mark = mark_cell(defn)
    paths = []
    for st in defn.settings:
        ctrls = list(dict.fromkeys(str(r["controller"]) for r in rows
                                   if r["setting"] == st.name))
        if not ctrls:
            continue
        fig, axes = plt.subplots(1, len(ctrls), figsize=(3.4 * len(ctrls) + 1.4, 4.6),
                                 squeeze=False, layout="constrained")
        for ax, ctrl in zip(axes[0], ctrls, strict=True):
            frac = _grid(defn, rows, st.name, ctrl, "fraction_holds")
            gam = _grid(defn, rows, st.name, ctrl, "median_gamma_Linf_deg")
            lost = _grid(defn, rows, st.name, ctrl, "lost")
            auth = _grid(defn, rows, st.name, ctrl, "authority_limited")
            held = _grid(defn, rows, st.name, ctrl, "holds")
            runs = _grid(defn, rows, st.name, ctrl, "runs") \
                - np.nan_to_num(_grid(defn, rows, st.name, ctrl, "errors"))  # that finished
            im = ax.imshow(frac, cmap="RdYlGn", vmin=0.0, vmax=1.0, aspect="auto")
            for i in range(frac.shape[0]):
                for j in range(frac.shape[1]):
                    _cell_text(ax, i, j, frac[i, j], held[i, j], runs[i, j], gam[i, j])
                    if lost[i, j] > 0 and auth[i, j] == lost[i, j]:
                        ax.add_patch(Rectangle((j - 0.5, i - 0.5), 1, 1, fill=False,
                                               hatch="//", edgecolor="black", lw=0,
                                               alpha=0.45))
            if mark[0] in defn.rows.values and mark[1] in defn.columns.values:
                i, j = defn.rows.values.index(mark[0]), defn.columns.values.index(mark[1])
                ax.add_patch(Rectangle((j - 0.5, i - 0.5), 1, 1, fill=False, edgecolor="blue",
                                       lw=2.2))
            ax.set_xticks(range(len(defn.columns.values)),
                          [f"{v:g}" for v in defn.columns.values])
            ax.set_yticks(range(len(defn.rows.values)), [f"{v:g}" for v in defn.rows.values])
            ax.set_xlabel(defn.columns.label, fontsize=9)
            ax.set_title(ctrl, fontsize=10)
        axes[0][0].set_ylabel(defn.rows.label, fontsize=9)
        fig.colorbar(im, ax=list(axes[0]), shrink=0.85, label="fraction of runs that hold")
        fig.suptitle(f"Fault severity, {st.name} ({st.description}). Cell text: runs that hold "
                     "of runs (n), median E_Linf(gamma) [deg] of those; blue frame: scenario "
                     f"{defn.mark}; hatched: every loss a departure at the authority limit",
                     fontsize=9)
        paths.append(_save(fig, out / f"severity_{st.name}.png"))
    return paths


def findings(defn: MapDefinition, rows: Sequence[dict[str, object]],
             losses: Sequence[dict[str, object]]) -> list[str]:
    """README sentences computed from the map tables: per setting and controller the cells held
    by every run, the runs lost and how many authority-limited, and the marked cell."""
    mark = mark_cell(defn)
    rn, cn = defn.rows.name, defn.columns.name
    out = []
    for st in defn.settings:
        for ctrl in dict.fromkeys(str(r["controller"]) for r in rows if r["setting"] == st.name):
            rs = [r for r in rows if r["setting"] == st.name and r["controller"] == ctrl]
            full = [r for r in rs if r["fraction_holds"] == "1.000"]
            n_lost = sum(int(str(r["lost"])) for r in rs)
            n_runs = sum(int(str(r["runs"])) for r in rs)
            n_auth = sum(int(str(r["authority_limited"])) for r in rs)
            n_dep = sum(int(str(r["departed"])) for r in rs)
            only_auth = [r for r in rs if int(str(r["lost"])) > 0
                         and r["authority_limited"] == r["lost"]]
            m = next((r for r in rs if float(str(r[rn])) == mark[0]
                      and float(str(r[cn])) == mark[1]), None)
            at_mark = (f"; at scenario {defn.mark}'s cell ({rn} {mark[0]:g}, {cn} {mark[1]:g}) "
                       f"{m['holds']} of {m['runs']} hold" if m else "")
            lowest = _lowest_held(defn, rs)
            out.append(f"- {st.name}, {ctrl}: every run holds in {len(full)} of {len(rs)} cells; "
                       f"{n_lost} of {n_runs} runs do not hold, {n_dep} of them departed, of "
                       f"which {n_auth} authority-limited ({len(only_auth)} cell(s) where every "
                       f"loss is authority-limited){at_mark}. {lowest}")
    return out


def _lowest_held(defn: MapDefinition, rs: Sequence[dict[str, object]]) -> str:
    """"Lowest row value with every run holding, per column value" sentence."""
    rn, cn = defn.rows.name, defn.columns.name
    parts = []
    for cv in defn.columns.values:
        held = [float(str(r[rn])) for r in rs if float(str(r[cn])) == cv
                and r["fraction_holds"] == "1.000"]
        parts.append(f"{cn} {cv:g}: {min(held):g}" if held else f"{cn} {cv:g}: none")
    return f"Lowest {rn} with every run holding, by {cn}: " + ", ".join(parts) + "."
