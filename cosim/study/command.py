"""The study's commands: ``run``, ``campaign``, ``envelope`` and ``report`` of ``hsvl1-cosim``.

Each is a :class:`cosim.cli.commands.Command` (options and what runs); :func:`command_line` puts
them into the one parser (:class:`cosim.cli.commands.CommandLine`) that ``cosim/run.py`` and
``hsvl1-cosim`` read::

    hsvl1-cosim run [--scenarios I,V ...]       # the scenario matrix into OUT
    hsvl1-cosim campaign --seeds N [...]        # N seeds of each random scenario, OUT/montecarlo/
    hsvl1-cosim envelope [...]                  # delay margins, severity maps, OUT/envelope/
    hsvl1-cosim report [OUT]                    # OUT/design.md

The flag form without a command name stays what it was: the options of ``run`` alone run the
matrix, ``--monte-carlo N`` among them a campaign (``campaign --seeds N``), ``--envelope`` the
envelope batch with its options (``envelope``). Option names and defaults: ``cosim/README.md``.
"""

from __future__ import annotations

import argparse
import sys
from functools import partial
from pathlib import Path
from typing import Any

from cosim.batch.outcome import BatchOutcome
from cosim.cli import validation as check
from cosim.cli.commands import (
    Command,
    CommandLine,
    Work,
    add_flag,
    add_progress_options,
    apply_progress_options,
    package_version,
)
from cosim.cli.defaults import OUT_HELP, fresh_out_dir
from cosim.cli.parsing import UsageError, split_list
from cosim.common.signals import STOP, signum_of
from cosim.common.types import ENGINES, SCHEMES, ConfigError, RunSpec
from cosim.study import api
from cosim.study.batches import run_campaign_batch, run_matrix
from cosim.study.envelope import options as envelope_options
from cosim.study.scenarios import ScenarioError, load_scenarios
from cosim.system.ssp import SSPError

PROG = "cosim/run.py"


# -- run and campaign: the scenario matrix and its Monte-Carlo campaign ------------------------

def add_matrix_options(p: argparse.ArgumentParser) -> None:
    """Options of the matrix, shared by ``run`` and ``campaign`` (names fixed: README.md)."""
    p.add_argument("--scenarios", default=None,
                   help="comma-separated roman numerals, e.g. I,V (default: all)")
    p.add_argument("--controllers", default=None,
                   help="comma-separated configurations of scenarios.toml: baseline, augmented, "
                        "augmented-sat (beyond the paper) (default: all)")
    p.add_argument("--t-end", type=float, default=None, help="horizon [s] (default 300)")
    p.add_argument("--out", default=None, help=OUT_HELP)
    # --scheme and --engine are checked by api.plan, in the words of the Python API
    p.add_argument("--scheme", default="gauss-seidel", metavar="{" + ",".join(SCHEMES) + "}",
                   help="coupling of the units per step: gauss-seidel (each reads the outputs "
                        "its predecessors computed this step) or jacobi (all read the previous "
                        "step's) (default: gauss-seidel)")
    p.add_argument("--seed", type=int, default=None, help="random seed of the scenario processes")
    p.add_argument("--workers", type=int, default=None,
                   help="worker processes (default: number of cores)")
    p.add_argument("--no-plots", action="store_true", help="skip the figures")
    add_progress_options(p)
    p.add_argument("--engine", default="fmi", metavar="{" + ",".join(ENGINES) + "}",
                   help="fmi: the FMUs of the SSP through fmpy; direct: the same core blocks "
                        "in-process, without FMI (faster, bit-identical) (default: fmi)")
    p.add_argument("--step", type=float, default=None, metavar="H",
                   help="communication step [s] (default 0.01); a divisor 0.01/n of the sample "
                        "period, FMI engine only (cosim/README.md)")


def add_system_options(p: argparse.ArgumentParser) -> None:
    """Options after the count of a campaign: cluster, start values, system, time limit."""
    p.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="address of an existing dask scheduler")
    p.add_argument("--set", action="append", default=[], metavar="C.V=X", dest="overrides",
                   help="start value override Component.variable=value (repeatable)")
    p.add_argument("--ssp", default=None, help=f"system archive (default: {api.DEFAULT_SSP})")


def add_run_timeout(p: argparse.ArgumentParser) -> None:
    """``--run-timeout S``."""
    p.add_argument("--run-timeout", type=float, default=None, metavar="S",
                   help="wall-clock limit of each run [s]; a run past it is killed and recorded "
                        "as error (default: max(60, 20 x the expected time), cosim/README.md)")


def add_run_options(p: argparse.ArgumentParser) -> None:
    """Options of ``run`` (and of the flag form without a command name)."""
    add_matrix_options(p)
    p.add_argument("--monte-carlo", type=int, default=None, metavar="N",
                   help="N seeds (--seed, --seed+1, ...) of each random scenario, metrics only, "
                        "into OUT/montecarlo/ (the same as: campaign --seeds N)")
    add_system_options(p)
    p.add_argument("--full-timeseries", action="store_true",
                   help="write every logged signal to the time series, not just the documented set")
    p.add_argument("--format", default="csv", metavar="FMT[,FMT]", dest="formats",
                   help="time-series formats, any of csv (12 digits, units row), mat (MATLAB), "
                        "parquet; the binary ones lossless with units and metadata inside "
                        "(default: csv)")
    add_run_timeout(p)


def add_campaign_options(p: argparse.ArgumentParser) -> None:
    """Options of ``campaign``: those of ``run`` with the count required, no time series."""
    add_matrix_options(p)
    p.add_argument("--seeds", "--monte-carlo", type=int, required=True, metavar="N",
                   dest="monte_carlo",
                   help="seeds (--seed, --seed+1, ...) of each random scenario, metrics only, "
                        "into OUT/montecarlo/")
    add_system_options(p)
    add_run_timeout(p)


def plan(args: argparse.Namespace) -> tuple[list[RunSpec], dict[str, Any]]:
    """Turn parsed options into run specs, checking everything that can be checked up front
    (:mod:`cosim.cli.validation`: values, ranges, ``--out``, ``--scheduler``) before anything runs.
    The run matrix itself is planned by the API (:func:`cosim.study.api.plan`).

    Raises
    ------
    UsageError, ConfigError, SSPError, ScenarioError
    """
    check.check_count(args.monte_carlo, "--monte-carlo", check.MAX_MONTE_CARLO)
    check.check_count(args.workers, "--workers", check.MAX_WORKERS)
    scen = split_list(args.scenarios, "scenarios") if args.scenarios else None
    ctrls = (split_list(args.controllers, "controllers") if args.controllers
             else list(load_scenarios().controllers))
    overrides: dict[str, str] = {}
    for item in args.overrides:
        target, eq, raw = item.partition("=")
        if not eq:
            raise UsageError(f"--set {item!r}: expected Component.variable=value")
        overrides[target.strip()] = raw  # read (parse_value) and checked by api.plan
    formats = _formats(args)
    if args.out is not None:
        check.check_output_dir(Path(args.out))
    if args.scheduler is not None:
        check.check_scheduler(args.scheduler)
    specs, options = api.plan(scen, ctrls, t_end=args.t_end, seed=args.seed,
                              overrides=overrides, ssp=args.ssp, engine=args.engine,
                              scheme=args.scheme, monte_carlo=args.monte_carlo,
                              run_timeout=args.run_timeout, step=args.step)
    if args.out is None:  # a fresh directory, never the committed results/ (cosim.cli.defaults),
        args.out = str(fresh_out_dir())  # chosen once everything else was accepted
        check.check_output_dir(Path(args.out))
    if formats != ("csv",):  # recorded only when chosen: run_metadata.json stays as it was
        options["formats"] = list(formats)
    return specs, options


def _formats(args: argparse.Namespace) -> tuple[str, ...]:
    """The time-series formats of ``--format`` (``run`` only; a campaign writes none).

    Raises
    ------
    UsageError
        An empty list or an unknown format.
    """
    from cosim.study.timeseries_formats import parse_formats

    try:
        return parse_formats(getattr(args, "formats", "csv"))
    except ValueError as exc:
        raise UsageError(str(exc)) from None


def run_batch(args: argparse.Namespace, prog: str) -> int | Work:
    """``run`` and ``campaign``: plan (exit 2 on a bad option, nothing simulated), then hand back
    the matrix batch or, with a count, the campaign (:mod:`cosim.study.batches`) to run."""
    apply_progress_options(args)
    try:
        specs, options = plan(args)
        STOP.raise_if_set()  # a stop recorded while planning: nothing simulated, nothing written
    except (UsageError, ConfigError, SSPError, ScenarioError) as exc:
        print(f"{prog}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt as exc:
        end = BatchOutcome(prog, signum=signum_of(exc))
        print(end.nothing_written(), file=sys.stderr)
        return end.status
    common: dict[str, Any] = {"workers": args.workers, "scheduler": args.scheduler,
                              "plots": not args.no_plots, "prog": prog}
    if args.monte_carlo is not None:  # runs.csv, summary.md, box plots under OUT/montecarlo
        return partial(run_campaign_batch, specs, args.monte_carlo, options["seed"], options,
                       args.out, **common)
    return partial(run_matrix, specs, options, args.out, full_timeseries=args.full_timeseries,
                   **common)


# -- envelope and report ---------------------------------------------------------------------

def run_envelope(args: argparse.Namespace, prog: str) -> int:
    """``envelope``: :func:`cosim.study.envelope.command.execute` (imported here: it loads
    python-control and matplotlib, which the other commands do without)."""
    from cosim.study.envelope import command

    if args.out is None:  # a fresh directory, never the committed results/ (cosim.cli.defaults)
        args.out = str(fresh_out_dir())
    apply_progress_options(args)
    return command.execute(args, prog)


def add_report_options(p: argparse.ArgumentParser) -> None:
    """``report [OUT]``."""
    p.add_argument("out", nargs="?", default="results", metavar="OUT",
                   help="results directory of the batches (default: results)")


def run_report(args: argparse.Namespace, prog: str) -> int:
    """``report``: write ``OUT/design.md`` (:func:`cosim.study.design_report.write_design_report`),
    print its path."""
    from cosim.study.design_report import write_design_report

    print(write_design_report(args.out))
    return 0


def add_scenarios_options(p: argparse.ArgumentParser) -> None:
    """``scenarios [--experiment FILE]``."""
    add_flag(p, "--list-scenarios")
    p.add_argument("--experiment", default=None, metavar="FILE",
                   help="scenarios file (default: the packaged cosim/study/scenarios.toml)")


def run_scenarios(args: argparse.Namespace, prog: str) -> int:
    """``scenarios``: print the scenarios and configurations (:mod:`cosim.study.listing`)."""
    from cosim.study import listing

    try:
        print(listing.scenarios_text(args.experiment or listing.SCENARIO_FILE), end="")
    except ScenarioError as exc:
        print(f"{prog}: error: {exc}", file=sys.stderr)
        return 2
    return 0


def add_parameters_options(p: argparse.ArgumentParser) -> None:
    """``parameters [--ssp FILE] [--engine E]``."""
    add_flag(p, "--list-parameters")
    p.add_argument("--ssp", default=None, help=f"system archive (default: {api.DEFAULT_SSP})")
    p.add_argument("--engine", default="fmi", metavar="{" + ",".join(ENGINES) + "}",
                   help="read the FMUs' model descriptions (fmi) or the core blocks' "
                        "declarations (direct) (default: fmi)")


def run_parameters(args: argparse.Namespace, prog: str) -> int:
    """``parameters``: print every settable variable of the system (:mod:`cosim.study.listing`)."""
    from cosim.study import listing

    try:
        print(listing.parameters_text(args.ssp, args.engine), end="")
    except (ConfigError, SSPError) as exc:
        print(f"{prog}: error: {exc}", file=sys.stderr)
        return 2
    return 0


def add_study_options(p: argparse.ArgumentParser) -> None:
    """``study [OUT] [...]``: :func:`cosim.study.design_study.command.add_options`."""
    from cosim.study.design_study.options import add_options

    add_options(p)


def run_study(args: argparse.Namespace, prog: str) -> int:
    """``study``: the design study of the L1 filters into ``OUT/study/``
    (:mod:`cosim.study.design_study`; imported here: it loads python-control)."""
    from cosim.study.design_study.command import execute

    return execute(args, prog)


COMMANDS = (
    Command("run", "the scenario matrix: time series, metrics, figures, README into OUT "
                   "(the default without a command)", add_run_options, run_batch,
            description="Co-simulate the hypersonic L1 system: the scenario matrix."),
    Command("campaign", "a Monte-Carlo campaign: N seeds of each random scenario into "
                        "OUT/montecarlo/ (was --monte-carlo N)", add_campaign_options, run_batch,
            description="Monte-Carlo campaign of the random scenarios (metrics only)."),
    Command("envelope", "the robustness envelope: delay margins, linear margins, fault-severity "
                        "maps into OUT/envelope/ (was --envelope)",
            envelope_options.add_options, run_envelope,
            description="Robustness envelope: time-delay margins by simulation, linear margins, "
                        "fault-severity maps."),
    Command("report", "the design report OUT/design.md (python -m cosim.study.design_report)",
            add_report_options, run_report,
            description="Write the design report design.md of a results directory."),
    Command("scenarios", "list the scenarios and controller configurations (--list-scenarios)",
            add_scenarios_options, run_scenarios,
            description="List the scenarios and controller configurations of the experiment "
                        "file."),
    Command("parameters", "list every settable Component.variable with start, unit, range "
                          "(--list-parameters)", add_parameters_options, run_parameters,
            description="List every variable --set accepts: type, start value, unit, allowed "
                        "range, description."),
    Command("study", "the design study of the L1 filters for robustness into OUT/study/ "
                     "(issue #22)", add_study_options, run_study,
            description="Design study of the L1 filters: linear and simulated margins, "
                        "Tables 4-5, scenario-VI loss rates, the Pareto front."),
)

EPILOG = """\
Without a command, the options are those of `run` (the flag form): `--monte-carlo N` among them
runs a campaign, `--envelope` the envelope with its options, `--list-scenarios` and
`--list-parameters` what can be chosen. Without `--out` a batch writes into a new directory
hsvl1-runs/<date-time>/ of the working directory (`--out results` replaces the committed
reproduction, as `make run` does). `PROG COMMAND --help` lists a command's options;
cosim/README.md describes them, the output directory and the exit codes."""


def command_line(prog: str = PROG) -> CommandLine:
    """The command line of the study (module docstring)."""
    return CommandLine(prog=prog, description="Co-simulate the hypersonic L1 system.",
                       commands=COMMANDS, default="run",
                       flags={"--envelope": "envelope", "--list-scenarios": "scenarios",
                              "--list-parameters": "parameters"},
                       epilog=EPILOG.replace("PROG", prog), version=package_version())
