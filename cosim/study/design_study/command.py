"""``hsvl1-cosim study [OUT]`` (``python -m cosim.study.design_study.command``): the design study
of the L1 filters into ``OUT/study/`` (default ``results``), through the project's output model
(:class:`cosim.batch.output_dir.BatchOutput`; the study owns ``OUT/study/``, replaced as a whole
when it ends).

Exit status: 0 done, 1 a run failed (the tables are written, the README lists the failures), 2
bad options or experiment file (one line).
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

from cosim.study.design_study.options import add_options  # noqa: F401 (re-exported)
from cosim.study.plots import matplotlib_dirs

matplotlib_dirs()  # before python-control imports matplotlib (cosim.study.plots.matplotlib_dirs)
from cosim.batch.output_dir import BatchOutput, OutputError  # noqa: E402
from cosim.cli.parsing import OneLineParser  # noqa: E402
from cosim.common.files import atomic_write  # noqa: E402
from cosim.common.types import ConfigError  # noqa: E402
from cosim.study import api  # noqa: E402
from cosim.study.design_study import report, stages  # noqa: E402
from cosim.study.design_study.config import load_study  # noqa: E402
from cosim.study.envelope.options import DEFAULT_DELAY_SSP  # noqa: E402
from cosim.study.scenarios import ScenarioError  # noqa: E402
from cosim.system.ssp import SSPError  # noqa: E402

#: Entries of ``OUT`` the study owns.
OWNED = frozenset({"study"})
PROG = "hsvl1-cosim study"


def execute(args: argparse.Namespace, prog: str = PROG) -> int:
    """Run the study with parsed options (module docstring)."""
    from cosim.cli.commands import apply_progress_options
    from cosim.study.envelope.command import delay_target

    apply_progress_options(args)
    if args.workers is not None and args.workers < 1:
        print(f"{prog}: error: --workers must be >= 1, got {args.workers}", file=sys.stderr)
        return 2
    try:
        cfg = load_study()
        delay_ssp = str(api.in_checkout(Path(args.delay_ssp or DEFAULT_DELAY_SSP)))
        if not Path(delay_ssp).exists():
            raise SSPError(f"{delay_ssp}: no such SSP file (build it with `make fmus`)")
        ex = stages.Execution(ssp=args.ssp, delay_ssp=delay_ssp,
                              delay_target=delay_target(delay_ssp), workers=args.workers,
                              scheduler=args.scheduler, progress=not args.no_progress,
                              engine=args.engine, t_end=args.t_end)
        api.plan(["I"], ["augmented"], ssp=args.ssp, engine=args.engine, t_end=args.t_end)
    except (ConfigError, ScenarioError, SSPError) as exc:
        print(f"{prog}: error: {exc}", file=sys.stderr)
        return 2
    try:
        with BatchOutput(args.out, OWNED) as bo:
            study = stages.run_study(cfg, ex)
            where = bo.staging / "study"
            where.mkdir(parents=True, exist_ok=True)
            report.write_tables(study, where)
            report.plot_front(study, where / "front.png")
            report.write_loop_figure(study, where / "loop_responses.png")
            line = prog + (f" {args.out}" if args.out != "results" else "")
            atomic_write(where / "README.md", report.readme(study, line))
            bo.carry_over()
            bo.commit()
    except OutputError as exc:
        print(f"{prog}: error: {exc}", file=sys.stderr)
        return 2
    chosen = [r["name"] for r in study.rows if r.get("chosen")]
    print(f"study in {study.wall['total']:.0f} s; chosen: {chosen[0] if chosen else 'none'}; "
          f"results in {Path(args.out) / 'study'}"
          + (f"; {len(study.failed)} run(s) failed" if study.failed else ""))
    return 1 if study.failed else 0


def main(argv: Sequence[str] | None = None) -> int:
    """Parse ``argv`` and run."""
    p = OneLineParser(prog=PROG, description="Design study of the L1 filters for robustness.")
    add_options(p)
    return execute(p.parse_args(argv))


if __name__ == "__main__":
    sys.exit(main())
