"""Speed as a user feels it: whole processes of ``cosim/run.py``, timed from outside.

Three measurements, used by ``benchmarks/run_benchmarks.py`` (full run and ``--smoke``):

* :func:`cli_runs`: wall time of ``python cosim/run.py --scenarios I --controllers augmented
  --no-plots`` (time series written) as a fresh process, FMI and ``--engine direct`` interleaved;
  real-time factor = horizon / wall.
* :func:`campaign_runs`: wall time of the Monte-Carlo campaign ``cosim/run.py --monte-carlo N
  --scenarios II,III,IV,VI --controllers baseline,augmented --workers 2`` as a fresh process
  (cluster start and box plots included), FMI and direct.
* :func:`phases`: where the time of the single run goes, measured in a fresh process that does
  the run's steps one by one through the same functions the command calls (interpreter start,
  imports, planning, initialization, stepping, logging, writing, fork and result transfer).
"""

from __future__ import annotations

import json
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
RUN_PY = ROOT / "cosim" / "run.py"
#: The scenarios of the committed Monte-Carlo campaign (those with a seeded process).
CAMPAIGN_SCENARIOS = "II,III,IV,VI"


def _timed_process(argv: Sequence[str], what: str, timeout: float) -> float:
    """Wall time of one fresh process ``argv`` (from the repository root); raises with its
    stderr if it fails."""
    t0 = time.perf_counter()
    proc = subprocess.run(list(argv), cwd=ROOT, capture_output=True, text=True, timeout=timeout)
    wall = time.perf_counter() - t0
    if proc.returncode != 0:
        raise RuntimeError(f"{what} failed (exit {proc.returncode}):\n{proc.stderr[-3000:]}")
    return wall


def cli_command(engine: str, out: Path, t_end: float | None = None) -> list[str]:
    """``cosim/run.py --scenarios I --controllers augmented --no-plots`` for ``engine``."""
    argv = [sys.executable, str(RUN_PY), "--scenarios", "I", "--controllers", "augmented",
            "--no-plots", "--out", str(out)]
    if engine != "fmi":
        argv += ["--engine", engine]
    if t_end is not None:
        argv += ["--t-end", repr(t_end)]
    return argv


def cli_runs(repeat: int, t_end: float | None = None) -> dict[str, list[float]]:
    """Whole-process wall times of the single scenario-I run, ``{"fmi": [...], "direct": [...]}``,
    ``repeat`` of each, interleaved (a slow drift of the machine hits both alike)."""
    walls: dict[str, list[float]] = {"fmi": [], "direct": []}
    with tempfile.TemporaryDirectory(prefix="hsvl1-bench-cli-") as tmp:
        for rep in range(repeat):
            for engine in ("fmi", "direct"):
                out = Path(tmp) / f"{engine}{rep}"
                walls[engine].append(_timed_process(cli_command(engine, out, t_end),
                                                    f"cosim/run.py ({engine})", 600))
    return walls


def campaign_command(engine: str, out: Path, seeds: int, t_end: float | None = None
                     ) -> list[str]:
    """The Monte-Carlo campaign command (2 workers, box plots drawn as a user gets them)."""
    argv = [sys.executable, str(RUN_PY), "--monte-carlo", str(seeds), "--scenarios",
            CAMPAIGN_SCENARIOS, "--controllers", "baseline,augmented", "--workers", "2",
            "--out", str(out)]
    if engine != "fmi":
        argv += ["--engine", engine]
    if t_end is not None:
        argv += ["--t-end", repr(t_end)]
    return argv


def campaign_runs(seeds: int, t_end: float | None = None,
                  engines: Sequence[str] = ("fmi", "direct")) -> dict[str, float]:
    """Whole-process wall time of the campaign for each engine, ``{engine: seconds}``."""
    walls = {}
    with tempfile.TemporaryDirectory(prefix="hsvl1-bench-mc-") as tmp:
        for engine in engines:
            walls[engine] = _timed_process(campaign_command(engine, Path(tmp) / engine, seeds,
                                                            t_end),
                                           f"campaign ({engine})", 3600)
    return walls


#: Run in a fresh interpreter by :func:`phases`: the single run of ``cosim/run.py`` taken apart.
#: Each phase calls what the command calls (cosim.run.plan, cosim.runner.isolation.run_isolated's
#: fork is replaced by an in-process run plus the pickle round trip it costs, cosim.study.results_io
#: writers).
_PHASES_CODE = r"""
import time
t_start = time.perf_counter()
import json, pickle, sys, tempfile
from dataclasses import replace
from pathlib import Path
import numpy as np
import cosim.run
from cosim.engine import fmi, direct
from cosim.study import command, results_io, report
t_imports = time.perf_counter()
args = command.command_line().parser().parse_args(
    ["run", "--scenarios", "I", "--controllers", "augmented", "--no-plots", "--out", sys.argv[2],
     "--engine", sys.argv[1]] + sys.argv[3:])
specs, options = command.plan(args)
spec = specs[0]
eng = direct if spec.engine == "direct" else fmi
t_plan = time.perf_counter()
eng.run(replace(spec, t_end=spec.step))          # FMU loading, instantiation, trim, designs
t_init = time.perf_counter()
inits = []
for _ in range(3):                               # the per-run part of that (reset + init)
    t0 = time.perf_counter()
    eng.run(replace(spec, t_end=spec.step))
    inits.append(time.perf_counter() - t0)
t_init2 = time.perf_counter()
res = eng.run(spec)
t_run = time.perf_counter()
blob = pickle.dumps(res, protocol=pickle.HIGHEST_PROTOCOL)
pickle.loads(blob)
t_pickle = time.perf_counter()
out = Path(sys.argv[2])
results_io.write_timeseries(out, res)
t_ts = time.perf_counter()
results_io.write_metrics(out, [res])
results_io.write_metadata(out, [res], {"options": options})
report.write_report(out)
t_tables = time.perf_counter()
# logging: the loop's per-step copies of the signal vector into the preallocated array
n, L = res.data.shape[0] - 1, res.data.shape[1]
sig = np.ones(L + 8)
data = np.zeros((n + 1, L))
S = L // 2
t0 = time.perf_counter()
for k in range(n):
    data[k, :S] = sig[:S]
    data[k + 1, S:L] = sig[S:L]
t_log = time.perf_counter() - t0
t0 = time.perf_counter()
for k in range(n):
    pass
t_log -= time.perf_counter() - t0
per_run_init = min(inits)
print(json.dumps({"imports": t_imports - t_start, "plan": t_plan - t_imports,
                  "first_init": t_init - t_plan, "per_run_init": per_run_init,
                  "run": t_run - t_init2,
                  "stepping": t_run - t_init2 - per_run_init - max(0.0, t_log),
                  "logging": max(0.0, t_log), "transfer": t_pickle - t_run,
                  "timeseries": t_ts - t_pickle,
                  "tables": t_tables - t_ts, "rows": n + 1, "status": res.status}))
"""


def phases(engine: str, t_end: float | None = None) -> dict[str, float]:
    """Where the time of one whole ``cosim/run.py`` scenario-I run goes, in seconds.

    Returns
    -------
    dict
        ``interpreter`` (``python -c pass``), ``imports`` (``import cosim.run`` and the writers),
        ``plan`` (options, scenario file, SSP and model descriptions), ``first_init`` (first run of
        one step: FMU binaries loaded, the units' own imports, instantiation, trim, designs),
        ``stepping`` (the run less its per-run set-up, the fastest of three one-step runs,
        and less logging; noisy on short horizons), ``logging`` (the per-step copies into the
        preallocated array), ``transfer`` (pickling the result, what the fork's pipe carries),
        ``timeseries`` (CSV formatting and the atomic write) and ``tables`` (metrics, metadata,
        README).
    """
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-c", "pass"], check=True)
    interpreter = time.perf_counter() - t0
    with tempfile.TemporaryDirectory(prefix="hsvl1-bench-phases-") as tmp:
        argv = [sys.executable, "-c", _PHASES_CODE, engine, tmp]
        if t_end is not None:
            argv += ["--t-end", repr(t_end)]
        proc = subprocess.run(argv, cwd=ROOT, capture_output=True, text=True, timeout=600)
    if proc.returncode != 0:
        raise RuntimeError(f"phases ({engine}) failed:\n{proc.stderr[-3000:]}")
    out: dict[str, Any] = json.loads(proc.stdout.strip().splitlines()[-1])
    if out["status"] != "ok":
        raise RuntimeError(f"phases ({engine}): the run ended {out['status']}")
    out["interpreter"] = interpreter
    return out


#: Rows of the phase table: (key, label).
PHASE_ROWS = (
    ("interpreter", "interpreter start (`python -c pass`)"),
    ("imports", "imports (`cosim.run`, numpy, fmpy, writers)"),
    ("plan", "planning (options, scenarios.toml, SSP, model descriptions)"),
    ("first_init", "initialization (FMU binaries, the units' imports, instantiation, trim and "
                   "designs, their solver results from `hsvl1/data/solver_cache.toml`)"),
    ("stepping", "stepping (the loop, less logging)"),
    ("logging", "logging (per-step copies into the preallocated array)"),
    ("transfer", "result transfer (pickle, as the fork's pipe carries it)"),
    ("timeseries", "writing the time series (CSV text, atomic write)"),
    ("tables", "writing metrics, metadata, README"),
)


def phase_table(by_engine: dict[str, dict[str, float]], whole: dict[str, float]) -> list[str]:
    """Markdown rows: one line per phase, one column per engine, then the sum and the whole
    process measured from outside (``whole``: median wall per engine)."""
    engines = list(by_engine)
    lines = ["| phase | " + " | ".join(f"{e} [s]" for e in engines) + " |",
             "|---|" + "---|" * len(engines)]
    for key, label in PHASE_ROWS:
        lines.append(f"| {label} | " + " | ".join(f"{by_engine[e][key]:.3f}" for e in engines)
                     + " |")
    sums = {e: sum(by_engine[e][k] for k, _ in PHASE_ROWS) for e in engines}
    lines.append("| **sum of the phases** | " + " | ".join(f"{sums[e]:.3f}" for e in engines)
                 + " |")
    lines.append("| whole process, measured from outside (median) | "
                 + " | ".join(f"{whole.get(e, float('nan')):.3f}" for e in engines) + " |")
    return lines


def median_spread(values: Sequence[float]) -> tuple[float, float, float]:
    """``(median, min, max)`` of ``values``."""
    return statistics.median(values), min(values), max(values)
