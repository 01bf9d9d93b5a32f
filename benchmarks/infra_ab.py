#!/usr/bin/env python3
"""What each hand-written piece of the master's infrastructure buys, on the whole-process time.

Usage (from the repository root, after ``make fmus``; ``make bench`` runs it too)::

    python benchmarks/infra_ab.py                      # every comparison, 5 pairs each
    python benchmarks/infra_ab.py --repeat 3 --only unpack-cache,solver-cache
    python benchmarks/infra_ab.py --out build/bench/infra_ab.md

Each comparison times fresh ``cosim/run.py`` processes of one command, A (the project as it is)
and B (one piece replaced by the simpler way, :mod:`infra_variants`), interleaved A B A B ...
after one untimed warm-up of each (which also fills the unpack cache), and reports for each the
median and range of the wall time and of the CPU time (user + system of the process and of the
processes it waited for) and the ratios A/B of the medians (below 1: the piece saves time). The
machine may be loaded: only medians of interleaved runs are compared, and the CPU time, which the
load disturbs far less, resolves what the wall time cannot.

The comparisons (:data:`COMPARISONS`) and the modules whose docstrings quote them:

* ``unpack-cache``: :mod:`cosim.system.unpack_cache` against ``fmpy.extract`` of the SSP and of
  every FMU into a temporary directory per process (last measured after the cache was cut to one
  lock over its directory and a signature per file: CPU 0.85 s against 0.96 s, ratio 0.86; wall
  1.64 s against 2.00 s, ratio 0.81; 11 interleaved pairs under load, docs/benchmarks.md);
* ``solver-cache``: ``components/hsvl1/solver_cache.py`` against solving at every start;
* ``scratch-root``: :class:`cosim.common.scratch.ScratchRoot` against a plain
  ``tempfile.TemporaryDirectory`` as ``TMPDIR``;
* ``exchange``: the ``renameat2`` exchange of :mod:`cosim.batch.output_dir` against two renames.

All run ``cosim/run.py --scenarios I --controllers augmented --t-end 5 --no-plots`` (one run, in
the forked child of ``cosim/run.py``: no cluster start to drown the difference): start-up,
unpacking, initialization and the writing of the output dominate such a process, which is where
these pieces act.

Removed after this measurement: ``cosim/batch/split_format.py``, which formatted the second half
of a long time series in a forked child. The real batch, ``cosim/run.py --no-plots`` (what ``make
run`` runs, without the figures: 18 time series of 30,001 rows), took 33.58 s with it and 27.52 s
without (wall, median of 5 interleaved pairs on this 2-core machine under load, ratio 1.22; CPU
31.46 s against 27.99 s, ratio 1.12; the 18 time series byte-identical): the two dask workers keep
both cores busy while the batch's process writes the time series, so the forked child only
competes with them. A process that only formats and writes those 18 time series took 7.90 s with
it and 6.23 s without (11 pairs, ratio 1.27). ``results_io.format_rows`` in the batch's process
replaces it (the same text). To rerun: this script at commit c681473 (``--only split-format``).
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
SHORT = ("--scenarios", "I", "--controllers", "augmented", "--t-end", "5", "--no-plots")


@dataclass(frozen=True)
class Comparison:
    """One A/B comparison: the variant that replaces the piece, and the command's arguments."""

    name: str
    variant: str
    args: tuple[str, ...]
    what: str
    #: The script run (with ``--out DIR`` appended to ``args``).
    script: str = "cosim/run.py"


COMPARISONS = (
    Comparison("unpack-cache", "fmpy-extract", SHORT,
               "unpack cache vs fmpy.extract into a temporary directory per process"),
    Comparison("solver-cache", "no-solver-cache", SHORT,
               "solver cache vs solving at every start"),
    Comparison("scratch-root", "tempdir-scratch", SHORT,
               "ScratchRoot vs tempfile.TemporaryDirectory as TMPDIR"),
    Comparison("exchange", "two-renames", SHORT,
               "renameat2 exchange vs two renames (commit of --out)"),
)


def timed(c: Comparison, variant: str, out: Path, env: dict[str, str]) -> tuple[float, float]:
    """``(wall, cpu)`` seconds of one fresh process of ``c`` under ``variant`` writing into
    ``out``; ``cpu`` is the user + system time of the process and of every process it waited
    for (its forked run child, its workers), which a loaded machine disturbs far less than the
    wall time."""
    argv = [sys.executable, str(VARIANTS_PY), variant, c.script, *c.args, "--out", str(out)]
    with tempfile.TemporaryFile() as err:
        t0 = time.perf_counter()
        proc = subprocess.Popen(argv, cwd=ROOT, env=env, stdout=subprocess.DEVNULL, stderr=err)
        _, status, usage = os.wait4(proc.pid, 0)
        wall = time.perf_counter() - t0
        proc.returncode = os.waitstatus_to_exitcode(status)
        if proc.returncode != 0:
            err.seek(0)
            raise RuntimeError(f"{variant} {' '.join(argv)}: exit {proc.returncode}\n"
                               f"{err.read()[-3000:].decode(errors='replace')}")
    return wall, usage.ru_utime + usage.ru_stime


Times = dict[str, list[float]]


def compare(c: Comparison, repeat: int, tmp: Path, env: dict[str, str]) -> tuple[Times, Times]:
    """``(A, B)``, each ``{"wall": [...], "cpu": [...]}`` of ``repeat`` interleaved pairs after
    one warm-up of each."""
    a: Times = {"wall": [], "cpu": []}
    b: Times = {"wall": [], "cpu": []}
    for rep in range(-1, repeat):
        for variant, into in (("default", a), (c.variant, b)):
            wall, cpu = timed(c, variant, tmp / f"{c.name}-{variant}-{rep}", env)
            if rep >= 0:
                into["wall"].append(wall)
                into["cpu"].append(cpu)
    return a, b


def _cell(x: list[float]) -> str:
    return f"{statistics.median(x):.2f} ({min(x):.2f}-{max(x):.2f})"


def row(c: Comparison, a: Times, b: Times) -> str:
    """Markdown row: medians and ranges of wall and CPU time, ratios A/B of the medians."""
    ratio = {k: statistics.median(a[k]) / statistics.median(b[k]) for k in ("wall", "cpu")}
    return (f"| {c.name} | {c.what} | {_cell(a['wall'])} | {_cell(b['wall'])} | "
            f"{ratio['wall']:.2f} | {_cell(a['cpu'])} | {_cell(b['cpu'])} | {ratio['cpu']:.2f} "
            f"| {len(a['wall'])} |")


def main(argv: list[str] | None = None) -> int:
    """Run the comparisons, print (and with ``--out`` write) the table."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--repeat", type=int, default=5, help="interleaved pairs per comparison")
    p.add_argument("--only", default="", help="comma-separated comparison names")
    p.add_argument("--out", default="", help="also write the table to this file")
    args = p.parse_args(argv)
    chosen = [c for c in COMPARISONS if not args.only or c.name in args.only.split(",")]
    lines = ["| piece | comparison | wall A: as is, median (range) [s] | wall B: simpler way [s] "
             "| wall A/B | CPU A [s] | CPU B [s] | CPU A/B | pairs |",
             "|---|---|---|---|---|---|---|---|---|"]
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
