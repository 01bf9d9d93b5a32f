"""The study's stages in order (:mod:`cosim.study.design_study`): which candidates go on, which
runs each stage plans; one row per candidate accumulates what was measured.

Rows are plain dicts (the columns of ``candidates.csv``, :data:`cosim.study.design_study.report.
COLUMNS`); ``stage`` says how far a candidate went (1 linear only, 2 with the Tables 4-5 runs,
3 with the simulated delay margin, 4 with the scenario-VI loss rate).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from cosim.common.types import RunResult, RunSpec
from cosim.runner.execution import execute
from cosim.study.design_study import linear_screen, selection, simulated
from cosim.study.design_study.config import BASELINE, PAPER, Candidate, StudyConfig, references
from cosim.study.envelope import linear
from cosim.study.scenarios import load_scenarios

#: Scenarios of Tables 4-5 and of the delay-margin requirement; the scenario of the loss rate.
TABLE_SCENARIOS = ("I", "II", "III", "IV", "V", "VI")
DELAY_SCENARIOS = ("I", "II", "III", "IV")
LOSS_SCENARIO = "VI"


@dataclass
class Study:
    """What a study run measured: the rows, the long linear table, timings and run counts."""

    config: StudyConfig
    rows: list[dict[str, Any]]
    linear_rows: list[dict[str, Any]]
    seeds: list[int] = field(default_factory=list)
    t_end: float | None = None
    engine: str = "direct"
    wall: dict[str, float] = field(default_factory=dict)
    runs: dict[str, int] = field(default_factory=dict)
    failed: list[str] = field(default_factory=list)


@dataclass(frozen=True)
class Execution:
    """Where and how the runs go (:func:`cosim.runner.execution.execute`)."""

    ssp: str | Path | None = None
    delay_ssp: str | Path = "build/HypersonicL1Delay.ssp"
    delay_target: str = "TransportDelay.delay"
    workers: int | None = None
    scheduler: str | None = None
    progress: bool = True
    engine: str = "direct"
    t_end: float | None = None


def _row(c: Candidate) -> dict[str, Any]:
    return {"name": c.name, "variant": c.variant, **c.overrides, "stage": 1}


def _timed(study: Study, key: str, fn: Callable[[], Any]) -> Any:
    t0 = time.perf_counter()
    out = fn()
    study.wall[key] = time.perf_counter() - t0
    return out


def stage_linear(cfg: StudyConfig, ex: Execution) -> Study:
    """Stage 1: every grid point (once, with its first variant) and the two references."""
    cands = references() + cfg.candidates()
    points: dict[str, Candidate] = {}
    for c in cands:
        points.setdefault(c.point if c.values else c.name, c)
    study = Study(cfg, [_row(c) for c in cands], [])
    jobs = [(c.variant, c.values) for c in points.values()]
    results = _timed(study, "linear", lambda: linear_screen.screen(
        jobs, cfg.n_freq, ex.workers, ex.progress))
    by_point = dict(zip(points, results, strict=True))
    for c, row in zip(cands, study.rows, strict=True):
        lin = by_point[c.point if c.values else c.name]
        row.update(linear_screen.summary(lin))
        row.update(selection.linear_ok(row, cfg.targets))
        row["meets_linear"] = all(row[f"{lp}_{k}_ok"] for lp in selection.LOOPS
                                  for k in ("gm", "pm"))
    for key, c in points.items():
        for r in by_point[key]:
            study.linear_rows.append({"point": key if c.values else c.name, **r})
    return study


def _run(study: Study, key: str, pairs: Sequence[tuple[Candidate, RunSpec]], ex: Execution
         ) -> list[RunResult]:
    results: list[RunResult] = _timed(study, key, lambda: execute(
        [s for _, s in pairs], workers=ex.workers, scheduler=ex.scheduler,
        progress=ex.progress))
    study.runs[key] = len(results)
    study.failed += [f"{r.spec.label or r.spec.name}: {r.message}" for r in results
                     if r.status == "error"]
    return results


def stage_tables(study: Study, ex: Execution) -> None:
    """Stage 2: the Tables 4-5 runs of the references and of the candidates whose worst linear
    phase margin is at least ``screen_pm_deg`` with every condition closed-loop stable. A grid
    point runs I-IV once (with its first variant: the variants differ only in saturation, which
    the metrics of I-IV do not reach) and V-VI per variant."""
    cfg = study.config
    first = cfg.variants[0]
    pairs: list[tuple[Candidate, RunSpec]] = []
    rows = {r["name"]: r for r in study.rows}
    cands = {c.name: c for c in references() + cfg.candidates()}
    for name, row in rows.items():
        c = cands[name]
        reference = name in (BASELINE, PAPER)
        if not reference and not (row.get("stable") == 1.0
                                  and selection.worst_pm(row) >= cfg.screen_pm_deg):
            continue
        row["stage"] = 2
        own = TABLE_SCENARIOS if reference or c.variant == first else ("V", "VI")
        pairs += simulated.metric_specs([c], own, engine=ex.engine, t_end=ex.t_end, ssp=ex.ssp)
    results = _run(study, "tables", pairs, ex)
    metrics: dict[str, dict[str, dict[str, Any]]] = {}
    for (c, spec), r in zip(pairs, results, strict=True):
        metrics.setdefault(c.name, {})[spec.scenario] = simulated.metric_row(r)
    for name, row in rows.items():  # I-IV of the other variants: the first variant's runs
        c = cands[name]
        if row["stage"] >= 2 and c.variant != first and name not in (BASELINE, PAPER):
            twin = f"{name.split('-', 1)[0]}-{first}"  # c<index>-<variant>: the same point
            for scen in TABLE_SCENARIOS[:4]:
                metrics[name][scen] = metrics[twin][scen]
    base, paper = metrics[BASELINE], metrics[PAPER]
    for name, m in metrics.items():
        row = rows[name]
        for scen, mr in m.items():
            row[f"{scen}_holds"] = mr["holds"]
            for k in simulated.METRICS:
                row[f"{scen}_{k}"] = mr[k]
        kept, where = selection.improvement_kept(m, base, paper)
        row["kept_min"], row["kept_cell"] = kept, where
        row["holds_where_baseline_fails"] = selection.holds_where_baseline_fails(m, base)
        row["meets_tracking"] = (kept >= cfg.targets.improvement_kept
                                 and row["holds_where_baseline_fails"])


def stage_delay(study: Study, ex: Execution) -> None:
    """Stage 3: the simulated delay margin in I-IV of the references and of the candidates that
    meet the tracking requirement."""
    cfg = study.config
    cands = {c.name: c for c in references() + cfg.candidates()}
    chosen = [cands[r["name"]] for r in study.rows
              if r["name"] in (BASELINE, PAPER) or r.get("meets_tracking")]
    record: list[RunResult] = []
    brackets = _timed(study, "delay", lambda: simulated.delay_margins(
        chosen, DELAY_SCENARIOS, cfg.delay_limit_steps, ssp=ex.delay_ssp,
        target=ex.delay_target, workers=ex.workers, scheduler=ex.scheduler,
        progress=ex.progress, arity=max(1, ex.workers or 1), engine=ex.engine, t_end=ex.t_end,
        record=record))
    study.runs["delay"] = len(record)
    rows = {r["name"]: r for r in study.rows}
    for c in chosen:
        row = rows[c.name]
        row["stage"] = 3
        margins = []
        for s in DELAY_SCENARIOS:
            b = brackets[(c.name, s)]
            steps = b.hi  # limit + 1 when nothing up to the limit is lost
            row[f"{s}_sim_delay_s"] = round(steps * linear.T_S, 6)
            row[f"{s}_sim_delay_beyond_limit"] = b.margin is None
            margins.append(steps * linear.T_S)
        row["sim_delay_min_s"] = round(min(margins), 6)
        row["meets_delay"] = row["sim_delay_min_s"] >= cfg.targets.delay_margin_s


def loss_seeds(cfg: StudyConfig) -> list[int]:
    """The evaluation seeds of scenario VI: the same for every candidate, without the seeds any
    variant was tuned on (``tuned_on``)."""
    book = load_scenarios()
    skip = {s for v in (*cfg.variants, PAPER) for s in book.controller(v).tuned_on.get(
        LOSS_SCENARIO, ())}
    return simulated.seeds(cfg.vi_seeds, cfg.vi_base_seed, skip)


def finalists(study: Study) -> list[dict[str, Any]]:
    """The ``finalists`` best stage-3 candidates: those meeting the tracking and delay
    requirements first, then by worst linear phase margin, then gain margin."""
    pool = [r for r in study.rows if r["stage"] >= 3 and r["name"] not in (BASELINE, PAPER)]
    pool.sort(key=lambda r: (bool(r.get("meets_delay")), selection.worst_pm(r),
                             selection.worst_gm(r)), reverse=True)
    return pool[:study.config.finalists]


def stage_loss(study: Study, ex: Execution) -> None:
    """Stage 4: the scenario-VI loss rate of the finalists and of the paper's design."""
    cfg = study.config
    cands = {c.name: c for c in references() + cfg.candidates()}
    chosen = [cands[PAPER]] + [cands[r["name"]] for r in finalists(study)]
    study.seeds = loss_seeds(cfg)
    pairs = simulated.loss_specs(chosen, LOSS_SCENARIO, study.seeds, engine=ex.engine,
                                 t_end=ex.t_end, ssp=ex.ssp)
    results = _run(study, "loss", pairs, ex)
    grouped = simulated.group(pairs, results, lambda c, s: c.name)
    rows = {r["name"]: r for r in study.rows}
    for c in chosen:
        lr = simulated.loss_rate(grouped[c.name])
        row = rows[c.name]
        row["stage"] = max(row["stage"], 4)
        row.update({"vi_n": lr["n"], "vi_lost": lr["lost"], "vi_rate": lr["rate"],
                    "vi_lo": lr["lo"], "vi_hi": lr["hi"]})
    ref = rows[PAPER]
    for r in study.rows:
        if r.get("vi_rate") is not None:
            r["meets_loss"] = selection.loss_ok(r, ref)


def finish(study: Study) -> dict[str, Any] | None:
    """The Pareto front (tracking kept, simulated delay margin, worst phase margin; stage >= 3)
    and the chosen design (:func:`.selection.choose`)."""
    pool = [r for r in study.rows if r["stage"] >= 3]
    pts: list[tuple[float, ...]] = [
        tuple(x if math.isfinite(x) else math.nan
              for x in (float(r.get("kept_min", math.nan)),
                        float(r.get("sim_delay_min_s", math.nan)), selection.worst_pm(r)))
        for r in pool]
    for r, on in zip(pool, selection.pareto(pts), strict=True):
        r["pareto"] = on
    rows = {r["name"]: r for r in study.rows}
    pool = [r for r in study.rows if r["name"] not in (BASELINE, PAPER)]
    chosen = selection.choose(pool, rows[PAPER], study.config.targets)
    meets_all = chosen is not None and bool(chosen.get("meets_linear"))
    if chosen is None:  # the best trade, the requirements it misses in the README
        chosen = selection.best_trade(pool, rows[PAPER], study.config.targets)
    for r in study.rows:
        r["chosen"] = chosen is not None and r["name"] == chosen["name"]
        r["meets_all"] = r["chosen"] and meets_all
    return dict(chosen) if chosen else None


def run_study(cfg: StudyConfig, ex: Execution) -> Study:
    """All four stages (module docstring)."""
    t0 = time.perf_counter()
    study = stage_linear(cfg, ex)
    study.t_end = ex.t_end if ex.t_end is not None else load_scenarios().t_end
    study.engine = ex.engine
    stage_tables(study, ex)
    stage_delay(study, ex)
    stage_loss(study, ex)
    finish(study)
    study.wall["total"] = time.perf_counter() - t0
    return study
