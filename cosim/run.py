"""Command line of the co-simulation master (SPEC section 6).

Usage (from the repository root; ``hsvl1-cosim`` is the same command, installed by the
package)::

    python cosim/run.py                                  # all six scenarios, all controllers
    python cosim/run.py --scenarios I,V --t-end 60 --no-plots
    python cosim/run.py --engine direct --scheme jacobi --set Component.variable=8
    python cosim/run.py --ssp build/HypersonicL1Delay.ssp --set Component.variable=0.05
    python cosim/run.py --monte-carlo 50 --seed 1000 --out results   # OUT/montecarlo/
    python cosim/run.py --envelope --workers 2           # delay margins, OUT/envelope/

Exit status: 0 when every run finished (``ok`` or ``unstable``), 1 when a run failed with an error
or the batch stopped on an error (cluster, writing), 2 for bad options, an unusable system or an
unusable ``--out`` (one-line message on stderr, nothing simulated), ``128 + signum`` on a stop
signal: 130 Ctrl-C (SIGINT), 143 SIGTERM, 129 SIGHUP (what finished is saved;
:mod:`cosim.common.signals`). The output directory is replaced as a whole at the end of a batch
(:mod:`cosim.batch.output_dir`, :mod:`cosim.study.batches`).
"""

from __future__ import annotations

if __name__ == "__main__":  # a stop signal before main() installs its handlers: quiet exit
    from cosim.common.signals import install_early  # tiny: signal and threading only

    install_early("cosim/run.py")  # 130 Ctrl-C, 143 SIGTERM, 129 SIGHUP

import argparse  # noqa: E402
import logging  # noqa: E402
import sys  # noqa: E402
from pathlib import Path  # noqa: E402
from typing import Any, NoReturn, Sequence  # noqa: E402

from cosim.batch.outcome import BatchOutcome  # noqa: E402
from cosim.batch.output_dir import OutputError  # noqa: E402
from cosim.cli import validation as check  # noqa: E402
from cosim.cli.parsing import OneLineParser, UsageError, split_list  # noqa: E402
from cosim.common import signals  # noqa: E402
from cosim.common.scratch import ScratchRoot  # noqa: E402
from cosim.common.signals import install_stop_handlers  # noqa: E402
from cosim.common.types import ENGINES, SCHEMES, ConfigError, RunSpec  # noqa: E402
from cosim.study import api  # noqa: E402
from cosim.study.batches import run_campaign_batch, run_matrix  # noqa: E402
from cosim.study.scenarios import ScenarioError, load_scenarios  # noqa: E402
from cosim.system.ssp import SSPError  # noqa: E402

REPO_ROOT = api.REPO_ROOT
DEFAULT_SSP = api.DEFAULT_SSP


_Parser = OneLineParser


def build_parser() -> argparse.ArgumentParser:
    """The argument parser (option names fixed by SPEC section 6)."""
    p = _Parser(prog="cosim/run.py", description="Co-simulate the hypersonic L1 system.")
    p.add_argument("--scenarios", default=None,
                   help="comma-separated roman numerals, e.g. I,V (default: all)")
    p.add_argument("--controllers", default=None,
                   help="comma-separated configurations of scenarios.toml: baseline, augmented, "
                        "augmented-sat (beyond the paper) (default: all)")
    p.add_argument("--t-end", type=float, default=None, help="horizon [s] (default 300)")
    p.add_argument("--out", default="results", help="output directory (default: results)")
    # --scheme and --engine are checked by api.plan, in the words of the Python API
    p.add_argument("--scheme", default="gauss-seidel", metavar="{" + ",".join(SCHEMES) + "}")
    p.add_argument("--seed", type=int, default=None, help="random seed of the scenario processes")
    p.add_argument("--workers", type=int, default=None,
                   help="worker processes (default: number of cores)")
    p.add_argument("--no-plots", action="store_true", help="skip the figures")
    p.add_argument("--engine", default="fmi", metavar="{" + ",".join(ENGINES) + "}")
    p.add_argument("--monte-carlo", type=int, default=None, metavar="N",
                   help="N seeds (--seed, --seed+1, ...) of each random scenario, metrics only, "
                        "into OUT/montecarlo/")
    p.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="address of an existing dask scheduler")
    p.add_argument("--set", action="append", default=[], metavar="C.V=X", dest="overrides",
                   help="start value override Component.variable=value (repeatable)")
    p.add_argument("--ssp", default=None, help=f"system archive (default: {DEFAULT_SSP})")
    p.add_argument("--envelope", action="store_true",
                   help="time-delay margins into OUT/envelope/ (cosim/study/envelope/command.py; "
                        "options: --scenarios --controllers --t-end --seed --out --workers "
                        "--scheduler --engine --ssp --delay-limit --arity --no-progress)")
    p.add_argument("--full-timeseries", action="store_true",
                   help="write every logged signal to the time series, not just the SPEC set")
    p.add_argument("--run-timeout", type=float, default=None, metavar="S",
                   help="wall-clock limit of each run [s]; a run past it is killed and recorded "
                        "as error (default: max(60, 20 x the expected time), cosim/README.md)")
    return p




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
    check.check_output_dir(Path(args.out))
    if args.scheduler is not None:
        check.check_scheduler(args.scheduler)
    return api.plan(scen, ctrls, t_end=args.t_end, seed=args.seed, overrides=overrides,
                    ssp=args.ssp, engine=args.engine, scheme=args.scheme,
                    monte_carlo=args.monte_carlo, run_timeout=args.run_timeout)


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point; returns the exit status (module docstring, ``cosim/README.md``).

    The batch runs inside a private temporary root (:class:`cosim.common.scratch.ScratchRoot`,
    removed on every exit path) and writes through the output model of
    :mod:`cosim.batch.output_dir`. A stop signal is only recorded (:mod:`cosim.common.signals`):
    planning ends with a look at it; the batch and its runners poll it.
    """
    logging.basicConfig(level=logging.WARNING, format="%(levelname)s %(name)s: %(message)s")
    install_stop_handlers()  # replaces the start-up handler: a signal from here on is recorded
    try:
        with ScratchRoot():
            return _main(argv)
    except KeyboardInterrupt as exc:  # recorded before the temporary root was whole
        signum = signals.signum_of(exc)
        print(f"cosim/run.py: {signals.cause(signum)}", file=sys.stderr)
        return signals.exit_status(signum)


def _main(argv: Sequence[str] | None) -> int:
    prog = "cosim/run.py"
    argv = list(sys.argv[1:] if argv is None else argv)
    if "--envelope" in argv:  # its own options (cosim/study/envelope/command.py)
        from cosim.study.envelope import command

        return command.main(argv, prog=f"{prog} --envelope")
    try:
        args = build_parser().parse_args(argv)
        specs, options = plan(args)
        signals.STOP.raise_if_set()
    except (UsageError, ConfigError, SSPError, ScenarioError) as exc:
        print(f"{prog}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt as exc:  # while planning: nothing simulated, nothing written
        end = BatchOutcome(prog, signum=signals.signum_of(exc))
        print(end.nothing_written(), file=sys.stderr)
        return end.status
    try:
        if args.monte_carlo is not None:  # runs.csv, summary.md, box plots under OUT/montecarlo
            return run_campaign_batch(specs, args.monte_carlo, options["seed"], options,
                                      args.out, workers=args.workers, scheduler=args.scheduler,
                                      plots=not args.no_plots, prog=prog, protect=[REPO_ROOT])
        return run_matrix(specs, options, args.out, workers=args.workers,
                          scheduler=args.scheduler, plots=not args.no_plots,
                          full_timeseries=args.full_timeseries, prog=prog, protect=[REPO_ROOT])
    except OutputError as exc:
        print(f"{prog}: error: {exc}", file=sys.stderr)
        return 2


def console() -> NoReturn:
    """:func:`main`, then exit: what ``hsvl1-cosim`` runs (through :mod:`cosim.console`, which
    installs the start-up signal handler before importing this module)."""
    status = main()
    signals.ignore_stop_signals()  # the batch has ended: a late Ctrl-C or SIGTERM is moot
    sys.exit(status)


if __name__ == "__main__":
    console()
