"""``hsvl1-cosim envelope`` (``python cosim/run.py --envelope``): the robustness-envelope batch.

Runs the time-delay margin search (:mod:`cosim.study.envelope.delay_margin`) for every
(scenario, controller) cell of the selected matrix (seed 1 by default) on a system with a
transport delay (``--ssp``, default ``build/HypersonicL1Delay.ssp``), the runs of each search
level through :func:`cosim.runner.execution.execute` on ``--workers`` local workers or an existing
``--scheduler``. The delay is the start value of the one component of that system with a real
parameter ``delay`` (found in the system, not named here). Writes, through the project's output
model (:class:`cosim.batch.output_dir.BatchOutput`; the batch owns ``OUT/envelope/``):

* ``OUT/envelope/delay_margin.csv``: ``scenario, controller, margin_s, verdict_at_margin,
  margin_departure_s, linear_condition, linear_margin_s, agreement, searched_up_to_s, runs,
  engine`` (``margin_s``: the smallest delay at which the run does not hold by the
  loss-of-control criterion, ``>L`` when no delay up to the limit ``L`` loses the run, ``0.00``
  when the run is lost without delay; ``margin_departure_s`` the same by departure alone;
  the linear comparison of :mod:`cosim.study.envelope.margin_comparison`);
* ``OUT/envelope/linear_margins.csv``: the linear margins of the sampled loop
  (:mod:`cosim.study.envelope.linear`; ``--no-linear`` skips them);
* ``OUT/envelope/severity_map.csv``, ``severity_losses.csv``, ``severity_<setting>.png``: the
  fault-severity maps (:mod:`cosim.study.envelope.severity`; ``--no-maps`` skips them,
  ``--map-seeds N`` sets the seeds per random cell);
* ``OUT/envelope/authority.csv``: with ``--campaign RUNS_CSV``, the authority test of that
  campaign's lost runs, re-run with data (:mod:`cosim.study.envelope.campaign_authority`);
* ``OUT/envelope/*.parquet``: a Parquet copy of every CSV table above
  (:func:`cosim.study.timeseries_formats.parquet_beside_csv`);
* ``OUT/envelope/README.md``: the command line that made it, the findings in words, the tables,
  the wall times.

The last line on stderr gives the number of runs and the total wall time.

Exit status: 0 done, 1 a run failed (nothing written), 2 bad options (one line), 130 Ctrl-C
(143 SIGTERM, 129 SIGHUP: ``128 + signum``, :mod:`cosim.batch.outcome`; a stop signal at any
moment before the commit writes nothing).

The options are :func:`cosim.study.envelope.options.add_options` (a sub-parser of the one command
line, :mod:`cosim.study.command`); :func:`execute` runs the parsed options, :func:`main` parses and
runs a list of arguments.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time
from collections.abc import Hashable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TypedDict, cast

from cosim.batch.outcome import BatchOutcome
from cosim.cli import validation as check
from cosim.cli.parsing import OneLineParser, UsageError, split_list
from cosim.runner import progress
from cosim.study import api
from cosim.study.envelope import severity
from cosim.study.envelope.campaign_authority import (
    authority_csv,
    lost_rows,
    rerun_and_classify,
    summary,
)
from cosim.study.envelope.delay_margin import Bracket, SearchError, run_predicate, search
from cosim.study.envelope.options import DEFAULT_DELAY_SSP, add_options
from cosim.study.plots import matplotlib_dirs
from cosim.study.rendering import macro, render
from cosim.study.verdicts import AUTHORITY_LIMITED
from cosim.system.archives import InputError, read_bounded

matplotlib_dirs()  # before python-control imports matplotlib (cosim.study.plots.matplotlib_dirs)
from cosim.batch.output_dir import BatchOutput, OutputError  # noqa: E402
from cosim.common.files import csv_text  # noqa: E402
from cosim.common.signals import STOP, signum_of  # noqa: E402
from cosim.common.types import ENGINES, ConfigError, RunResult, RunSpec  # noqa: E402
from cosim.runner.execution import ClusterLost  # noqa: E402
from cosim.study.envelope.linear import linear_margins, write_linear_margins  # noqa: E402
from cosim.study.envelope.margin_comparison import compare  # noqa: E402
from cosim.study.scenarios import ScenarioError, load_scenarios  # noqa: E402
from cosim.system.ssp import SSPError  # noqa: E402

__all__ = ["DEFAULT_DELAY_SSP", "ENVELOPE_OWNED", "build_parser", "execute", "main", "plan"]

#: Entries of ``OUT`` an envelope batch owns.
ENVELOPE_OWNED = frozenset({"envelope"})
CSV_COLUMNS = ("scenario", "controller", "margin_s", "verdict_at_margin", "margin_departure_s",
               "linear_condition", "linear_margin_s", "agreement", "searched_up_to_s", "runs",
               "engine")

#: A cell of the delay search: ``(scenario, controller)``.
CellKey = tuple[str, str]


class CampaignSetup(TypedDict):
    """``--campaign RUNS_CSV``: its lost rows, system and horizon (:func:`_campaign_setup`)."""

    rows: list[dict[str, str]]
    ssp: str
    t_end: float
    path: str


class MapSetup(TypedDict):
    """The fault-severity maps: definition, planned runs with their cells, system."""

    definition: severity.MapDefinition
    plan: list[tuple[severity.Cell, RunSpec]]
    ssp: str


@dataclass
class EnvelopePlan:
    """Everything :func:`execute` runs, checked up front (:func:`plan`).

    Attributes
    ----------
    bases : dict
        The base run (delay 0) of every ``(scenario, controller)`` cell.
    target : str
        ``Component.delay`` of the system.
    options : dict
        The options of :func:`cosim.study.api.plan` and the search's (``limit`` [steps],
        ``limit_s``, ``target``, ``arity``, ``workers``), as the README states them.
    campaign, maps : optional
        ``--campaign`` and the fault-severity maps (None: not asked for).
    """

    bases: dict[CellKey, RunSpec]
    target: str
    options: dict[str, Any]
    campaign: CampaignSetup | None = None
    maps: MapSetup | None = None


#: Options that change only what is printed, left out of the README's command line.
_DISPLAY_ONLY = frozenset({"envelope", "progress", "no_progress", "quiet", "dashboard"})


def command_line(args: argparse.Namespace) -> str:
    """``hsvl1-cosim envelope`` with every option of ``args`` that differs from its default (the
    output directory as resolved), for the README: the command that reproduces the batch."""
    import shlex

    words = ["hsvl1-cosim", "envelope"]
    for action in build_parser()._actions:
        if action.dest in _DISPLAY_ONLY or not action.option_strings or action.dest == "help":
            continue
        value = getattr(args, action.dest, action.default)
        if value == action.default:
            continue
        flag = max(action.option_strings, key=len)
        words += [flag] if action.nargs == 0 else [flag, f"{value:g}" if isinstance(
            value, float) else str(value)]
    return shlex.join(words)


def build_parser(prog: str = "cosim/run.py --envelope") -> argparse.ArgumentParser:
    """Options of the envelope batch on their own (:func:`main`; the command line's sub-parser
    has the same, :mod:`cosim.study.envelope.options`)."""
    p = OneLineParser(prog=prog, description="Time-delay margins by simulation.")
    add_options(p)
    return p


def delay_target(ssp: str) -> str:
    """``Component.delay`` of the one component of ``ssp`` with a real parameter ``delay``.

    Raises
    ------
    ConfigError
        None or several such components.
    """
    return delay_unit(ssp)[0]


def delay_unit(ssp: str) -> tuple[str, tuple[float | None, float | None]]:
    """:func:`delay_target` and the declared ``(min, max)`` of that ``delay`` (its model
    description; ``None`` where unbounded).

    Raises
    ------
    ConfigError
        None or several components with a real parameter ``delay``.
    """
    from cosim.engine import direct

    _, infos = direct.describe(ssp)
    found = [n for n, i in infos.items() if i.parameters.get("delay") == "real"]
    if len(found) != 1:
        what = "no component" if not found else f"{len(found)} components ({', '.join(found)})"
        raise ConfigError(f"{ssp}: {what} with a real parameter 'delay'; the envelope needs one")
    return f"{found[0]}.delay", infos[found[0]].bounds.get("delay", (None, None))


def linear_context(lin: Sequence[Mapping[str, Any]],
                   gain_factor: tuple[str, float, str] | None = None) -> dict[str, Any]:
    """What :func:`linear_notes` says: the delay onset on both commands by condition and
    controller, and with ``gain_factor`` the lower gain margin of that loop against it."""
    by = {(str(r["condition"]), str(r["controller"])): r for r in lin}
    conds = list(dict.fromkeys(c for c, _ in by))
    ctrls = list(dict.fromkeys(k for _, k in by))
    onsets = [(cond, [(ctrl, float(by[cond, ctrl]["delay_both_s"])) for ctrl in ctrls
                      if (cond, ctrl) in by]) for cond in conds]
    gain = None
    if gain_factor is not None:
        loop, factor, what = gain_factor
        db = 20.0 * math.log10(factor)
        rows = {(str(r["condition"]), str(r["controller"])): r for r in lin
                if str(r["loop"]) == loop}
        lows = [(cond, [(ctrl, float(str(rows[cond, ctrl]["gain_margin_lower_dB"])))
                        for ctrl in ctrls if (cond, ctrl) in rows]) for cond in conds]
        gain = {"loop": loop, "factor": factor, "db": db, "what": what,  # -inf: no lower limit
                "conditions": [(c, [(k, low, not low > db) for k, low in v]) for c, v in lows]}
    return {"onsets": onsets, "gain": gain}


def linear_notes(lin: Sequence[Mapping[str, Any]],
                 gain_factor: tuple[str, float, str] | None = None) -> list[str]:
    """README notes comparing the linear loop's delay onset of both controllers per condition
    (``linear_margins.csv``, :mod:`cosim.study.envelope.linear`).

    ``gain_factor = (loop, factor, what)``: also say, per condition and controller, whether a
    gain reduction of that broken loop to ``factor`` (e.g. the elevator effectiveness of scenario
    V) lies inside its lower gain margin (``gain_margin_lower_dB < 20 log10 factor``).
    """
    return _lines("linear", linear_context(lin, gain_factor))


def _lines(part: str, context: Mapping[str, Any]) -> list[str]:
    """The lines of the macro ``part`` of ``templates/envelope_parts.j2`` for ``context``."""
    return macro("envelope_parts.j2", part)(context).rstrip("\n").split("\n")


def margin_text(b: Bracket, step: float) -> str:
    """``margin_s`` of the table (module docstring)."""
    return f">{b.limit * step:.2f}" if b.margin is None else f"{b.margin * step:.2f}"


def table_csv(rows: Sequence[dict[str, object]]) -> str:
    """``delay_margin.csv`` text."""
    return csv_text(rows, CSV_COLUMNS)


def findings_context(rows: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    """The two controllers compared cell by cell (:func:`findings`): the scenarios where the
    augmentation's margin is lower, higher or equal, and each cell's comparison."""
    def value(r: Mapping[str, Any]) -> float:
        m = str(r["margin_s"])
        return math.inf if m.startswith(">") else float(m)

    by = {(r["scenario"], r["controller"]): r for r in rows}
    scenarios = list(dict.fromkeys(r["scenario"] for r in rows))
    out: dict[str, Any] = {"lower": [], "higher": [], "equal": [], "cells": []}
    for s in scenarios:
        b, a = by.get((s, "baseline")), by.get((s, "augmented"))
        if b is None or a is None:
            continue
        margins = (("baseline", value(b), b["margin_s"]), ("augmented", value(a), a["margin_s"]))
        if any(v == 0.0 for _, v, _ in margins):
            out["cells"].append({"kind": "lost", "scenario": s,
                                 "lost": [n for n, v, _ in margins if v == 0.0],
                                 "held": [(n, m) for n, v, m in margins if v > 0]})
            continue
        relation = (value(a) > value(b)) - (value(a) < value(b))
        out[("equal", "higher", "lower")[relation]].append(s)
        out["cells"].append({"kind": "compare", "scenario": s, "relation": relation,
                             "augmented": a["margin_s"], "baseline": b["margin_s"]})
    for c in dict.fromkeys(r["controller"] for r in rows):
        if c in ("baseline", "augmented"):
            continue  # configurations beyond the paper's two, against the paper's augmentation
        for s in scenarios:
            x, a = by.get((s, c)), by.get((s, "augmented"))
            if x is not None:
                out["cells"].append({"kind": "other", "scenario": s, "controller": c,
                                     "margin": x["margin_s"], "lost": value(x) == 0.0,
                                     "augmented": None if a is None else a["margin_s"]})
    return out


def findings(rows: Sequence[Mapping[str, Any]], limit_s: float) -> list[str]:
    """Sentences comparing the two controllers cell by cell (computed from the table).

    Only scenarios where both controllers hold without delay enter the reduced/increased count;
    a controller lost without delay is stated on its own.
    """
    return _lines("findings", findings_context(rows))


def readme(rows: Sequence[dict[str, object]], options: Mapping[str, Any], wall_s: float,
           notes: Sequence[str], sections: Sequence[tuple[str, Sequence[str]]] = (),
           total_wall_s: float | None = None) -> str:
    """``envelope/README.md`` text (``templates/envelope.md.j2``): the delay margins (with
    ``notes`` on their search), then each ``(title, [paragraph, *bullets])`` of ``sections``,
    then the total wall time."""
    return render("envelope.md.j2", {
        "o": options, "rows": rows, "wall_s": wall_s, "notes": notes,
        "findings": "\n".join(findings(rows, float(options["limit_s"]))),
        "sections": [{"title": t, "lines": lines} for t, lines in sections],
        "total_wall_s": total_wall_s, "cores": os.cpu_count()})


def plan(args: argparse.Namespace) -> EnvelopePlan:
    """Base specs by cell, the delay target and the options; everything checked up front.

    Raises
    ------
    UsageError, ConfigError, SSPError, ScenarioError, OutputError
    """
    scen = split_list(args.scenarios, "scenarios") if args.scenarios else None
    ctrls = (split_list(args.controllers, "controllers") if args.controllers is not None
             else list(load_scenarios().controllers))
    engine = check.as_choice(args.engine, ENGINES, "--engine")  # before the system, as api.plan
    check.check_count(args.workers, "--workers", check.MAX_WORKERS)
    check.check_count(args.arity, "--arity", check.MAX_ARITY)
    check.check_count(args.map_seeds, "--map-seeds", check.MAX_MAP_SEEDS)
    if not (math.isfinite(args.delay_limit) and args.delay_limit >= 0):
        raise UsageError(f"--delay-limit must be a finite delay >= 0 s, got {args.delay_limit}")
    check.check_output_dir(Path(args.out))
    if args.scheduler is not None:
        check.check_scheduler(args.scheduler)
    ssp = args.ssp or str(api.in_checkout(DEFAULT_DELAY_SSP))
    if not Path(ssp).exists():
        raise SSPError(f"{ssp}: no such SSP file" + ("" if args.ssp else " (build it with "
                                                     "`make fmus`)"))
    target, bounds = delay_unit(ssp)
    # every delay up to the limit is a start value of that parameter: within its declared range
    check.check_value("real", bounds, args.delay_limit, f"--delay-limit {args.delay_limit:g} s: "
                      f"{target}")
    specs, options = api.plan(scen, ctrls, t_end=args.t_end, seed=args.seed,
                              overrides={target: 0.0}, ssp=ssp, engine=engine)
    step = float(options["step"])
    limit = int(round(args.delay_limit / step))
    if abs(limit * step - args.delay_limit) > 1e-9:
        raise UsageError(f"--delay-limit {args.delay_limit} s is not a multiple of the step "
                         f"{step} s")
    out = EnvelopePlan({(s.scenario, s.controller): s for s in specs}, target, options)
    if args.campaign:
        out.campaign = _campaign_setup(args.campaign)
    if not args.no_maps:
        map_ssp = api.default_ssp() if args.ssp is None else Path(ssp)
        defn = severity.with_seeds(severity.load_definition(), args.map_seeds)
        cells = severity.plan_map(defn, ctrls, t_end=args.map_t_end or args.t_end,
                                  seed=args.seed, ssp=map_ssp, engine=engine)
        out.maps = {"definition": defn, "plan": cells, "ssp": str(map_ssp)}
    options.update(limit=limit, limit_s=limit * step, target=target, arity=args.arity,
                   workers=args.workers or os.cpu_count() or 1)
    return out


def _campaign_setup(runs_csv: str) -> CampaignSetup:
    """Lost rows, system and horizon of a campaign (``campaign.json`` beside ``runs.csv``)."""
    import json

    rows = lost_rows(runs_csv)
    meta = Path(runs_csv).with_name("campaign.json")
    opts: dict[str, Any] = {}
    if meta.exists():
        try:  # bounded like every input (cosim/README.md, "Input limits")
            opts = json.loads(read_bounded(meta, label=str(meta))).get("options", {})
        except InputError as exc:
            raise ConfigError(str(exc)) from None
        except (ValueError, AttributeError):  # not JSON, or not an object
            raise ConfigError(f"{meta}: not a campaign.json (no JSON object with 'options'; "
                              f"the metadata of --campaign {runs_csv})") from None
        if not isinstance(opts, dict):
            raise ConfigError(f"{meta}: not a campaign.json ('options' is not an object)")
    ssp = api.in_checkout(Path(str(opts.get("ssp", api.DEFAULT_SSP))))
    if not ssp.exists():
        raise SSPError(f"{ssp}: no such SSP file (the system of --campaign {runs_csv})")
    return {"rows": rows, "ssp": str(ssp), "t_end": float(opts.get("t_end", 300.0)),
            "path": runs_csv}


def main(argv: Sequence[str] | None = None, prog: str = "cosim/run.py --envelope") -> int:
    """Parse ``argv`` (the envelope's options, :func:`build_parser`), then :func:`execute`;
    returns the exit status (module docstring)."""
    try:
        args = build_parser(prog).parse_args(argv)
    except UsageError as exc:
        print(f"{prog}: error: {exc}", file=sys.stderr)
        return 2
    return execute(args, prog)


def execute(args: argparse.Namespace, prog: str) -> int:
    """Plan (exit 2 on a bad option, nothing simulated) and run the envelope batch; write it
    through :class:`~cosim.batch.output_dir.BatchOutput`; returns the exit status."""
    t_start = time.perf_counter()
    try:
        env = plan(args)
    except (UsageError, ConfigError, SSPError, ScenarioError, OutputError) as exc:
        print(f"{prog}: error: {exc}", file=sys.stderr)
        return 2
    try:
        n_runs, map_errors = _write(env, args)
    except (ConfigError, SearchError, ClusterLost) as exc:
        # a campaign re-run that does not reproduce, a failed search, the --scheduler gone
        return _ended(BatchOutcome(prog, error=str(exc)))
    except OutputError as exc:
        print(f"{prog}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt as exc:  # a stop signal (cosim.batch.outcome)
        return _ended(BatchOutcome(prog, signum=signum_of(exc)))
    done = BatchOutcome(prog, str(Path(args.out) / "envelope"), n_runs, n_runs)
    print(done.line(f"{prog}: {n_runs} runs, {time.perf_counter() - t_start:.0f} s in all"),
          file=sys.stderr)
    if map_errors:
        print(f"{prog}: error: {map_errors} severity-map run(s) failed (listed in "
              f"{Path(args.out) / 'envelope' / 'README.md'})", file=sys.stderr)
        return 1
    return 0


def _write(env: EnvelopePlan, args: argparse.Namespace) -> tuple[int, int]:
    """Search, compute and write ``OUT/envelope/`` (module docstring); the number of runs of
    the search and of failed map runs."""
    options = env.options
    with BatchOutput(args.out, ENVELOPE_OWNED) as bo:
        t_all = time.perf_counter()
        rows, notes, wall, n_runs = _search(env.bases, env.target, options, args)
        sections: list[tuple[str, list[str]]] = []
        options["total_runs"] = n_runs
        options["command"] = command_line(args)
        where = bo.staging / "envelope"
        where.mkdir(parents=True, exist_ok=True)
        lin = [] if args.no_linear else _timed("linear margins of the sampled loop",
                                               linear_margins, controllers=options["controllers"])
        rows = compare(rows, lin, float(options["step"]))  # beside the simulated margins
        (where / "delay_margin.csv").write_text(table_csv(rows))
        if not args.no_linear:
            write_linear_margins(bo.staging, lin)
            defn = severity.load_definition()
            row_value, _ = severity.mark_cell(defn)
            sections.append(("Linear margins", linear_notes(
                lin, ("delta_e", row_value, f"elevator effectiveness of scenario {defn.mark}"))))
        if env.campaign is not None:
            camp = env.campaign
            t1 = time.perf_counter()
            auth = rerun_and_classify(camp["rows"], t_end=camp["t_end"], ssp=camp["ssp"],
                                      engine=args.engine, workers=args.workers,
                                      scheduler=args.scheduler)
            (where / "authority.csv").write_text(authority_csv(auth))
            sections.append(("Authority test of a campaign's lost runs",
                             _authority_notes(auth, camp, time.perf_counter() - t1,
                                              args.engine)))
        map_errors = 0
        if env.maps is not None:
            map_notes, map_errors = _maps(env.maps, where, args)
            sections.append(("Fault-severity maps", map_notes))
        (where / "README.md").write_text(readme(rows, options, wall, notes, sections,
                                                time.perf_counter() - t_all))
        from cosim.study.timeseries_formats import parquet_beside_csv

        parquet_beside_csv(where)  # the envelope's tables, typed, beside the CSVs
        STOP.raise_if_set()  # a stop signal while writing: nothing is committed
        bo.carry_over()
        bo.commit()
    return n_runs, map_errors


def _timed(what: str, fn: Any, *args: Any, **kw: Any) -> Any:
    """``fn(*args, **kw)``, said before and timed after on stderr (a phase without runs, up to
    half a minute, would otherwise be silent)."""
    progress.say(f"{what} ...")
    t0 = time.perf_counter()
    out = fn(*args, **kw)
    progress.say(f"{what}: {time.perf_counter() - t0:.1f} s")
    return out


def _ended(end: BatchOutcome) -> int:
    """Say that nothing was written and why; the exit status (1 error, ``128 + signum``)."""
    print(end.nothing_written(), file=sys.stderr)
    return end.status


def _maps(maps: MapSetup, where: Path, args: argparse.Namespace) -> tuple[list[str], int]:
    """Run the severity maps; write their tables and figures into ``where``; README notes and
    the number of failed runs (written too: nothing computed is lost)."""
    from cosim.runner.execution import execute

    defn = maps["definition"]
    plan_ = maps["plan"]
    t0 = time.perf_counter()
    results = execute([s for _, s in plan_], workers=args.workers, scheduler=args.scheduler,
                      progress=not args.no_progress)
    wall = time.perf_counter() - t0
    rows, losses = severity.aggregate(defn, [c for c, _ in plan_], results)
    (where / "severity_map.csv").write_text(severity.map_csv(defn, rows))
    (where / "severity_losses.csv").write_text(severity.losses_csv(defn, losses))
    figures = _timed("severity-map figures", severity.plot_maps, defn, rows, where)
    failed = [r for r in results if r.status == "error"]
    notes = _lines("maps", {
        "figures": [p.name for p in figures], "runs": len(results),
        "t_end": plan_[0][1].t_end if plan_ else 0.0, "engine": args.engine, "ssp": maps["ssp"],
        "wall_s": wall, "workers": args.workers or os.cpu_count(), "seeds": defn.seeds,
        "findings": [x[2:] for x in severity.findings(defn, rows, losses)],
        "failed": [(r.spec.name, r.message) for r in failed]})
    return notes, len(failed)


def _authority_notes(auth: Sequence[dict[str, object]], camp: CampaignSetup, wall: float,
                     engine: str) -> list[str]:
    """README lines of the authority test of a campaign's lost runs."""
    return _lines("authority", {**_agreement_context(auth, camp), "path": camp["path"],
                                "engine": engine, "wall_s": wall,
                                "summary": [x[2:] for x in summary(auth)]})


def _agreement_context(auth: Sequence[Mapping[str, object]], camp: Mapping[str, Any]
                       ) -> dict[str, Any]:
    """The lost runs, the authority-limited ones among them, and the runs whose verdict in the
    campaign's own ``runs.csv`` differs from the re-run's (``None``: the campaign made none)."""
    own = {(r["seed"], r["scenario"], r["controller"]): r.get("authority", "")
           for r in camp["rows"]}
    differ = [k for a in auth
              if own.get(k := (a["seed"], a["scenario"], a["controller"]), a["verdict"])
              != a["verdict"]]
    return {"lost": len(auth), "differ": differ if any(own.values()) else None,
            "authority_limited": sum(a["verdict"] == AUTHORITY_LIMITED for a in auth)}


def _campaign_agreement(auth: Sequence[Mapping[str, object]], camp: Mapping[str, Any]
                        ) -> list[str]:
    """Whether the campaign's own verdicts (made in its workers, ``runs.csv``) agree with the
    re-runs', and what the counts say against ``design.md`` section 5."""
    return _lines("agreement", _agreement_context(auth, camp))


def _search(bases: dict[CellKey, RunSpec], target: str, options: Mapping[str, Any],
            args: argparse.Namespace) -> tuple[list[dict[str, object]], list[str], float, int]:
    """Delay margin of every cell (:func:`~cosim.study.envelope.delay_margin.search`): the
    table's rows, notes on cells not monotone in the delay, wall time, number of runs."""
    from tqdm import tqdm

    limit, arity = int(options["limit"]), int(options["arity"])
    levels = max(1, math.ceil(math.log(limit + 2, arity + 1)))
    record: list[RunResult] = []
    cache: dict[tuple[Hashable, int], RunResult] = {}
    t0 = time.perf_counter()
    with tqdm(total=2 * len(bases) * levels * arity, desc="delay margin", unit="run",
              file=sys.stderr, disable=progress.disable(not args.no_progress),
              dynamic_ncols=True) as bar:
        cells = cast("Mapping[Hashable, RunSpec]", bases)  # Mapping's key type is invariant
        common = {"workers": args.workers, "scheduler": args.scheduler, "progress": False,
                  "on_result": lambda r: bar.update(1), "record": record, "cache": cache}
        # the onset by the loss-of-control criterion, then departure alone (the judgment before
        # it); the delays both searches try are run once
        brackets = search(list(bases), limit, run_predicate(cells, target, **common),
                          arity=arity)
        departure = search(list(bases), limit,
                           run_predicate(cells, target, lost_if=lambda r: r.status == "unstable",
                                         **common), arity=arity)
    wall = time.perf_counter() - t0
    step = float(options["step"])
    rows: list[dict[str, object]] = []
    notes: list[str] = []
    for (s, c) in bases:  # the order of the cells, as search keeps it
        b = brackets[(s, c)]
        at = cache.get(((s, c), b.hi))
        verdict = (at.info.get("judgment") or {}) if at is not None else {}
        why = verdict.get("verdict", "")
        if why and verdict.get("verdict_signal"):
            why += f" of {verdict['verdict_signal']}"
        rows.append({"scenario": s, "controller": c, "margin_s": margin_text(b, step),
                     "verdict_at_margin": why,
                     "margin_departure_s": margin_text(departure[(s, c)], step),
                     "searched_up_to_s": f"{limit * step:.2f}",
                     "runs": sum(1 for (cell, _n) in cache if cell == (s, c)),
                     "engine": options["engine"]})
        if not b.monotone:
            notes.append(f"{s} {c}: not monotone in the delay (runs stayed above a lost delay: "
                         f"{sorted(n for n, x in b.seen.items() if not x and n > b.hi)} steps); "
                         "the smallest lost delay is reported.")
    return rows, notes, wall, len(record)
