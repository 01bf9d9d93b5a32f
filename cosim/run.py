"""Command line of the co-simulation master (SPEC section 6).

Usage (from the repository root)::

    python cosim/run.py                                  # all six scenarios, both controllers
    python cosim/run.py --scenarios I,V --t-end 60 --no-plots
    python cosim/run.py --engine direct --scheme jacobi --set Component.variable=8
    python cosim/run.py --ssp build/HypersonicL1Delay.ssp --set Component.variable=0.05
    python cosim/run.py --monte-carlo 50 --seed 1000 --out results   # OUT/montecarlo/

Exit status: 0 when every run finished (``ok`` or ``unstable``), 1 when a run failed with an error
or the batch stopped on an error (cluster, writing), 2 for bad options, an unusable system or an
unusable ``--out`` (one-line message on stderr, nothing simulated), 130 on Ctrl-C (what finished is
saved). The output directory is replaced as a whole at the end of a batch (:mod:`cosim.output_dir`,
:mod:`cosim.batch`).
"""

from __future__ import annotations

import argparse
import logging
import signal
import sys
from pathlib import Path
from typing import Any, NoReturn, Sequence

if __name__ == "__main__":  # Ctrl-C before main() installs its handler: quiet exit 130
    def _early_sigint(signum: int, frame: object) -> None:
        sys.stderr.write("cosim/run.py: interrupted during start-up; nothing written\n")
        raise SystemExit(130)

    signal.signal(signal.SIGINT, _early_sigint)

if __package__ in (None, ""):  # run as a script: make the repository root importable
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from cosim.runtypes import ENGINES, SCHEMES, ConfigError, RunSpec  # noqa: E402
from cosim.scenarios import ScenarioError, load_scenarios  # noqa: E402
from cosim.schedule import parse_value, resolve_start_values, split_target  # noqa: E402
from cosim.ssp import SSPError  # noqa: E402

REPO_ROOT = Path(__file__).resolve().parent.parent
DEFAULT_SSP = Path("build") / "HypersonicL1.ssp"


class UsageError(Exception):
    """Bad command line; reported in one line with exit status 2."""


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> NoReturn:  # one line, exit 2, no usage dump
        raise UsageError(message)


def build_parser() -> argparse.ArgumentParser:
    """The argument parser (option names fixed by SPEC section 6)."""
    p = _Parser(prog="cosim/run.py", description="Co-simulate the hypersonic L1 system.")
    p.add_argument("--scenarios", default=None,
                   help="comma-separated roman numerals, e.g. I,V (default: all)")
    p.add_argument("--controllers", default="baseline,augmented",
                   help="comma-separated: baseline, augmented (default: both)")
    p.add_argument("--t-end", type=float, default=None, help="horizon [s] (default 300)")
    p.add_argument("--out", default="results", help="output directory (default: results)")
    p.add_argument("--scheme", choices=SCHEMES, default="gauss-seidel")
    p.add_argument("--seed", type=int, default=None, help="random seed of the scenario processes")
    p.add_argument("--workers", type=int, default=None,
                   help="worker processes (default: number of cores)")
    p.add_argument("--no-plots", action="store_true", help="skip the figures")
    p.add_argument("--engine", choices=ENGINES, default="fmi")
    p.add_argument("--monte-carlo", type=int, default=None, metavar="N",
                   help="N seeds (--seed, --seed+1, ...) of each random scenario, metrics only, "
                        "into OUT/montecarlo/")
    p.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="address of an existing dask scheduler")
    p.add_argument("--set", action="append", default=[], metavar="C.V=X", dest="overrides",
                   help="start value override Component.variable=value (repeatable)")
    p.add_argument("--ssp", default=None, help=f"system archive (default: {DEFAULT_SSP})")
    p.add_argument("--full-timeseries", action="store_true",
                   help="write every logged signal to the time series, not just the SPEC set")
    return p


def _split(raw: str, what: str) -> list[str]:
    items = [x.strip() for x in raw.split(",") if x.strip()]
    if not items:
        raise UsageError(f"--{what} is empty")
    return items


def plan(args: argparse.Namespace) -> tuple[list[RunSpec], dict[str, Any]]:
    """Turn parsed options into run specs, checking everything that can be checked up front
    (:mod:`cosim.validation`: values, ranges, ``--out``, ``--scheduler``) before anything runs.

    Raises
    ------
    UsageError, ConfigError, SSPError, ScenarioError
    """
    from cosim import validation as check

    book = load_scenarios()
    mc = args.monte_carlo is not None
    if mc and args.monte_carlo < 1:
        raise UsageError(f"--monte-carlo must be >= 1, got {args.monte_carlo}")
    scen = _split(args.scenarios, "scenarios") if args.scenarios else list(book.scenarios)
    scen = [s.upper() for s in scen]
    check.check_unique(scen, "--scenarios")
    for s in scen:
        book.scenario(s)
    ctrls = [c.lower() for c in _split(args.controllers, "controllers")]
    check.check_unique(ctrls, "--controllers")
    for c in ctrls:
        book.controller(c)
    if args.workers is not None and args.workers < 1:
        raise UsageError(f"--workers must be >= 1, got {args.workers}")
    t_end = book.t_end if args.t_end is None else args.t_end
    check.check_t_end(t_end, book.step)
    seed = book.seed if args.seed is None else args.seed
    overrides: dict[str, Any] = {}
    origins: dict[str, str] = {}
    for item in args.overrides:
        target, eq, raw = item.partition("=")
        if not eq:
            raise UsageError(f"--set {item!r}: expected Component.variable=value")
        target = target.strip()
        split_target(target)
        try:
            overrides[target] = parse_value(raw)
        except ConfigError as exc:
            raise ConfigError(f"--set {item}: {exc}") from None
        origins[target] = f"--set {target}={raw.strip()}"
    check.check_output_dir(Path(args.out))
    if args.scheduler:
        check.check_scheduler(args.scheduler)
    ssp = Path(args.ssp) if args.ssp else (DEFAULT_SSP if DEFAULT_SSP.exists()
                                           else REPO_ROOT / DEFAULT_SSP)
    if not ssp.exists():
        hint = "" if args.ssp else " (build it with `make fmus`)"
        raise SSPError(f"{ssp}: no such SSP file{hint}")
    if args.engine == "direct":
        from cosim.direct import describe
    else:
        from cosim.master import describe  # type: ignore[no-redef]
    full, infos = describe(str(ssp))
    seeded = [n for n, i in infos.items() if i.parameters.get("seed") == "integer"]
    for target in overrides:
        comp = split_target(target)[0]
        if split_target(target)[1] == "seed" and full.has_component(comp):
            # the run's seed is recorded as --seed: a per-component seed would be misreported
            given = f"--seed {args.seed}" if args.seed is not None else f"--seed (default {seed})"
            raise ConfigError(f"{origins[target]} conflicts with {given}; give the seed with "
                              "--seed only (it goes to every component with a seed)")
    if seeded:
        check.check_seed(seed, infos, args.monte_carlo or 1)
    if mc:  # only scenarios with a seeded process (II, III, IV, VI unless --set changes that)
        from cosim.montecarlo import is_random

        random = [s for s in scen if is_random({**book.scenario(s).start_values, **overrides})]
        if args.scenarios and random != scen:
            fixed = ", ".join(s for s in scen if s not in random)
            raise UsageError(f"--monte-carlo: scenario(s) {fixed} have no random process")
        scen = random
        if not scen:
            raise UsageError("--monte-carlo: no random scenario selected")
    configurations = [(c, book.controller(c).drop) for c in ctrls]
    specs = []
    for s in scen:
        starts = {**book.scenario(s).start_values, **overrides}
        check.check_start_values(full, infos, starts,
                                 {t: origins.get(t, f"scenario {s}: {t}") for t in starts},
                                 configurations)
        resolve_start_values(full, infos, starts, seed)  # raises for unknown targets
        for c in ctrls:
            spec = RunSpec(ssp=str(ssp), scenario=s, controller=c, drop=book.controller(c).drop,
                           start_values=starts, seed=seed, t_end=t_end, step=book.step,
                           scheme=args.scheme, engine=args.engine)
            spec.n_steps()
            specs.append(spec)
    options = {"ssp": str(ssp), "engine": args.engine, "scheme": args.scheme, "seed": seed,
               "t_end": t_end, "step": book.step, "overrides": overrides,
               "scenarios": scen, "controllers": ctrls,
               "scenario_names": {s: book.scenario(s).name for s in scen}}
    return specs, options


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point; returns the exit status (module docstring, ``cosim/README.md``).

    The batch runs inside a private temporary root (:class:`cosim.scratch.ScratchRoot`, removed on
    every exit path) and writes through the output model of :mod:`cosim.output_dir`.
    """
    from cosim.execution import install_interrupt_flag
    from cosim.scratch import ScratchRoot

    logging.basicConfig(level=logging.WARNING, format="%(levelname)s %(name)s: %(message)s")
    install_interrupt_flag()
    try:
        with ScratchRoot():
            return _main(argv)
    except KeyboardInterrupt:  # in a gap between the batch's own handlers
        print("cosim/run.py: interrupted", file=sys.stderr)
        return 130


def _main(argv: Sequence[str] | None) -> int:
    prog = "cosim/run.py"
    from cosim.output_dir import OutputError

    try:
        args = build_parser().parse_args(argv)
        specs, options = plan(args)
    except (UsageError, ConfigError, SSPError, ScenarioError) as exc:
        print(f"{prog}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"{prog}: interrupted", file=sys.stderr)
        return 130
    from cosim.batch import run_campaign_batch, run_matrix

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


if __name__ == "__main__":
    _status = main()
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the batch has ended: a late Ctrl-C is moot
    sys.exit(_status)
