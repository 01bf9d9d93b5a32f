"""The speed targets of statistics campaigns (docs/benchmarks.md, "Speed targets"), measured side
by side in one run by ``benchmarks/run_benchmarks.py`` (``make bench``).

What this module measures, each as whole processes started from the repository root:

* :func:`vi_campaign`: the scenario VI campaign ``cosim/run.py campaign --seeds N --scenarios VI
  --controllers augmented --engine direct --workers 2 --no-plots`` (300 s runs, metrics only, the
  authority test of every lost run included, as a user's campaign does), with the memory of its
  whole process tree sampled while it runs (:func:`sampled_tree_rss`), so that "memory flat in
  the number of runs" is a reading, not a claim: the proportional set size (PSS: each page
  shared by k processes counted 1/k in each, so the tree's pages are counted once), beside the
  plain sum of the processes' RSS (which counts every page a forked child shares with the batch
  once more per child);
* :func:`ssp_runner_pair`: the same 60-s Jacobi system (the SSP's own start values, scenario I)
  through FMPy's SSP runner (``fmpy.ssp.simulation.simulate_ssp``) and through the project's FMI
  master (:func:`cosim.engine.dispatch.run_one`), fresh processes interleaved, medians and ratio.

The in-process direct run, the FMI whole process and the FMI campaign are measured by
``run_benchmarks.py`` itself (they were there before); :func:`target_rows` turns all readings into
the rows of the report's target table.
"""

from __future__ import annotations

import csv
import math
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import psutil

ROOT = Path(__file__).resolve().parent.parent
RUN_PY = ROOT / "cosim" / "run.py"
SSP = ROOT / "build" / "HypersonicL1.ssp"

#: The targets (docs/benchmarks.md, "Speed targets"); each row of the report names its source.
DIRECT_IN_PROCESS_MAX_S = 0.05        # scenario I, 300 s, direct engine in process (6,000 x)
CAMPAIGN_RUNS = 10_000                # scenario VI, augmented, 300 s each
CAMPAIGN_MAX_S = 600.0                # ... in at most 10 minutes whole process on 2 cores
FMI_WHOLE_PROCESS_MAX_S = 1.0         # scenario I, 300 s, FMI engine, whole process (300 x)
FMI_CAMPAIGN_MIN_SIM_PER_WALL = 1000.0
#: "memory flat": the median tree PSS of the last quarter of the campaign at most this many
#: times the median of its second quarter (the first quarter holds the cluster's start-up)
MEMORY_FLAT_RATIO = 1.10


@dataclass(frozen=True)
class CampaignReading:
    """One whole-process scenario VI campaign."""

    runs: int
    wall_s: float
    lost: int
    rss_second_quarter_mb: float
    rss_last_quarter_mb: float
    rss_peak_mb: float
    #: The same three of the summed RSS (see the module docstring).
    rss_sum_second_quarter_mb: float = math.nan
    rss_sum_last_quarter_mb: float = math.nan
    rss_sum_peak_mb: float = math.nan

    @property
    def sim_per_wall(self) -> float:
        """Simulated seconds per wall second (300-s runs)."""
        return self.runs * 300.0 / self.wall_s

    @property
    def memory_ratio(self) -> float:
        """Median tree PSS of the last quarter over that of the second quarter."""
        return self.rss_last_quarter_mb / self.rss_second_quarter_mb


def tree_rss(proc: psutil.Process) -> tuple[int, int]:
    """``(PSS, summed RSS)`` in bytes of ``proc`` and all its descendants (0 for those already
    gone; RSS where the system gives no PSS)."""
    pss = rss = 0
    for p in (proc, *proc.children(recursive=True)):
        try:
            full = p.memory_full_info()
        except psutil.Error:
            continue
        rss += full.rss
        pss += getattr(full, "pss", full.rss)
    return pss, rss


def sampled_tree_rss(argv: Sequence[str], timeout: float, interval: float = 0.5
                     ) -> tuple[float, list[tuple[float, int]], str]:
    """Run ``argv`` from the repository root, sampling :func:`tree_rss` every ``interval`` s.

    Returns
    -------
    wall : float
        Wall time of the process [s].
    samples : list of (float, int)
        ``(seconds since start, resident bytes of the tree)``.
    stderr_tail : str
        The last 3000 characters of its standard error.

    Raises
    ------
    RuntimeError
        When the process fails or exceeds ``timeout``.
    """
    with tempfile.TemporaryFile() as err:
        t0 = time.perf_counter()
        proc = subprocess.Popen(list(argv), cwd=ROOT, stdout=subprocess.DEVNULL, stderr=err)
        ps = psutil.Process(proc.pid)
        samples: list[tuple[float, tuple[int, int]]] = []
        while proc.poll() is None:
            now = time.perf_counter() - t0
            if now > timeout:
                proc.kill()
                proc.wait()
                raise RuntimeError(f"{argv[2:]} exceeded {timeout:g} s")
            samples.append((now, tree_rss(ps)))
            try:
                proc.wait(timeout=interval)
            except subprocess.TimeoutExpired:
                pass
        wall = time.perf_counter() - t0
        err.seek(0)
        tail = err.read().decode(errors="replace")[-3000:]
    if proc.returncode not in (0, 1):  # 1: some runs lost or failed is still a campaign
        raise RuntimeError(f"{argv[2:]} failed (exit {proc.returncode}):\n{tail}")
    return wall, samples, tail


def _quarter_median(samples: list[tuple[float, tuple[int, int]]], wall: float, q: int,
                    which: int = 0) -> float:
    """Median [MB] of the samples in quarter ``q`` (1..4) of the wall time (``which``: 0 the
    tree's PSS, 1 its summed RSS)."""
    lo, hi = (q - 1) * wall / 4.0, q * wall / 4.0
    values = [m[which] for t, m in samples if lo <= t < hi] or [samples[-1][1][which]]
    return statistics.median(values) / 2**20


def campaign_command(runs: int, out: Path) -> list[str]:
    """The scenario VI campaign of ``runs`` seeds, augmented, direct engine, 2 workers."""
    return [sys.executable, str(RUN_PY), "campaign", "--seeds", str(runs), "--scenarios", "VI",
            "--controllers", "augmented", "--engine", "direct", "--workers", "2", "--no-plots",
            "--out", str(out)]


def vi_campaign(runs: int, timeout: float = 4 * 3600.0) -> CampaignReading:
    """Time the scenario VI campaign of ``runs`` seeds as one whole process (see module doc)."""
    with tempfile.TemporaryDirectory(prefix="hsvl1-bench-vi-") as tmp:
        out = Path(tmp) / "out"
        wall, samples, _ = sampled_tree_rss(campaign_command(runs, out), timeout)
        with (out / "montecarlo" / "runs.csv").open(newline="") as fh:
            rows = list(csv.DictReader(fh))
    if len(rows) != runs:
        raise RuntimeError(f"the campaign wrote {len(rows)} rows of runs.csv, expected {runs}")
    lost = sum(1 for r in rows if r.get("verdict", r.get("status")) not in ("holds", "ok"))
    return CampaignReading(runs, wall, lost, _quarter_median(samples, wall, 2),
                           _quarter_median(samples, wall, 4),
                           max(m[0] for _, m in samples) / 2**20,
                           _quarter_median(samples, wall, 2, 1),
                           _quarter_median(samples, wall, 4, 1),
                           max(m[1] for _, m in samples) / 2**20)


_FMPY_SSP = """
import sys
from fmpy.ssp.simulation import simulate_ssp
res = simulate_ssp(sys.argv[1], start_time=0.0, stop_time=60.0, step_size=0.01)
assert len(res) >= 6000, len(res)
"""

_MASTER_SSP = """
import sys
from cosim.common.types import RunSpec
from cosim.engine.dispatch import run_one
res = run_one(RunSpec(ssp=sys.argv[1], scenario="I", controller="augmented", t_end=60.0,
                      scheme="jacobi", engine="fmi", label="ssp-pair"))
assert res.status == "ok", (res.status, res.message)
"""


def ssp_runner_pair(repeat: int) -> dict[str, list[float]]:
    """Whole-process wall times of the 60-s Jacobi system, ``{"fmpy-ssp": [...], "master":
    [...]}``, ``repeat`` of each, interleaved. Both read the SSP's own start values (no scenario
    overrides), so both run the same system."""
    walls: dict[str, list[float]] = {"fmpy-ssp": [], "master": []}
    for _ in range(repeat):
        for name, code in (("fmpy-ssp", _FMPY_SSP), ("master", _MASTER_SSP)):
            t0 = time.perf_counter()
            proc = subprocess.run([sys.executable, "-c", code, str(SSP)], cwd=ROOT,
                                  capture_output=True, text=True, timeout=900)
            if proc.returncode != 0:
                raise RuntimeError(f"{name} failed:\n{proc.stderr[-3000:]}")
            walls[name].append(time.perf_counter() - t0)
    return walls


def _ok(flag: bool) -> str:
    return "**PASS**" if flag else "**FAIL**"


def target_rows(direct_in_process_s: float, fmi_whole_process_s: float,
                fmi_campaign_sim_per_wall: float | None, campaign: CampaignReading | None,
                ssp_pair: dict[str, list[float]], floor_us_per_step: float,
                direct_us_per_step: float, loop_kind: str) -> list[str]:
    """The rows of the speed-target table (markdown), each with measured, required, result."""
    rows = ["| target | measured | required | result |", "|---|---|---|---|",
            f"| direct engine in process, scenario I 300 s ({loop_kind}) | "
            f"{direct_in_process_s:.3f} s ({300.0 / direct_in_process_s:,.0f} x real time) | "
            f"<= {DIRECT_IN_PROCESS_MAX_S:g} s (6,000 x) | "
            f"{_ok(direct_in_process_s <= DIRECT_IN_PROCESS_MAX_S)} |"]
    if campaign is not None:
        ok = (campaign.runs >= CAMPAIGN_RUNS and campaign.wall_s <= CAMPAIGN_MAX_S
              and campaign.memory_ratio <= MEMORY_FLAT_RATIO)
        rows.append(
            f"| scenario VI campaign, augmented, {campaign.runs:,} runs of 300 s, direct, 2 "
            f"workers, whole process ({campaign.lost} lost, each with its authority test) | "
            f"{campaign.wall_s:.0f} s ({campaign.sim_per_wall:,.0f} simulated s per wall s); "
            f"memory (tree PSS) {campaign.rss_second_quarter_mb:.0f} MB (2nd quarter) -> "
            f"{campaign.rss_last_quarter_mb:.0f} MB (last quarter), peak "
            f"{campaign.rss_peak_mb:.0f} MB (summed RSS {campaign.rss_sum_second_quarter_mb:.0f} "
            f"-> {campaign.rss_sum_last_quarter_mb:.0f}, peak {campaign.rss_sum_peak_mb:.0f} MB) | "
            f"{CAMPAIGN_RUNS:,} runs in <= {CAMPAIGN_MAX_S:g} s, "
            f"memory ratio <= {MEMORY_FLAT_RATIO:g} | {_ok(ok)} |")
    rows.append(f"| FMI engine, whole process, scenario I 300 s (median) | "
                f"{fmi_whole_process_s:.2f} s ({300.0 / fmi_whole_process_s:.0f} x) | <= "
                f"{FMI_WHOLE_PROCESS_MAX_S:g} s (300 x) | "
                f"{_ok(fmi_whole_process_s <= FMI_WHOLE_PROCESS_MAX_S)} |")
    if fmi_campaign_sim_per_wall is not None:
        rows.append(f"| FMI campaign, 2 workers, whole process | "
                    f"{fmi_campaign_sim_per_wall:,.0f} simulated s per wall s | >= "
                    f"{FMI_CAMPAIGN_MIN_SIM_PER_WALL:,.0f} | "
                    f"{_ok(fmi_campaign_sim_per_wall >= FMI_CAMPAIGN_MIN_SIM_PER_WALL)} |")
    f_ssp, m_ssp = (statistics.median(ssp_pair[k]) for k in ("fmpy-ssp", "master"))
    rows += [f"| 60-s Jacobi system, `fmpy.ssp.simulation.simulate_ssp` / project FMI master, "
             f"whole processes (medians of {len(ssp_pair['master'])}) | {f_ssp:.2f} s / "
             f"{m_ssp:.2f} s = **{f_ssp / m_ssp:.2f}** | a ratio (reported) | - |",
             f"| floor: six do-nothing FMUs, per macro step / the direct loop per macro step | "
             f"{floor_us_per_step:.1f} us / {direct_us_per_step:.2f} us | reported | - |"]
    # What the floor leaves the two FMI targets: PythonFMU's own cost per call, with units that
    # compute nothing, for the 30,000 macro steps of a 300-s run (docs/benchmarks.md, "Speed
    # targets").
    floor_run_s = floor_us_per_step * 1e-6 * 30_000
    rows.append(f"| FMI bounds at the floor: a 300-s run's stepping alone / 2 workers stepping "
                f"nothing but the floor | {floor_run_s:.2f} s (of the 1-s target) / "
                f"{2 * 300.0 / floor_run_s:,.0f} simulated s per wall s (of the "
                f"{FMI_CAMPAIGN_MIN_SIM_PER_WALL:,.0f} required) | reported | - |")
    return rows
