#!/usr/bin/env python3
"""What each hand-written piece of the master's infrastructure buys, on the whole-process time.

Usage (from the repository root, after ``make fmus``; ``make bench`` runs it too)::

    python benchmarks/infra_ab.py                      # every comparison, 5 pairs each
    python benchmarks/infra_ab.py --repeat 3 --only unpack-cache,solver-cache
    python benchmarks/infra_ab.py --out build/bench/infra_ab.md

Each comparison times fresh ``cosim/run.py`` processes of one command, A (the project as it is)
and B (one piece replaced by the simpler way, :mod:`infra_variants`), interleaved A B A B ...
after one untimed warm-up of each (which also fills the unpack cache), and reports the median
wall time of each, their spread and the ratio A/B of the medians (below 1: the piece saves
time). The machine may be loaded: only medians of interleaved runs are compared.

The comparisons (:data:`COMPARISONS`) and the modules whose docstrings quote them:

* ``unpack-cache``: :mod:`cosim.system.unpack_cache` against ``fmpy.extract`` of the SSP and of
  every FMU into a temporary directory per process;
* ``solver-cache``: ``components/hsvl1/solver_cache.py`` against solving at every start;
* ``scratch-root``: :class:`cosim.common.scratch.ScratchRoot` against a plain
  ``tempfile.TemporaryDirectory`` as ``TMPDIR``;
* ``exchange``: the ``renameat2`` exchange of :mod:`cosim.batch.output_dir` against two renames;
* ``split-format``: :mod:`cosim.batch.split_format` against formatting in one process.

All but the last run ``cosim/run.py --scenarios I --t-end 5 --no-plots`` (both controllers):
start-up, unpacking, initialization and the writing of the output dominate such a process, which
is where these pieces act. ``split-format`` runs the whole matrix, ``cosim/run.py --no-plots``
(what ``make run`` runs, without the figures): 18 time series of 30,001 rows.
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
VARIANTS_PY = ROOT / "benchmarks" / "infra_variants.py"
#: The short whole-process command (the output directory is appended per run).
SHORT = ("--scenarios", "I", "--t-end", "5", "--no-plots")


@dataclass(frozen=True)
class Comparison:
    """One A/B comparison: the variant that replaces the piece, and the command's arguments."""

    name: str
    variant: str
    args: tuple[str, ...]
    what: str


COMPARISONS = (
    Comparison("unpack-cache", "fmpy-extract", SHORT,
               "unpack cache vs fmpy.extract into a temporary directory per process"),
    Comparison("solver-cache", "no-solver-cache", SHORT,
               "solver cache vs solving at every start"),
    Comparison("scratch-root", "tempdir-scratch", SHORT,
               "ScratchRoot vs tempfile.TemporaryDirectory as TMPDIR"),
    Comparison("exchange", "two-renames", SHORT,
               "renameat2 exchange vs two renames (commit of --out)"),
    Comparison("split-format", "single-format", ("--no-plots",),
               "time series formatted on two cores vs in one process (the whole matrix: 18 "
               "time series of 300 s)"),
)


def timed(variant: str, args: tuple[str, ...], out: Path, env: dict[str, str]) -> float:
    """Wall time of one fresh ``cosim/run.py`` process under ``variant`` writing into ``out``."""
    argv = [sys.executable, str(VARIANTS_PY), variant, "cosim/run.py", *args, "--out", str(out)]
    t0 = time.perf_counter()
    proc = subprocess.run(argv, cwd=ROOT, env=env, capture_output=True, text=True, timeout=1800)
    wall = time.perf_counter() - t0
    if proc.returncode != 0:
        raise RuntimeError(f"{variant} {' '.join(args)}: exit {proc.returncode}\n"
                           f"{proc.stderr[-3000:]}")
    return wall


def compare(c: Comparison, repeat: int, tmp: Path, env: dict[str, str]
            ) -> tuple[list[float], list[float]]:
    """Wall times ``(A, B)`` of ``repeat`` interleaved pairs after one warm-up of each."""
    a: list[float] = []
    b: list[float] = []
    for rep in range(-1, repeat):
        for variant, into in (("default", a), (c.variant, b)):
            wall = timed(variant, c.args, tmp / f"{c.name}-{variant}-{rep}", env)
            if rep >= 0:
                into.append(wall)
    return a, b


def row(c: Comparison, a: list[float], b: list[float]) -> str:
    """Markdown row: medians, spreads, ratio A/B."""
    ma, mb = statistics.median(a), statistics.median(b)
    return (f"| {c.name} | {c.what} | {ma:.2f} ({min(a):.2f}-{max(a):.2f}) | "
            f"{mb:.2f} ({min(b):.2f}-{max(b):.2f}) | {ma / mb:.2f} | {len(a)} |")


def main(argv: list[str] | None = None) -> int:
    """Run the comparisons, print (and with ``--out`` write) the table."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--repeat", type=int, default=5, help="interleaved pairs per comparison")
    p.add_argument("--only", default="", help="comma-separated comparison names")
    p.add_argument("--out", default="", help="also write the table to this file")
    args = p.parse_args(argv)
    chosen = [c for c in COMPARISONS if not args.only or c.name in args.only.split(",")]
    lines = ["| piece | comparison | A: as is, median (range) [s] | B: simpler way [s] | "
             "ratio A/B | pairs |", "|---|---|---|---|---|---|"]
    with tempfile.TemporaryDirectory(prefix="hsvl1-bench-infra-") as d:
        tmp = Path(d)
        env = dict(os.environ, HSVL1_UNPACK_CACHE=str(tmp / "unpack-cache"))
        for c in chosen:
            a, b = compare(c, args.repeat, tmp, env)
            lines.append(row(c, a, b))
            print(lines[-1], file=sys.stderr, flush=True)
    text = "\n".join(lines) + "\n"
    print(text, end="")
    if args.out:
        Path(args.out).parent.mkdir(parents=True, exist_ok=True)
        Path(args.out).write_text(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
