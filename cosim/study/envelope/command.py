"""``hsvl1-cosim envelope`` (``python cosim/run.py --envelope``): the robustness-envelope batch.

Runs the time-delay margin search (:mod:`cosim.study.envelope.delay_margin`) for every
(scenario, controller) cell of the selected matrix (seed 1 by default) on a system with a
transport delay (``--ssp``, default ``build/HypersonicL1Delay.ssp``), the runs of each search
level through :func:`cosim.runner.execution.execute` on ``--workers`` local workers or an existing
``--scheduler``. The delay is the start value of the one component of that system with a real
parameter ``delay`` (found in the system, not named here). Writes, through the project's output
model (:class:`cosim.batch.output_dir.BatchOutput`; the batch owns ``OUT/envelope/``):

* ``OUT/envelope/delay_margin.csv``: ``scenario, controller, margin_s, searched_up_to_s, runs,
  engine`` (``margin_s`` is ``>L`` when no delay up to the limit ``L`` loses the run, ``0.00``
  when the run is lost without delay);
* ``OUT/envelope/linear_margins.csv``: the linear margins of the sampled loop
  (:mod:`cosim.study.envelope.linear`; ``--no-linear`` skips them);
* ``OUT/envelope/severity_map.csv``, ``severity_losses.csv``, ``severity_<setting>.png``: the
  fault-severity maps (:mod:`cosim.study.envelope.severity`; ``--no-maps`` skips them,
  ``--map-seeds N`` sets the seeds per random cell);
* ``OUT/envelope/authority.csv``: with ``--campaign RUNS_CSV``, the authority test of that
  campaign's lost runs, re-run with data (:mod:`cosim.study.envelope.campaign_authority`);
* ``OUT/envelope/README.md``: the findings in words, the tables, the wall times.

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
from cosim.study.verdicts import AUTHORITY_LIMITED
from cosim.system.archives import InputError, read_bounded

matplotlib_dirs()  # before python-control imports matplotlib (cosim.study.plots.matplotlib_dirs)
from cosim.batch.output_dir import BatchOutput, OutputError  # noqa: E402
from cosim.common.files import csv_text  # noqa: E402
from cosim.common.signals import STOP, signum_of  # noqa: E402
from cosim.common.types import ENGINES, ConfigError, RunResult, RunSpec  # noqa: E402
from cosim.runner.execution import ClusterLost  # noqa: E402
from cosim.study.envelope.linear import linear_margins, write_linear_margins  # noqa: E402
from cosim.study.scenarios import ScenarioError, load_scenarios  # noqa: E402
from cosim.system.ssp import SSPError  # noqa: E402

__all__ = ["DEFAULT_DELAY_SSP", "ENVELOPE_OWNED", "build_parser", "execute", "main", "plan"]

#: Entries of ``OUT`` an envelope batch owns.
ENVELOPE_OWNED = frozenset({"envelope"})
CSV_COLUMNS = ("scenario", "controller", "margin_s", "searched_up_to_s", "runs", "engine")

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


def linear_notes(lin: Sequence[Mapping[str, Any]],
                 gain_factor: tuple[str, float, str] | None = None) -> list[str]:
    """README notes comparing the linear loop's delay onset of both controllers per condition
    (``linear_margins.csv``, :mod:`cosim.study.envelope.linear`).

    ``gain_factor = (loop, factor, what)``: also say, per condition and controller, whether a
    gain reduction of that broken loop to ``factor`` (e.g. the elevator effectiveness of scenario
    V) lies inside its lower gain margin (``gain_margin_lower_dB < 20 log10 factor``).
    """
    by = {(str(r["condition"]), str(r["controller"])): r for r in lin}
    conds = list(dict.fromkeys(c for c, _ in by))
    ctrls = list(dict.fromkeys(k for _, k in by))
    parts = [f"{cond}: " + ", ".join(f"{ctrl} {float(by[cond, ctrl]['delay_both_s']):.2f} s"
                                     for ctrl in ctrls if (cond, ctrl) in by)
             for cond in conds]
    out = ["Linear margins (`linear_margins.csv`: the complete sampled loop linearized about "
           "trim, one loop broken at a time at the plant input, python-control). Smallest delay "
           "on both commands that makes the linear loop unstable: " + "; ".join(parts) + ". A "
           "linear onset first shows in simulation as a growing oscillation, which can stay "
           "inside the envelope for a step or more of delay beyond it."]
    if gain_factor is not None:
        loop, factor, what = gain_factor
        db = 20.0 * math.log10(factor)
        rows = {(str(r["condition"]), str(r["controller"])): r for r in lin
                if str(r["loop"]) == loop}
        for cond in conds:
            verdicts = []
            for ctrl in ctrls:
                r = rows.get((cond, ctrl))
                if r is None:
                    continue
                low = float(str(r["gain_margin_lower_dB"]))
                ok = not (low > db)  # -inf: no lower limit
                verdicts.append(f"{ctrl} lower gain margin {low:.1f} dB: "
                                + ("inside" if ok else "OUTSIDE"))
            out.append(f"{cond}: a gain factor {factor:g} ({db:.1f} dB) on the {loop} loop "
                       f"({what}) is " + "; ".join(verdicts) + ".")
        out.append("The linearization is about the full-effectiveness trim: it says whether "
                   "the loop tolerates the lost gain, not whether the actuator's remaining "
                   "range can hold the trim (the authority test and the maps answer that).")
    return out


def margin_text(b: Bracket, step: float) -> str:
    """``margin_s`` of the table (module docstring)."""
    return f">{b.limit * step:.2f}" if b.margin is None else f"{b.margin * step:.2f}"


def table_csv(rows: Sequence[dict[str, object]]) -> str:
    """``delay_margin.csv`` text."""
    return csv_text(rows, CSV_COLUMNS)


def findings(rows: Sequence[Mapping[str, Any]], limit_s: float) -> list[str]:
    """Sentences comparing the two controllers cell by cell (computed from the table).

    Only scenarios where both controllers hold without delay enter the reduced/increased count;
    a controller lost without delay is stated on its own.
    """
    def value(r: Mapping[str, Any]) -> float:
        m = str(r["margin_s"])
        return math.inf if m.startswith(">") else float(m)

    by = {(r["scenario"], r["controller"]): r for r in rows}
    out: list[str] = []
    lower: list[str] = []
    higher: list[str] = []
    equal: list[str] = []
    for s in dict.fromkeys(r["scenario"] for r in rows):
        b, a = by.get((s, "baseline")), by.get((s, "augmented"))
        if b is None or a is None:
            continue
        vb, va = value(b), value(a)
        if vb == 0.0 or va == 0.0:
            lost = " and ".join(n for n, v in (("baseline", vb), ("augmented", va)) if v == 0.0)
            other = [(n, r) for n, v, r in (("baseline", vb, b), ("augmented", va, a)) if v > 0]
            tail = "".join(f"; the {n} margin is {r['margin_s']} s" for n, r in other)
            out.append(f"- Scenario {s}: the {lost} run is lost already without delay{tail}.")
            continue
        (lower if va < vb else higher if va > vb else equal).append(s)
        word = "smaller than" if va < vb else "larger than" if va > vb else "equal to"
        out.append(f"- Scenario {s}: augmented margin {a['margin_s']} s, {word} the "
                   f"baseline's {b['margin_s']} s.")
    others = [c for c in dict.fromkeys(r["controller"] for r in rows)
              if c not in ("baseline", "augmented")]
    for c in others:  # configurations beyond the paper's two, against the paper's augmentation
        for s in dict.fromkeys(r["scenario"] for r in rows):
            x, a = by.get((s, c)), by.get((s, "augmented"))
            if x is None:
                continue
            vs = f" (augmented {a['margin_s']} s)" if a is not None else ""
            lost = " (lost already without delay)" if value(x) == 0.0 else ""
            out.append(f"- Scenario {s}: {c} margin {x['margin_s']} s{lost}{vs}.")
    n = len(lower) + len(higher) + len(equal)
    verdict = ("the same direction as here" if lower and not higher and not equal else
               "not what happens here" if higher and not lower else "here the picture is mixed")
    head = (f"Of the {n} scenario(s) where both controllers hold without delay, the L1 "
            f"augmentation reduces the time-delay margin in {len(lower)}"
            + (f" ({', '.join(lower)})" if lower else "")
            + f", increases it in {len(higher)}, leaves it equal in {len(equal)}. The paper's "
            f"ref. [37] reports a reduced delay margin for its L1 augmentation: {verdict}.")
    return [head, "", *out]


def readme(rows: Sequence[dict[str, object]], options: Mapping[str, Any], wall_s: float,
           notes: Sequence[str], sections: Sequence[tuple[str, Sequence[str]]] = (),
           total_wall_s: float | None = None) -> str:
    """``envelope/README.md`` text: the delay margins (with ``notes`` on their search), then each
    ``(title, [paragraph, *bullets])`` of ``sections``, then the total wall time."""
    md = ["# Robustness envelope", "",
          "Produced by one command, `python cosim/run.py --envelope` (`cosim/study/envelope/`). "
          "Sections: time-delay margin by simulation, then "
          + (", ".join(t.lower() for t, _ in sections) or "nothing else") + ".", "",
          "## Time-delay margin by simulation", "",
          "Smallest transport delay of the baseline's commands (`Phi_c`, `delta_e_c`, between the "
          "baseline and the vehicle) at which the run leaves the envelope within "
          f"{options['t_end']:g} s, seed {options['seed']}, resolution {options['step']:g} s, "
          f"searched up to {options['limit_s']:.2f} s by bisection on the number of steps "
          "(`cosim/study/envelope/delay_margin.py`). For every cell with a margin, the run at the "
          "margin minus one step stays and the run at the margin leaves (both were run). "
          "`0.00`: lost without delay; `>L`: no delay up to L loses the run.", "",
          "### Findings", "", *findings(rows, float(options["limit_s"])), "",
          "### Table", "", "| scenario | controller | margin [s] | searched up to [s] | runs | "
          "engine |", "|---|---|---|---|---|---|"]
    md += [f"| {r['scenario']} | {r['controller']} | {r['margin_s']} | "
           f"{r['searched_up_to_s']} | {r['runs']} | {r['engine']} |" for r in rows]
    md += ["", f"Produced by `python cosim/run.py --envelope` with the {options['engine']} engine "
           f"(bit-identical to the FMI engine), system `{options['ssp']}`, "
           f"{options['total_runs']} runs on {options['workers']} worker(s) in {wall_s:.0f} s "
           f"wall time ({os.cpu_count()} cores)."]
    md += [f"- {n}" for n in notes]
    for title, (para, *bullets) in sections:
        md += ["", f"## {title}", "", para]
        if bullets:
            md += ["", *[f"- {b}" for b in bullets]]
    if total_wall_s is not None:
        md += ["", f"Whole regeneration: {total_wall_s:.0f} s wall time on {os.cpu_count()} "
               f"core(s), {options['workers']} worker(s)."]
    return "\n".join(md) + "\n"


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
    ssp = args.ssp or str(DEFAULT_DELAY_SSP if DEFAULT_DELAY_SSP.exists()
                          else api.REPO_ROOT / DEFAULT_DELAY_SSP)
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
    ssp = Path(str(opts.get("ssp", api.DEFAULT_SSP)))
    if not ssp.is_absolute() and not ssp.exists():
        ssp = api.REPO_ROOT / ssp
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
    print(done.line(f"{prog}: {n_runs} runs"), file=sys.stderr)
    if map_errors:
        print(f"{prog}: error: {map_errors} severity-map run(s) failed (listed in "
              f"{Path(args.out) / 'envelope' / 'README.md'})", file=sys.stderr)
        return 1
    return 0


def _write(env: EnvelopePlan, args: argparse.Namespace) -> tuple[int, int]:
    """Search, compute and write ``OUT/envelope/`` (module docstring); the number of runs of
    the search and of failed map runs."""
    options = env.options
    with BatchOutput(args.out, ENVELOPE_OWNED, protect=[api.REPO_ROOT]) as bo:
        t_all = time.perf_counter()
        rows, notes, wall, n_runs = _search(env.bases, env.target, options, args)
        sections: list[tuple[str, list[str]]] = []
        options["total_runs"] = n_runs
        where = bo.staging / "envelope"
        where.mkdir(parents=True, exist_ok=True)
        (where / "delay_margin.csv").write_text(table_csv(rows))
        if not args.no_linear:  # beside the simulated margins
            lin = linear_margins(controllers=options["controllers"])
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
        STOP.raise_if_set()  # a stop signal while writing: nothing is committed
        bo.carry_over()
        bo.commit()
    return n_runs, map_errors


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
    figures = severity.plot_maps(defn, rows, where)
    failed = [r for r in results if r.status == "error"]
    t_end = plan_[0][1].t_end if plan_ else 0.0
    notes = [f"Fault-severity maps (`severity_map.csv`, one line per lost run in "
             f"`severity_losses.csv`, figures {', '.join(f'`{p.name}`' for p in figures)}; "
             f"`cosim/study/envelope/severity.py`, grid in `[severity_map]` of "
             f"`cosim/study/scenarios.toml`): "
             f"{len(results)} runs of {t_end:g} s ({args.engine} engine, system "
             f"`{maps['ssp']}`) in {wall:.0f} s on {args.workers or os.cpu_count()} worker(s); "
             f"{defn.seeds} seeds per cell of a random setting. Fraction in the envelope of the "
             "runs that finished; medians of E_Linf over the runs that stayed; every lost run got "
             "the authority test along its own trajectory.",
             *[x[2:] for x in severity.findings(defn, rows, losses)]]
    notes += [f"FAILED map run {r.spec.name}: {r.message}" for r in failed]
    return notes, len(failed)


def _authority_notes(auth: Sequence[dict[str, object]], camp: CampaignSetup, wall: float,
                     engine: str) -> list[str]:
    """README lines of the authority test of a campaign's lost runs."""
    return [f"Authority test (`authority.csv`, `cosim/study/authority.py`) of the "
            f"{len(auth)} lost run(s) of `{camp['path']}`, re-run with data ({engine} engine, "
            f"{wall:.0f} s): a loss is authority-limited when no trim exists within the "
            "effective actuator limits at any sample of the second before the loss, "
            "controller-lost otherwise. The vehicle's own diverging state in that second can "
            "pass through trimmable conditions; the 10-s and last-second minima say whether the "
            "trim need left the limits on the way.", *[x[2:] for x in summary(auth)],
            *_campaign_agreement(auth, camp)]


def _campaign_agreement(auth: Sequence[Mapping[str, object]], camp: Mapping[str, Any]
                        ) -> list[str]:
    """Whether the campaign's own verdicts (made in its workers, ``runs.csv``) agree with the
    re-runs', and what the counts say against ``design.md`` section 5."""
    own = {(r["seed"], r["scenario"], r["controller"]): r.get("authority", "")
           for r in camp["rows"]}
    out = []
    if any(own.values()):
        differ = [k for a in auth
                  if own.get(k := (a["seed"], a["scenario"], a["controller"]), a["verdict"])
                  != a["verdict"]]
        out.append(f"The campaign's own verdicts (`authority` of `runs.csv`, made in its "
                   f"workers) agree with the re-runs' in {len(auth) - len(differ)} of "
                   f"{len(auth)} lost run(s)"
                   + (f"; they differ for {differ}." if differ else "."))
    n_auth = sum(a["verdict"] == AUTHORITY_LIMITED for a in auth)
    out.append(f"`design.md` section 5 reads the losses after the elevator fault as candidates "
               f"for the controllability limit of the faulty vehicle; the test finds "
               f"{n_auth} of {len(auth)} authority-limited"
               + (_controller_lost_reading(n_auth, len(auth)) if n_auth < len(auth) else "."))
    return out


def _controller_lost_reading(n_auth: int, n_lost: int) -> str:
    """The clause after "the test finds n_auth of n_lost authority-limited" when some loss is
    the controller's: "for the others" only when there are authority-limited ones."""
    whom = "for the others" if n_auth else "for every one of them"
    return (f": {whom} a trim within the remaining actuator range existed in the second before "
            "the loss, so the loss is the controller's.")


def _search(bases: dict[CellKey, RunSpec], target: str, options: Mapping[str, Any],
            args: argparse.Namespace) -> tuple[list[dict[str, object]], list[str], float, int]:
    """Delay margin of every cell (:func:`~cosim.study.envelope.delay_margin.search`): the
    table's rows, notes on cells not monotone in the delay, wall time, number of runs."""
    from tqdm import tqdm

    limit, arity = int(options["limit"]), int(options["arity"])
    levels = max(1, math.ceil(math.log(limit + 2, arity + 1)))
    record: list[RunResult] = []
    t0 = time.perf_counter()
    with tqdm(total=len(bases) * levels * arity, desc="delay margin", unit="run",
              file=sys.stderr, disable=args.no_progress, dynamic_ncols=True) as bar:
        cells = cast("Mapping[Hashable, RunSpec]", bases)  # Mapping's key type is invariant
        lost = run_predicate(cells, target, workers=args.workers, scheduler=args.scheduler,
                             progress=False, on_result=lambda r: bar.update(1), record=record)
        brackets = search(list(bases), limit, lost, arity=arity)
    wall = time.perf_counter() - t0
    step = float(options["step"])
    rows: list[dict[str, object]] = []
    notes: list[str] = []
    for (s, c) in bases:  # the order of the cells, as search keeps it
        b = brackets[(s, c)]
        rows.append({"scenario": s, "controller": c, "margin_s": margin_text(b, step),
                     "searched_up_to_s": f"{limit * step:.2f}", "runs": b.runs,
                     "engine": options["engine"]})
        if not b.monotone:
            notes.append(f"{s} {c}: not monotone in the delay (runs stayed above a lost delay: "
                         f"{sorted(n for n, x in b.seen.items() if not x and n > b.hi)} steps); "
                         "the smallest lost delay is reported.")
    return rows, notes, wall, len(record)
