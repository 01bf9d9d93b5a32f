"""Command line of the co-simulation master (SPEC section 6).

Usage (from the repository root)::

    python cosim/run.py                                  # all six scenarios, both controllers
    python cosim/run.py --scenarios I,V --t-end 60 --no-plots
    python cosim/run.py --engine direct --scheme jacobi --set HypersonicVehicle.substeps=8
    python cosim/run.py --monte-carlo 50 --seed 1000 --out results   # OUT/montecarlo/

Exit status: 0 when every run finished (``ok`` or ``unstable``), 1 when a run failed with an error,
2 for bad options or an unusable system (one-line message on stderr), 130 on Ctrl-C (what finished
is saved).
"""

from __future__ import annotations

import argparse
import logging
import sys
import time
from pathlib import Path
from typing import Any, NoReturn, Sequence

if __package__ in (None, ""):  # run as a script: make the repository root importable
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from cosim.runtypes import ENGINES, SCHEMES, ConfigError, RunResult, RunSpec  # noqa: E402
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
    """Turn parsed options into run specs, checking everything that can be checked up front.

    Raises
    ------
    UsageError, ConfigError, SSPError, ScenarioError
    """
    book = load_scenarios()
    mc = args.monte_carlo is not None
    if mc and args.monte_carlo < 1:
        raise UsageError(f"--monte-carlo must be >= 1, got {args.monte_carlo}")
    scen = _split(args.scenarios, "scenarios") if args.scenarios else list(book.scenarios)
    scen = [s.upper() for s in scen]
    for s in scen:
        book.scenario(s)
    ctrls = [c.lower() for c in _split(args.controllers, "controllers")]
    for c in ctrls:
        book.controller(c)
    if args.workers is not None and args.workers < 1:
        raise UsageError(f"--workers must be >= 1, got {args.workers}")
    t_end = book.t_end if args.t_end is None else args.t_end
    seed = book.seed if args.seed is None else args.seed
    overrides: dict[str, Any] = {}
    for item in args.overrides:
        target, eq, raw = item.partition("=")
        if not eq:
            raise UsageError(f"--set {item!r}: expected Component.variable=value")
        split_target(target.strip())
        overrides[target.strip()] = parse_value(raw)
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
    if mc:  # only scenarios with a seeded process (II, III, IV, VI unless --set changes that)
        from cosim.montecarlo import is_random

        random = [s for s in scen if is_random({**book.scenario(s).start_values, **overrides})]
        if args.scenarios and random != scen:
            fixed = ", ".join(s for s in scen if s not in random)
            raise UsageError(f"--monte-carlo: scenario(s) {fixed} have no random process")
        scen = random
        if not scen:
            raise UsageError("--monte-carlo: no random scenario selected")
    specs = []
    for s in scen:
        starts = {**book.scenario(s).start_values, **overrides}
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


def finish(out: Path, results: Sequence[RunResult], options: dict[str, Any], plots: bool,
           interrupted: bool = False) -> None:
    """Write metrics (CSV, Markdown), metadata and, unless disabled, the figures."""
    from cosim.results_io import write_metadata, write_metrics

    write_metrics(out, results)
    write_metadata(out, results, {"options": options, "interrupted": interrupted})
    if results:
        from cosim.report import write_report

        write_report(out)
    if plots and results:
        from cosim.plots import plot_all

        plot_all(results, out, options.get("scenario_names"))


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point; returns the exit status."""
    logging.basicConfig(level=logging.WARNING, format="%(levelname)s %(name)s: %(message)s")
    prog = "cosim/run.py"
    from cosim.execution import install_interrupt_flag

    install_interrupt_flag()
    try:
        args = build_parser().parse_args(argv)
        specs, options = plan(args)
    except (UsageError, ConfigError, SSPError, ScenarioError) as exc:
        print(f"{prog}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"{prog}: interrupted", file=sys.stderr)
        return 130
    out = Path(args.out)
    if args.monte_carlo is not None:  # runs.csv, summary.md, box plots under OUT/montecarlo
        from cosim.montecarlo import run_campaign

        status, campaign = run_campaign(specs, args.monte_carlo, options["seed"], out, options,
                                        workers=args.workers, scheduler=args.scheduler,
                                        plots=not args.no_plots)
        n_err = sum(r.status == "error" for r in campaign.rows)
        print(f"{len(campaign.rows)} Monte-Carlo run(s)"
              + (" (interrupted)" if status == 130 else "")
              + f"; results in {campaign.out}" + (f"; {n_err} failed" if n_err else ""),
              file=sys.stderr)
        return status
    from cosim.execution import execute
    from cosim.results_io import write_timeseries

    done: list[RunResult] = []

    def on_result(res: RunResult) -> None:
        done.append(res)
        if res.data.size:
            write_timeseries(out, res, full=args.full_timeseries)
        line = f"{res.spec.name}: {res.status}"
        if res.message:
            line += f" ({res.message})"
        wall = res.info.get("wall_time_s")
        if wall is not None:
            line += f" [{wall:.1f} s]"
        from tqdm import tqdm

        tqdm.write(line, file=sys.stderr)

    t0 = time.perf_counter()
    try:
        execute(specs, workers=args.workers, scheduler=args.scheduler, progress=True,
                on_result=on_result)
    except KeyboardInterrupt:
        finish(out, done, options, plots=False, interrupted=True)
        print(f"{prog}: interrupted; saved {len(done)} finished run(s) in {out}", file=sys.stderr)
        return 130
    except Exception as exc:  # cluster could not start, scheduler unreachable, ...
        finish(out, done, options, plots=False)
        print(f"{prog}: error: {type(exc).__name__}: {exc}", file=sys.stderr)
        return 1
    order = {s.name: i for i, s in enumerate(specs)}
    done.sort(key=lambda r: order.get(r.spec.name, 0))
    options["wall_time_total_s"] = time.perf_counter() - t0
    try:
        finish(out, done, options, plots=not args.no_plots)
    except KeyboardInterrupt:
        print(f"{prog}: interrupted while writing results", file=sys.stderr)
        return 130
    failed = [r for r in done if r.status == "error"]
    print(f"{len(done)} run(s) in {options['wall_time_total_s']:.1f} s; results in {out}"
          + (f"; {len(failed)} failed" if failed else ""), file=sys.stderr)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
