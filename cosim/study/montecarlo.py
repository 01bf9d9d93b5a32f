"""Monte-Carlo campaigns: N seeds of each random scenario, both controllers (docs/spec.md, section
6).

``python cosim/run.py --monte-carlo N`` plans the usual scenario/controller matrix (restricted to
the scenarios that have a random process: II, III, IV, VI unless ``--scenarios`` narrows it),
repeats it for the seeds ``base, base + 1, ..., base + N - 1`` (``base`` = ``--seed``, default the
scenario file's seed) and runs everything through :func:`cosim.runner.execution.execute`: forked
children of the batch, ``--workers`` at a time, or an existing cluster (``--scheduler``). The
process that forks the runs instantiates every FMU once (:func:`cosim.runner.isolation.warm`) and
each run's child inherits a fresh instance, so a campaign unpacks and instantiates every FMU once
per forking process.

A campaign run names the reducer ``AUTHORITY_AND_METRICS`` (:mod:`cosim.study.reducers`): the
worker computes the four metrics (:mod:`cosim.study.metrics`) and the authority test of a lost
run, and sends back a result without time series, so neither memory nor disk grows
with the number of runs. A run's outcome depends only on its spec (seed included), never on the
worker or on the runs made before it in that process: same seed, same result on one process or many.

Output under ``OUT/montecarlo/``, written into the batch's staging directory and swapped in at the
end like every batch (:mod:`cosim.batch.output_dir`,
:func:`cosim.study.batches.run_campaign_batch`):

``runs.csv``
    One row per finished run: ``seed,scenario,controller,V_Linf,V_L2,gamma_Linf,gamma_L2,status,
    t_unstable,verdict,t_verdict,verdict_signal,<control activity>,authority,t_no_return,no_trim_s,
    elevator_margin_min_deg,engine_margin_min,recovery,wall_time_s,message``; each result's line
    appended as it arrives and the file written again, sorted, when the campaign ends (also when
    it is interrupted), so an interrupted campaign keeps every finished row. ``verdict`` is the
    loss-of-control verdict (:mod:`cosim.study.judgment`: holds, departure, oscillation, wind-up,
    tracking) with the time it was decided and the signal that decided it, followed by the
    control activity. For a run that left the envelope (``unstable``) ``authority`` is the
    verdict of the authority test at its point of no return, made in the worker
    (:mod:`cosim.study.authority`: ``authority-limited``, ``controller-lost``, or ``untested``
    with the reason in ``message``), with the smallest static margins before it and the outcome
    of the recovery attempt.
``summary.md``
    Per scenario and controller: runs, the loss rate (runs that do not hold) with its Wilson
    interval, the departures, errors, how many departures are authority-limited, mean, std, p5,
    p50, p95 of each metric over the runs that hold, and the control activity. A campaign that
    did not finish (Ctrl-C, cluster error) says so and names the seeds that ran
    (:func:`seed_coverage`).
``judgment_sensitivity.csv``
    Per scenario and controller, the number of runs that do not hold with each threshold of the
    criterion halved and doubled.
``box_<scenario>.png``
    Box plots of the controllers side by side, the four metrics (runs that hold).
``paired.md``, ``paired_<configuration>_<scenario>.png``
    A configuration beyond the paper against ``augmented``, seed by seed
    (:mod:`cosim.study.paired`).
``campaign.json``
    Options, seeds, tool versions, wall time.
"""

from __future__ import annotations

import csv
import io
import json
import math
import sys
import time
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from cosim.batch import outcome
from cosim.common.files import atomic_write, jsonable, tool_versions
from cosim.common.signals import STOP, signal_name
from cosim.common.types import RunResult, RunSpec
from cosim.runner import execution
from cosim.study.judgment import ACTIVITY_KEYS, DEPARTURE, HOLDS, REASONS
from cosim.study.metrics import METRIC_COLUMNS, SCENARIO_ORDER, reduce_result
from cosim.study.reducers import AUTHORITY_AND_METRICS
from cosim.study.rendering import macro, render
from cosim.study.run_judgment import judgment_record
from cosim.study.scenarios import is_random, load_scenarios  # noqa: F401 - is_random: re-exported
from cosim.study.verdicts import AUTHORITY_LIMITED, RECORD_KEYS, UNTESTED

#: The verdict columns of ``runs.csv`` (:func:`cosim.study.run_judgment.judgment_record`).
VERDICT_COLUMNS = ("verdict", "t_verdict", "verdict_signal")
#: Exposure columns of ``runs.csv``: the longest time beyond each threshold of the criterion
#: (:func:`cosim.study.judgment.exposure`), so that the summary can be made again from the file.
EXPOSURE_COLUMNS = ("exposure:oscillation:q", "exposure:oscillation:delta_e_c",
                    "exposure:oscillation:Phi_c", "exposure:wind-up:delta_e_c",
                    "exposure:wind-up:Phi_c", "exposure:tracking:V", "exposure:tracking:gamma")
RUN_COLUMNS: tuple[str, ...] = (("seed", "scenario", "controller")
                                + tuple(f"{v}_{m}" for v, m in METRIC_COLUMNS)
                                + ("status", "t_unstable") + VERDICT_COLUMNS
                                + tuple(k for k, _u in ACTIVITY_KEYS) + RECORD_KEYS
                                + EXPOSURE_COLUMNS + ("wall_time_s", "message"))
#: Confidence level of the loss-rate intervals (Wilson score interval).
CONFIDENCE = 0.95
UNITS = {"V": "ft/s", "gamma": "deg"}
#: Controllers in the order of ``[controllers]`` of ``scenarios.toml`` (the paper's two first).
CONTROLLER_ORDER = tuple(load_scenarios().controllers)
PERCENTILES = (5.0, 50.0, 95.0)


def seeds(n: int, base: int, exclude: Iterable[int] = ()) -> list[int]:
    """The campaign's ``n`` evaluation seeds: ``base, base + 1, ...`` without ``exclude``."""
    skip = set(exclude)
    out: list[int] = []
    s = base
    while len(out) < n:
        if s not in skip:
            out.append(s)
        s += 1
    return out


def tuning_seeds(specs: Sequence[RunSpec]) -> dict[str, dict[str, list[int]]]:
    """The seeds the specs' configurations were tuned on in the specs' scenarios
    (``tuned_on`` of ``scenarios.toml``): ``{controller: {scenario: [seeds]}}``."""
    book = load_scenarios()
    out: dict[str, dict[str, list[int]]] = {}
    for spec in specs:
        cfg = book.controllers.get(spec.controller)
        tuned = cfg.tuned_on.get(spec.scenario, ()) if cfg else ()
        if tuned:
            out.setdefault(spec.controller, {})[spec.scenario] = sorted(tuned)
    return out


def expand(specs: Sequence[RunSpec], n: int, base: int,
           exclude: Iterable[int] = ()) -> list[RunSpec]:
    """Repeat every spec for the ``n`` seeds, without time series (``keep_data=False``), with the
    authority test of every lost run in the worker (``authority_test=True``).

    Runs are ordered seed-major, so an interrupted campaign has whole seeds of every scenario.
    """
    out = []
    for s in seeds(n, base, exclude):
        for spec in specs:
            out.append(replace(spec, seed=s, reduce=AUTHORITY_AND_METRICS,
                               label=f"{spec.scenario}_{spec.controller}_seed{s}"))
    return out



@dataclass(frozen=True)
class RunRow:
    """One line of ``runs.csv``."""

    seed: int
    scenario: str
    controller: str
    metrics: Mapping[str, float]
    status: str
    t_unstable: float | None
    wall_time_s: float | None
    message: str
    #: Authority test of a lost run (:data:`cosim.study.verdicts.RECORD_KEYS`); empty otherwise.
    authority: Mapping[str, str] = field(default_factory=dict)
    #: Loss-of-control verdict, control activity and sensitivity (``info["judgment"]``).
    judgment: Mapping[str, Any] = field(default_factory=dict)

    @property
    def verdict(self) -> str:
        """The run's verdict (:data:`cosim.study.judgment.REASONS`; '' for a failed run). A row
        without a recorded verdict (a ``runs.csv`` written before the criterion) is judged by
        its status alone: ok holds, unstable is a departure."""
        return str(self.judgment.get("verdict")
                   or {"ok": HOLDS, "unstable": DEPARTURE}.get(self.status, ""))

    @property
    def holds(self) -> bool:
        """True if the run holds by the loss-of-control criterion."""
        return self.verdict == HOLDS

    @classmethod
    def of(cls, result: RunResult) -> RunRow:
        """Row of a (reduced or full) result."""
        m = result.info.get("metrics") or reduce_result(result).info["metrics"]
        auth = dict(result.info.get("authority") or {})
        message = result.message
        if auth.get("authority") == UNTESTED:
            message = f"{message}; authority test not made: {auth.get('authority_error', '')}"
        return cls(result.spec.seed, result.spec.scenario, result.spec.controller, _shared(m),
                   result.status, result.t_unstable, result.info.get("wall_time_s"),
                   message, _shared(auth), _shared(_judgment(result)))

    def key(self) -> tuple[Any, ...]:
        """Sort key: scenario, controller (baseline first), seed."""
        s = SCENARIO_ORDER.index(self.scenario) if self.scenario in SCENARIO_ORDER else 99
        c = CONTROLLER_ORDER.index(self.controller) if self.controller in CONTROLLER_ORDER else 9
        return (s, self.scenario, c, self.controller, self.seed)


def _shared(record: Mapping[str, Any]) -> dict[str, Any]:
    """A copy of ``record`` (nested dictionaries too) whose keys and short string values are
    interned: every row of a campaign names the same keys and verdicts, and a result unpickled
    from its run's process brought its own copy of each (a 10,000-run campaign keeps every row
    for its summary; this halves a row, about 6 -> 3.4 kB)."""
    out: dict[str, Any] = {}
    for k, v in record.items():
        if isinstance(v, Mapping):
            v = _shared(v)
        elif isinstance(v, str) and len(v) <= 64:
            v = sys.intern(v)
        out[sys.intern(k) if isinstance(k, str) else k] = v
    return out


def _judgment(result: RunResult) -> dict[str, Any]:
    """``info["judgment"]`` of a reduced result; judged here for a full one; for a result
    without time series, the verdict its status gives (holds / departure) and nothing else."""
    if result.info.get("judgment"):
        return dict(result.info["judgment"])
    if result.status not in ("ok", "unstable"):
        return {}
    if result.data.shape[0]:
        return judgment_record(result, load_scenarios().criterion, with_sensitivity=True)
    return {"verdict": HOLDS if result.status == "ok" else DEPARTURE,
            "t_verdict": result.t_unstable}


def _num(x: float | None, fmt: str = ".9g") -> str:
    return "" if x is None or (isinstance(x, float) and math.isnan(x)) else format(x, fmt)


def _row_cells(r: RunRow) -> list[object]:
    """The cells of one line of ``runs.csv`` (:data:`RUN_COLUMNS`)."""
    return ([r.seed, r.scenario, r.controller]
            + [_num(r.metrics.get(f"{v}_{m}")) for v, m in METRIC_COLUMNS]
            + [r.status, _num(r.t_unstable, ".2f"), r.verdict,
               _num(r.judgment.get("t_verdict"), ".2f"),
               r.judgment.get("verdict_signal", "")]
            + [_num((r.judgment.get("activity") or {}).get(k), ".6g")
               for k, _u in ACTIVITY_KEYS]
            + [r.authority.get(k, "") for k in RECORD_KEYS]
            + [_num((r.judgment.get("exposure") or {}).get(k.partition(":")[2]), ".2f")
               for k in EXPOSURE_COLUMNS]
            + [_num(r.wall_time_s, ".3f"), r.message])


def runs_csv(rows: Iterable[RunRow]) -> str:
    """Text of ``runs.csv`` (sorted by scenario, controller, seed)."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(RUN_COLUMNS)
    for r in sorted(rows, key=RunRow.key):
        w.writerow(_row_cells(r))
    return buf.getvalue()


def wilson_interval(k: int, n: int, confidence: float = CONFIDENCE) -> tuple[float, float]:
    """Wilson score interval of a proportion ``k / n`` (``scipy.stats.binomtest``); NaN for
    ``n == 0``."""
    if n == 0:
        return (math.nan, math.nan)
    from scipy.stats import binomtest  # lazy: only the summary needs it

    ci = binomtest(k, n).proportion_ci(confidence_level=confidence, method="wilson")
    return (float(ci.low), float(ci.high))


def loss_rate(group: Sequence[RunRow]) -> dict[str, Any]:
    """The runs of a group that do not hold: count, rate and its Wilson interval, the count per
    reason, and the same for departures alone (the old judgment)."""
    judged = [r for r in group if r.verdict]
    n = len(judged)
    lost = sum(not r.holds for r in judged)
    departed = sum(r.status == "unstable" for r in judged)  # left the envelope, whenever
    return {"n": n, "lost": lost, "rate": lost / n if n else math.nan,
            "interval": wilson_interval(lost, n), "departed": departed,
            "departure_rate": departed / n if n else math.nan,
            "departure_interval": wilson_interval(departed, n),
            "reasons": [(why, sum(r.verdict == why for r in judged)) for why in REASONS[1:]
                        if any(r.verdict == why for r in judged)]}


def sensitivity_csv(rows: Iterable[RunRow]) -> str:
    """``judgment_sensitivity.csv``: per scenario, controller and varied threshold, how many of
    the judged runs do not hold (the nominal criterion first, ``threshold`` = ``nominal``)."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(("scenario", "controller", "threshold", "factor", "runs", "lost", "rate"))
    for (scen, ctrl), group in _groups(rows).items():
        judged = [r for r in group if r.verdict]
        if not judged:
            continue
        lost = sum(not r.holds for r in judged)
        w.writerow((scen, ctrl, "nominal", 1, len(judged), lost, f"{lost / len(judged):.4f}"))
        keys = sorted({k for r in judged for k in (r.judgment.get("sensitivity") or {})})
        for key in keys:
            name, _, factor = key.rpartition("*")
            n_lost = sum((r.judgment.get("sensitivity") or {}).get(key, r.verdict) != HOLDS
                         for r in judged)
            w.writerow((scen, ctrl, name, factor, len(judged), n_lost,
                        f"{n_lost / len(judged):.4f}"))
    return buf.getvalue()


def rows_of_csv(path: str | Path) -> list[RunRow]:
    """A campaign's ``runs.csv`` read back into rows: metrics, verdicts, control activity,
    authority record and exposure as written (the verdicts at half and double each threshold
    are in ``judgment_sensitivity.csv``, not here)."""
    def num(x: str) -> float:
        return float(x) if x else math.nan

    out = []
    for d in read_runs_csv(path):
        judgment: dict[str, Any] = {}
        if d.get("verdict"):
            judgment = {"verdict": d["verdict"],
                        "t_verdict": float(d["t_verdict"]) if d.get("t_verdict") else None,
                        "verdict_signal": d.get("verdict_signal", ""),
                        "activity": {k: num(d.get(k, "")) for k, _u in ACTIVITY_KEYS}}
            exposure = {k.partition(":")[2]: float(d[k]) for k in EXPOSURE_COLUMNS if d.get(k)}
            if exposure:
                judgment["exposure"] = exposure
        out.append(RunRow(int(d["seed"]), d["scenario"], d["controller"],
                          {f"{v}_{m}": num(d.get(f"{v}_{m}", "")) for v, m in METRIC_COLUMNS},
                          d["status"], float(d["t_unstable"]) if d.get("t_unstable") else None,
                          float(d["wall_time_s"]) if d.get("wall_time_s") else None,
                          d.get("message", ""), {k: d[k] for k in RECORD_KEYS if d.get(k)},
                          judgment))
    return out


def rewrite_summary(out: str | Path) -> Path:
    """``OUT/montecarlo/summary.md`` made again from its ``runs.csv`` and ``campaign.json``
    (e.g. after a change of the summary's wording): ``python -m cosim.study.montecarlo OUT``."""
    where = Path(out) / "montecarlo"
    options = json.loads((where / "campaign.json").read_text())["options"]
    return atomic_write(where / "summary.md",
                        summary_markdown(rows_of_csv(where / "runs.csv"), options))


def read_runs_csv(path: str | Path) -> list[dict[str, str]]:
    """Rows of a ``runs.csv`` as dictionaries of strings."""
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def statistics(values: Sequence[float]) -> dict[str, float]:
    """``mean, std`` (population), ``p5, p50, p95`` of the finite values (NaN if none)."""
    a = np.asarray([v for v in values if v is not None and math.isfinite(v)], dtype=float)
    if a.size == 0:
        return {"n": 0, "mean": math.nan, "std": math.nan, "p5": math.nan, "p50": math.nan,
                "p95": math.nan}
    p5, p50, p95 = np.percentile(a, PERCENTILES)
    return {"n": int(a.size), "mean": float(a.mean()), "std": float(a.std()), "p5": float(p5),
            "p50": float(p50), "p95": float(p95)}


def _groups(rows: Iterable[RunRow]) -> dict[tuple[str, str], list[RunRow]]:
    out: dict[tuple[str, str], list[RunRow]] = {}
    for r in sorted(rows, key=RunRow.key):
        out.setdefault((r.scenario, r.controller), []).append(r)
    return out


def summary_context(rows: Sequence[RunRow],
                    options: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """The context of ``summary.md``: the campaign's header (``None`` without options), then per
    scenario and controller the counts, the verdicts of the lost runs (:func:`loss_verdicts`) and
    :func:`statistics` of every metric over the ok runs, and the overview's means.

    Parameters
    ----------
    rows : sequence of RunRow
        The runs finished.
    options : mapping, optional
        The campaign's options (``campaign.json``): seeds, horizon, step, scheme, engine, runs
        planned, and how it stopped (``interrupted``, ``signal``, ``error``).

    Returns
    -------
    dict
    """
    groups = []
    for (scen, ctrl), group in _groups(rows).items():
        holding = [r for r in group if r.holds]
        unstable = sum(r.status == "unstable" for r in group)
        errors = sum(r.status == "error" for r in group)
        done = len(group) - errors
        stats = [{"variable": v, "metric": m, "unit": UNITS[v],
                  **statistics([r.metrics.get(f"{v}_{m}", math.nan) for r in holding])}
                 for v, m in METRIC_COLUMNS]
        activity = [{"name": k, "unit": u,
                     **statistics([(r.judgment.get("activity") or {}).get(k, math.nan)
                                   for r in group if r.verdict])}
                    for k, u in ACTIVITY_KEYS]
        groups.append({"scenario": scen, "controller": ctrl, "runs": len(group),
                       "holds": len(holding), "unstable": unstable, "errors": errors,
                       "fraction_unstable": unstable / done if done else math.nan,
                       "loss": loss_rate(group),
                       "losses": loss_verdicts(group) if unstable else None, "stats": stats,
                       "activity": activity})
    return {"header": _header_context(rows, options) if options else None, "groups": groups,
            "metrics": [{"variable": v, "metric": m} for v, m in METRIC_COLUMNS],
            "confidence": CONFIDENCE, "exposure": exposure_context(rows)}


def exposure_context(rows: Sequence[RunRow]) -> list[dict[str, Any]]:
    """Per rule of the criterion: the time it must be sustained and the longest time a run that
    holds spent beyond its threshold (with that run), and the shortest a run decided by the
    rule did; empty for rows without the record."""
    crit = load_scenarios().criterion
    sustain = {"oscillation": crit.sustain, "wind-up": crit.windup_time,
               "tracking": crit.tracking_time}
    keys = sorted({k for r in rows for k in (r.judgment.get("exposure") or {})})
    out = []
    for key in keys:
        kind, _, signal = key.partition(":")
        held = [(float(r.judgment["exposure"][key]), r) for r in rows
                if r.holds and key in (r.judgment.get("exposure") or {})]
        decided = [r for r in rows if r.verdict == kind and r.judgment.get("verdict_signal")
                   == signal]
        top = max(held, key=lambda p: p[0], default=None)
        out.append({"rule": key, "sustain": sustain.get(kind, math.nan),
                    "held_max": top[0] if top else math.nan,
                    "held_max_run": f"{top[1].scenario} {top[1].controller} seed {top[1].seed}"
                    if top else "", "decided": len(decided)})
    return out


def _header_context(rows: Sequence[RunRow], options: Mapping[str, Any]) -> dict[str, Any]:
    """The campaign's seeds, horizon, step, scheme and engine, and whether it is complete; if
    not, why it stopped and which seeds ran (:func:`seed_coverage`)."""
    planned = options.get("runs_planned", len(rows))
    complete = (len(rows) >= planned and not options.get("interrupted")
                and not options.get("error"))
    head = {k: options.get(k) for k in ("seed_first", "seed_last", "n_seeds", "t_end", "step",
                                        "scheme", "engine", "error", "seeds_excluded",
                                        "tuning_seeds")}
    coverage = seed_coverage(rows, options.get("groups", 0))
    head.update(complete=complete, planned=planned, finished=len(rows),
                interrupted=bool(options.get("interrupted")),
                stop=outcome.phrase(options.get("signal")), ran=coverage["ran"],
                complete_seeds=coverage["complete"])
    return head


def summary_markdown(rows: Sequence[RunRow], options: Mapping[str, Any] | None = None) -> str:
    """Text of ``summary.md``: per scenario and controller, statistics of every metric (the
    template ``templates/summary.md.j2`` over :func:`summary_context`)."""
    return render("summary.md.j2", summary_context(rows, options))


def loss_verdicts(group: Sequence[RunRow]) -> dict[str, Any]:
    """The verdicts of one group's lost runs (:mod:`cosim.study.authority`): how many are lost,
    how many authority-limited, the count of every other verdict (``not tested`` for a run
    without one), by name, and the range of the elevator's static margin at the loss
    (``None`` without margins)."""
    lost = [r for r in group if r.status == "unstable"]
    counts: dict[str, int] = {}
    for r in lost:
        v = r.authority.get("authority") or "not tested"
        counts[v] = counts.get(v, 0) + 1
    n_auth = counts.pop(AUTHORITY_LIMITED, 0)
    margins = [float(r.authority["elevator_margin_min_deg"]) for r in lost
               if r.authority.get("elevator_margin_min_deg")]
    return {"lost": len(lost), "authority_limited": n_auth, "others": sorted(counts.items()),
            "margin_min": min(margins) if margins else None,
            "margin_max": max(margins) if margins else None}


def authority_sentence(group: Sequence[RunRow]) -> str:
    """"16 lost, of which N authority-limited, M controller-lost ..." for one group's lost runs,
    with the range of the elevator's static margin at the loss (:func:`loss_verdicts`; the
    sentence is the macro ``authority_sentence`` of ``templates/losses.j2``).
    """
    return macro("losses.j2", "authority_sentence")(loss_verdicts(group))


def seed_ranges(values: Iterable[int]) -> str:
    """Compact text of a set of seeds: ``"1..4, 7, 9..10"``."""
    vals = sorted(set(values))
    parts: list[str] = []
    i = 0
    while i < len(vals):
        j = i
        while j + 1 < len(vals) and vals[j + 1] == vals[j] + 1:
            j += 1
        parts.append(str(vals[i]) if i == j else f"{vals[i]}..{vals[j]}")
        i = j + 1
    return ", ".join(parts)


def seed_coverage(rows: Sequence[RunRow], groups: int) -> dict[str, str]:
    """Which seeds have at least one row (``ran``) and which have ``groups`` rows, i.e. every
    scenario and controller (``complete``), as :func:`seed_ranges` text."""
    count: dict[int, int] = {}
    for r in rows:
        count[r.seed] = count.get(r.seed, 0) + 1
    return {"ran": seed_ranges(count),
            "complete": seed_ranges(s for s, c in count.items() if groups and c >= groups)}


def plot_boxes(rows: Sequence[RunRow], out: Path) -> list[Path]:
    """``box_<scenario>.png``: the controllers side by side, one panel per metric (runs that
    hold; drawn by :func:`cosim.study.box_plots.plot_boxes`)."""
    from cosim.study.box_plots import plot_boxes as draw

    groups = _groups(rows)
    by_scen: dict[str, dict[str, list[RunRow]]] = {}
    for scen in sorted({s for s, _ in groups},
                       key=lambda s: (SCENARIO_ORDER.index(s) if s in SCENARIO_ORDER else 99, s)):
        ctrls = [c for c in CONTROLLER_ORDER if (scen, c) in groups]
        ctrls += sorted(c for s, c in groups if s == scen and c not in ctrls)
        by_scen[scen] = {c: groups[(scen, c)] for c in ctrls}
    return draw(by_scen, METRIC_COLUMNS, UNITS, out)


class Campaign:
    """Collects results as they arrive and keeps ``runs.csv`` current.

    Parameters
    ----------
    out : Path
        The campaign directory (``OUT/montecarlo``).
    """

    def __init__(self, out: Path) -> None:
        self.out = Path(out)
        self.rows: list[RunRow] = []
        #: The batch-level error that stopped the campaign ("" if none).
        self.error = ""

    def add(self, result: RunResult) -> RunRow:
        """Record one result and append its line to ``runs.csv`` (the header first), in the
        order the results arrive; :meth:`finish` writes the file again sorted.

        Appending keeps the cost of a result constant: rewriting the whole file after every
        result made a 10,000-run campaign quadratic (the batch process spent most of a core on
        it by the 6,000th run, beside the two workers on a 2-core machine)."""
        row = RunRow.of(result)
        self.rows.append(row)
        first = len(self.rows) == 1
        if first:
            self.out.mkdir(parents=True, exist_ok=True)
        with open(self.out / "runs.csv", "w" if first else "a", newline="") as f:
            w = csv.writer(f, lineterminator="\n")
            if first:
                w.writerow(RUN_COLUMNS)
            w.writerow(_row_cells(row))
        return row

    def finish(self, options: Mapping[str, Any], plots: bool) -> None:
        """Write ``runs.csv``, ``summary.md``, ``campaign.json`` and (optionally) the box plots."""

        atomic_write(self.out / "runs.csv", runs_csv(self.rows))
        atomic_write(self.out / "summary.md", summary_markdown(self.rows, options))
        atomic_write(self.out / "judgment_sensitivity.csv", sensitivity_csv(self.rows))
        doc = {"tools": tool_versions(), "options": jsonable(dict(options)),
               "runs": len(self.rows),
               "status": {s: sum(r.status == s for r in self.rows)
                          for s in ("ok", "unstable", "error")},
               "verdicts": {v: sum(r.verdict == v for r in self.rows) for v in REASONS}}
        atomic_write(self.out / "campaign.json", json.dumps(doc, indent=2) + "\n")
        if plots and self.rows:
            plot_boxes(self.rows, self.out)
            from cosim.study.paired import write_paired  # the pairs of runs.csv

            write_paired(self.out.parent)


def run_campaign(specs: Sequence[RunSpec], n: int, base_seed: int, out: Path,
                 options: Mapping[str, Any], *, workers: int | None = None,
                 scheduler: str | None = None, plots: bool = True,
                 progress: bool = True) -> tuple[int, Campaign]:
    """Run ``specs`` (one per scenario and controller) for ``n`` seeds; write ``out/montecarlo``.

    Parameters
    ----------
    specs : sequence of RunSpec
        The matrix for one seed (its seed is replaced).
    n, base_seed : int
        Seeds ``base_seed .. base_seed + n - 1``.
    out : Path
        Output root (``--out``); files go to ``out / "montecarlo"``.
    options : mapping
        Recorded in ``campaign.json`` and the summary.
    workers, scheduler : optional
        As :func:`cosim.runner.execution.execute`.
    plots : bool
        Write the box plots.
    progress : bool
        tqdm bar over all runs on stderr.

    Returns
    -------
    (int, Campaign)
        Exit status (0 all finished ok/unstable, 1 some failed, ``128 + signum`` stopped by
        a signal: 130 Ctrl-C, 143 SIGTERM, 129 SIGHUP) and the campaign.
    """

    tuned = tuning_seeds(specs)
    # one set of evaluation seeds for every configuration (paired), none a tuning seed
    excluded = sorted({s for by in tuned.values() for ss in by.values() for s in ss})
    mc_specs = expand(specs, n, base_seed, excluded)
    campaign = Campaign(Path(out) / "montecarlo")
    sd = seeds(n, base_seed, excluded)
    skipped = [s for s in excluded if sd[0] <= s <= sd[-1]]
    opts = {**dict(options), "n_seeds": n, "seed_first": sd[0], "seed_last": sd[-1],
            "tuning_seeds": tuned, "seeds_excluded": skipped,
            "evaluation_seeds": seed_ranges(sd),
            "runs_planned": len(mc_specs), "workers": workers, "scheduler": scheduler}

    t0 = time.perf_counter()
    with outcome.Attempt() as runs:
        execution.execute(mc_specs, workers=workers, scheduler=scheduler, progress=progress,
                          on_result=campaign.add, keep=False)  # the rows are what it keeps
    stop, campaign.error = runs.stop, runs.error
    opts["wall_time_total_s"] = time.perf_counter() - t0
    opts["interrupted"] = stop is not None
    if stop is not None:
        opts["signal"] = signal_name(stop)
    opts["error"] = campaign.error
    opts["state"] = ("interrupted" if stop is not None else "failed" if campaign.error
                     else "complete")
    opts["groups"] = len(specs)
    opts["runs_finished"] = len(campaign.rows)
    opts["seeds_run"] = seed_coverage(campaign.rows, len(specs))["ran"]
    if campaign.rows:
        campaign.finish(opts, plots=plots and stop is None and not campaign.error)
    if stop is None:  # one while the files were written still stops the campaign
        stop = STOP.signum
    n_err = sum(r.status == "error" for r in campaign.rows)
    end = outcome.BatchOutcome("", failed=n_err, signum=stop, error=campaign.error)
    return end.status, campaign


if __name__ == "__main__":
    import sys

    print(rewrite_summary(sys.argv[1] if len(sys.argv) > 1 else "results"))
