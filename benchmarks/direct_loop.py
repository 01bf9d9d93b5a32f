#!/usr/bin/env python3
"""What the direct engine's compiled loop buys, and what a lost run costs to judge.

Usage (from the repository root, after ``make fmus``)::

    python benchmarks/direct_loop.py [--repeat 5] [--seeds 3,4,14,18] [--records FILE]
                                     [--out build/bench/direct_loop.md]

1. **The loop** (cosim/engine/_direct_loop.pyx, cosim/README.md "The compiled direct loop"): per
   system (scenario I with ``augmented`` and with ``baseline``, scenario VI with
   ``augmented-sat``, 300 s = 30,000 macro steps of 0.01 s) the time of
   :func:`cosim.engine.schedule.run_loop` per macro step, in the compiled loop and in the Python
   loop (``cosim.engine.direct.COMPILED_LOOP``), the same compiled kernels in both; minimum and
   median over ``--repeat`` interleaved runs, their ratio, and the whole run (set-up and
   initialization included). Each pair is checked to give the same time series bit for bit.
2. **A lost run** (scenario VI, ``augmented``, the seeds given: lost runs of
   ``results/montecarlo``): the seconds of the authority test
   (:func:`cosim.study.authority.authority_record`) and of the judgment with its sensitivity
   (:func:`cosim.study.run_judgment.judgment_record`, as the campaign's reducer calls them),
   minimum over the repetitions, per seed and in total per lost run. ``--records FILE`` writes the
   records themselves (JSON), to compare two versions of the code: the numbers a campaign records
   must not change with the speed.

Times are wall-clock on whatever else the machine runs; the ratios are what to read.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from pathlib import Path
from typing import Any

from cosim.common.types import RunSpec
from cosim.engine import direct, schedule
from cosim.study.authority import authority_record
from cosim.study.run_judgment import judgment_record
from cosim.study.scenarios import load_scenarios

ROOT = Path(__file__).resolve().parent.parent
SSP = ROOT / "build" / "HypersonicL1.ssp"
SYSTEMS = (("I", "augmented"), ("I", "baseline"), ("VI", "augmented-sat"))


def spec_for(scenario: str, controller: str, seed: int = 1, t_end: float = 300.0) -> RunSpec:
    """The run of ``scenario`` with ``controller`` through the direct engine (the experiment
    file's step and envelope)."""
    book = load_scenarios()
    return RunSpec(ssp=str(SSP), scenario=scenario, controller=controller,
                   drop=book.controller(controller).drop,
                   start_values={**book.scenario(scenario).start_values,
                                 **book.controller(controller).start_values},
                   seed=seed, t_end=t_end, step=book.step, engine="direct",
                   envelope=book.envelope, label=f"{scenario}_{controller}")


def timed_run(spec: RunSpec, compiled: bool) -> tuple[float, float, float, Any]:
    """``(loop seconds, loop CPU seconds of the thread, whole-run seconds, result)`` of one
    direct run (the thread's CPU time does not count the time the loaded machine gave others)."""
    spent: list[float] = []
    cpu: list[float] = []
    inner = schedule.run_loop

    def run_loop(*args: Any, **kwargs: Any) -> Any:
        t0, c0 = time.perf_counter(), time.thread_time()
        try:
            return inner(*args, **kwargs)
        finally:
            spent.append(time.perf_counter() - t0)
            cpu.append(time.thread_time() - c0)

    saved = direct.COMPILED_LOOP
    direct.COMPILED_LOOP = compiled
    schedule.run_loop = run_loop  # type: ignore[assignment]
    try:
        t0 = time.perf_counter()
        result = direct.run(spec)
        whole = time.perf_counter() - t0
    finally:
        schedule.run_loop = inner  # type: ignore[assignment]
        direct.COMPILED_LOOP = saved
    return spent[0], cpu[0], whole, result


def loop_table(repeat: int) -> list[str]:
    """Markdown rows of part 1."""
    rows = ["| system | steps | compiled loop us/step (min, median; CPU min) | Python loop "
            "us/step (min, median; CPU min) | ratio (min) | whole run compiled / Python [s] |",
            "|---|---|---|---|---|---|"]
    for scenario, controller in SYSTEMS:
        spec = spec_for(scenario, controller)
        n = spec.n_steps()
        times: dict[bool, list[float]] = {True: [], False: []}
        cpus: dict[bool, list[float]] = {True: [], False: []}
        whole: dict[bool, list[float]] = {True: [], False: []}
        data: dict[bool, bytes] = {}
        for flag in (True, False):            # warm-up
            timed_run(spec, flag)
        for _ in range(repeat):
            for flag in (True, False):
                loop_s, cpu_s, whole_s, result = timed_run(spec, flag)
                times[flag].append(loop_s / n * 1e6)
                cpus[flag].append(cpu_s / n * 1e6)
                whole[flag].append(whole_s)
                data[flag] = result.data.tobytes()
        if data[True] != data[False]:
            raise SystemExit(f"{scenario} {controller}: the loops differ")
        c, p = times[True], times[False]
        rows.append(f"| {scenario}, {controller} | {n} | {min(c):.2f}, "
                    f"{statistics.median(c):.2f}; {min(cpus[True]):.2f} | {min(p):.2f}, "
                    f"{statistics.median(p):.2f}; {min(cpus[False]):.2f} | "
                    f"{min(p) / min(c):.1f} | {min(whole[True]):.3f} / "
                    f"{min(whole[False]):.3f} |")
    return rows


def loss_table(seeds: list[int], repeat: int) -> tuple[list[str], dict[str, Any]]:
    """Markdown rows of part 2 and the records by seed."""
    criterion = load_scenarios().criterion
    rows = ["| seed | status | authority [s] | judgment [s] | per lost run [s] | authority |",
            "|---|---|---|---|---|---|"]
    records: dict[str, Any] = {}
    totals = []
    for seed in seeds:
        result = direct.run(spec_for("VI", "augmented", seed))
        best_a = best_j = float("inf")
        for _ in range(repeat):
            t0 = time.perf_counter()
            a = authority_record(result) if result.status == "unstable" else {}
            t1 = time.perf_counter()
            j = judgment_record(result, criterion, with_sensitivity=True)
            t2 = time.perf_counter()
            best_a, best_j = min(best_a, t1 - t0), min(best_j, t2 - t1)
        records[str(seed)] = {"status": result.status, "authority": a, "judgment": j}
        totals.append(best_a + best_j)
        rows.append(f"| {seed} | {result.status} | {best_a:.3f} | {best_j:.3f} | "
                    f"{best_a + best_j:.3f} | {a.get('authority', '-')} |")
    rows.append(f"| mean | | | | {statistics.mean(totals):.3f} | |")
    return rows, records


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--seeds", default="3,4,14,18")
    parser.add_argument("--records", type=Path)
    parser.add_argument("--out", type=Path)
    parser.add_argument("--skip-loop", action="store_true", help="part 2 only")
    args = parser.parse_args(argv)
    seeds = [int(s) for s in args.seeds.split(",") if s]
    lines = ["# The direct engine's compiled loop and the cost of a lost run", ""]
    if not args.skip_loop:
        lines += ["## The loop (scenario I and VI, 300 s)", "", *loop_table(args.repeat), ""]
    rows, records = loss_table(seeds, args.repeat)
    lines += ["## A lost run (scenario VI, augmented): authority test and judgment", "",
              *rows, ""]
    text = "\n".join(lines)
    print(text)
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(text + "\n")
    if args.records:
        args.records.write_text(json.dumps(records, indent=1, sort_keys=True, default=str)
                                + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
