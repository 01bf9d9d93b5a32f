#!/usr/bin/env python3
"""What the compiled block kernels (hsvl1/kernels.py) buy in the direct engine, in process.

Usage (from the repository root, after ``make fmus``)::

    python benchmarks/block_kernels.py [--t-end 60] [--repeat 5] [--out build/bench/kernels.md]

For each system (scenario I with ``augmented``, scenario VI with ``augmented-sat``: every block in
its most expensive mode, and the delay system with a 0.05-s transport delay) the same run through
the direct engine, compiled kernels on and off (off: every block's Python reference; the vehicle's
RK4 stays compiled in both, as before the block kernels existed, so "off" is the previous state),
interleaved ``--repeat`` times after a warm-up of each:

* per block: the time of its ``do_step`` per macro step (the real
  :meth:`cosim.engine.direct.BlockDriver.stepper`, the block's ``do_step`` timed around; the timer
  adds the same to both), the minimum over the repetitions, and the ratio reference / kernel;
* the whole macro step: the wall time of an uninstrumented run per macro step, minimum and median,
  and its ratio;
* the FMI engine (``cosim.engine.fmi``, the kernels inside the FMUs: the ``kernels`` module of
  each FMU's bundled core switched like the host's), scenario I with ``augmented``: the macro
  step, kernels on and off.

Every pair of runs is checked to give the same time series bit for bit.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import platform
import re
import statistics
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from cosim.common.types import RunSpec
from cosim.engine import direct, fmi
from cosim.study.scenarios import load_scenarios
from hsvl1 import kernels

ROOT = Path(__file__).resolve().parent.parent
SSP = ROOT / "build" / "HypersonicL1.ssp"
SSP_DELAY = ROOT / "build" / "HypersonicL1Delay.ssp"
#: (label, ssp, scenario, controller, extra start values)
SYSTEMS: tuple[tuple[str, Path, str, str, dict[str, Any]], ...] = (
    ("scenario I, augmented", SSP, "I", "augmented", {}),
    ("scenario VI, augmented-sat", SSP, "VI", "augmented-sat", {}),
    ("scenario I, augmented, transport delay 0.02 s", SSP_DELAY, "I", "augmented",
     {"TransportDelay.delay": 0.02}),
)


def spec_for(ssp: Path, scenario: str, controller: str, t_end: float,
             extra: dict[str, Any]) -> RunSpec:
    """A :class:`RunSpec` of ``ssp`` (seed 1, the experiment file's step and envelope)."""
    book = load_scenarios()
    return RunSpec(ssp=str(ssp), scenario=scenario, controller=controller,
                   drop=book.controller(controller).drop,
                   start_values={**book.scenario(scenario).start_values, **extra}, seed=1,
                   t_end=t_end, step=book.step, engine="direct", envelope=book.envelope,
                   label=f"{scenario}_{controller}")


def with_kernels(flag: bool, fn: Callable[[], Any]) -> Any:
    """``fn()`` with the block kernels on or off for the blocks it builds (the host's and those
    of the FMUs loaded in this process: each FMU bundles the core under its own name)."""
    mods = [kernels] + [m for name, m in list(sys.modules.items())
                        if re.fullmatch(r"hsvl1_[0-9a-f]+\.kernels", name)]
    old = [m.ENABLED for m in mods]
    for m in mods:
        m.ENABLED = flag
    try:
        return fn()
    finally:
        for m, o in zip(mods, old, strict=True):
            m.ENABLED = o


def timed_blocks(spec: RunSpec) -> tuple[dict[str, float], Any]:
    """Seconds in each block's ``do_step`` during a direct run, and the run's result."""
    acc: dict[str, list[float]] = {}
    orig = direct.BlockDriver.stepper
    pc = time.perf_counter

    def stepper(self, src, sig, h):
        do = self.block.do_step
        a = acc.setdefault(self.name, [0.0])

        def timed(t: float, hh: float, x: Any) -> None:
            t0 = pc()
            do(t, hh, x)
            a[0] += pc() - t0
        self.block.do_step = timed
        return orig(self, src, sig, h)

    direct.BlockDriver.stepper = stepper  # type: ignore[method-assign]
    saved, direct.COMPILED_LOOP = direct.COMPILED_LOOP, False   # the steps that are timed
    try:
        res = direct.run(spec)
    finally:
        direct.BlockDriver.stepper = orig  # type: ignore[method-assign]
        direct.COMPILED_LOOP = saved
    return {k: v[0] for k, v in acc.items()}, res


def wall(spec: RunSpec, engine: Any = direct) -> tuple[float, Any]:
    """Wall time of one uninstrumented run (``engine.run``), and its result."""
    t0 = time.perf_counter()
    res = engine.run(spec)
    return time.perf_counter() - t0, res


def measure_fmi(spec: RunSpec, repeat: int) -> dict[bool, list[float]]:
    """Interleaved FMI runs of ``spec`` with the FMUs' kernels on and off: us per macro step."""
    wall(spec, fmi)                                             # warm-up: FMUs loaded
    walls: dict[bool, list[float]] = {True: [], False: []}
    for _ in range(repeat):
        data = {}
        for flag in (True, False):
            w, res = with_kernels(flag, lambda: wall(spec, fmi))
            walls[flag].append(w / (len(res.time) - 1) * 1e6)
            data[flag] = (res.status, res.data.tobytes())
        if data[True] != data[False]:
            raise RuntimeError(f"{spec.label}: FMI kernels and reference differ")
    return walls


def measure(spec: RunSpec, repeat: int) -> dict[str, Any]:
    """Interleaved kernel/reference runs of ``spec``: per-block and whole-step times."""
    for flag in (True, False):                                  # warm-up (imports, designs)
        with_kernels(flag, lambda: direct.run(spec))
    blocks: dict[bool, dict[str, list[float]]] = {True: {}, False: {}}
    walls: dict[bool, list[float]] = {True: [], False: []}
    for _ in range(repeat):
        data = {}
        for flag in (True, False):
            times, res = with_kernels(flag, lambda: timed_blocks(spec))
            n = len(res.time) - 1                               # macro steps taken
            for name, s in times.items():
                blocks[flag].setdefault(name, []).append(s / n * 1e6)
            w, res2 = with_kernels(flag, lambda: wall(spec))
            walls[flag].append(w / n * 1e6)
            if res.data.tobytes() != res2.data.tobytes():
                raise RuntimeError("an instrumented run differs from the plain one")
            data[flag] = (res.status, res.data.tobytes())
        if data[True] != data[False]:
            raise RuntimeError(f"{spec.label}: kernels and reference differ")
    return {"n": n, "status": data[True][0], "blocks": blocks, "walls": walls}


def report(results: list[tuple[str, dict[str, Any]]], t_end: float, repeat: int,
           load: tuple[float, float]) -> str:
    """The markdown tables."""
    lines = ["# Compiled block kernels in the direct engine", "",
             f"Measured by `benchmarks/block_kernels.py` on {platform.node()} "
             f"({os.cpu_count()} cores, Python {platform.python_version()}), "
             f"{time.strftime('%Y-%m-%d %H:%M')}; {t_end:g}-s runs, {repeat} interleaved "
             f"repetitions of each, minimum (per block) and minimum / median (whole step) in us "
             f"per macro step. Load average before/after: {load[0]:.2f} / {load[1]:.2f}. "
             "Reference: every block's Python step (the vehicle's RK4 compiled in both). "
             "Kernel and reference runs gave the same time series bit for bit.", ""]
    for label, r in results:
        b, w = r["blocks"], r["walls"]
        lines += [f"## {label} ({r['n']} macro steps, {r['status']})", "",
                  "| block | reference [us] | kernel [us] | reference / kernel |",
                  "|---|---|---|---|"]
        tot_r = tot_k = 0.0
        for name in b[False]:
            ref, ker = min(b[False][name]), min(b[True][name])
            tot_r += ref
            tot_k += ker
            lines.append(f"| {name} | {ref:.2f} | {ker:.2f} | {ref / ker:.2f} |")
        lines.append(f"| **all blocks** | {tot_r:.2f} | {tot_k:.2f} | {tot_r / tot_k:.2f} |")
        wr, wk = w[False], w[True]
        lines += ["", f"Whole direct macro step: reference {min(wr):.2f} (median "
                  f"{statistics.median(wr):.2f}) us, kernels {min(wk):.2f} (median "
                  f"{statistics.median(wk):.2f}) us: ratio {min(wr) / min(wk):.2f} (medians "
                  f"{statistics.median(wr) / statistics.median(wk):.2f}).", ""]
    return "\n".join(lines)


def fmi_report(walls: dict[bool, list[float]]) -> str:
    """The FMI engine's line."""
    wr, wk = walls[False], walls[True]
    return ("## FMI engine, scenario I, augmented (kernels inside the FMUs)\n\n"
            f"Macro step: reference {min(wr):.2f} (median {statistics.median(wr):.2f}) us, "
            f"kernels {min(wk):.2f} (median {statistics.median(wk):.2f}) us: ratio "
            f"{min(wr) / min(wk):.2f} (medians {statistics.median(wr) / statistics.median(wk):.2f})"
            "; the same time series bit for bit.\n")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--t-end", type=float, default=60.0)
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--out", type=Path, default=ROOT / "build" / "bench" / "kernels.md")
    args = parser.parse_args(argv)
    if any(kernels.load(m) is None for m in ("_baseline_kernel", "_l1_kernel",
                                             "_reference_kernel", "_delay_kernel",
                                             "_processes_kernel")):
        print("block kernels not built (make venv)", file=sys.stderr)
        return 1
    load0 = os.getloadavg()[0]
    results = []
    for label, ssp, scenario, controller, extra in SYSTEMS:
        print(f"[kernels] {label}", file=sys.stderr, flush=True)
        results.append((label, measure(spec_for(ssp, scenario, controller, args.t_end, extra),
                                       args.repeat)))
    print("[kernels] FMI engine", file=sys.stderr, flush=True)
    fmi_spec = spec_for(SSP, "I", "augmented", args.t_end, {})
    fmi_walls = measure_fmi(dataclasses.replace(fmi_spec, engine="fmi"), args.repeat)
    text = report(results, args.t_end, args.repeat, (load0, os.getloadavg()[0]))
    text += "\n" + fmi_report(fmi_walls)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(text + "\n")
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
