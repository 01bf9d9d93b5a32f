"""Tracking metrics of the paper's eq. 28, the run's verdict and control activity, and the metric
tables (docs/spec.md, section 6).

``E_Linf = max_t |psi - psi_ref|`` and ``E_L2 = sqrt(integral (psi - psi_ref)^2 dt)`` over the run,
for ``psi = V`` [ft/s] and ``psi = gamma`` [deg]. The integral is the trapezoidal rule on the logged
samples ``t_k = k h``. For an unstable run the metrics cover the time up to the stop.

Beside them, every row carries the run's loss-of-control verdict (:mod:`cosim.study.judgment`) and
the time it was decided, and six more rows per run give its control activity
(:data:`ACTIVITY_ROWS`; for a run that does not hold, up to its verdict).
"""

from __future__ import annotations

import csv
import io
import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from cosim.common.types import RunResult

VARIABLES = (("V", "V_ref", 1.0, "ft/s"), ("gamma", "gamma_ref", 180.0 / math.pi, "deg"))
METRICS = ("Linf", "L2")
CSV_COLUMNS = ("scenario", "controller", "variable", "metric", "value", "status", "t_unstable",
               "verdict", "t_verdict")
#: Control-activity rows of ``metrics.csv``: (variable, metric, unit, key of
#: :func:`cosim.study.judgment.control_activity`).
ACTIVITY_ROWS = (("delta_e_c", "limit_fraction", "-", "delta_e_limit_fraction"),
                 ("Phi_c", "limit_fraction", "-", "Phi_limit_fraction"),
                 ("delta_e_c", "peak_over_limit", "deg", "delta_e_c_peak_over_deg"),
                 ("Phi_c", "peak_over_limit", "-", "Phi_c_peak_over"),
                 ("delta_e", "rate_rms", "deg/s", "delta_e_rate_rms_deg_s"),
                 ("q", "oscillation_index", "deg/s", "q_oscillation_deg_s"))
SCENARIO_ORDER = ("I", "II", "III", "IV", "V", "VI")
#: The paper's two controller configurations (Tables 4-5 have their values).
PAPER_CONTROLLERS = ("baseline", "augmented")


def e_linf(error: np.ndarray) -> float:
    """``max |e|`` (NaN samples ignored; NaN if there are none)."""
    e = np.abs(np.asarray(error, dtype=float))
    e = e[np.isfinite(e)]
    return float(e.max()) if e.size else math.nan


def e_l2(time: np.ndarray, error: np.ndarray) -> float:
    """``sqrt(integral e^2 dt)`` by the trapezoidal rule over the finite samples."""
    t = np.asarray(time, dtype=float)
    e = np.asarray(error, dtype=float)
    ok = np.isfinite(e)
    if ok.sum() < 2:
        return 0.0 if ok.sum() == 1 else math.nan
    t, e2 = t[ok], e[ok] ** 2
    return float(math.sqrt(float(np.sum(0.5 * (e2[1:] + e2[:-1]) * np.diff(t)))))


@dataclass(frozen=True)
class MetricRow:
    """One line of ``metrics.csv``."""

    scenario: str
    controller: str
    variable: str
    metric: str
    value: float
    status: str
    t_unstable: float | None
    verdict: str = ""
    t_verdict: float | None = None


#: Metric columns of a Monte-Carlo ``runs.csv`` and of :func:`reduce_result` (variable, metric).
METRIC_COLUMNS: tuple[tuple[str, str], ...] = (("V", "Linf"), ("V", "L2"), ("gamma", "Linf"),
                                               ("gamma", "L2"))


def _judgment(result: RunResult) -> dict[str, Any]:
    if result.info.get("judgment"):
        return dict(result.info["judgment"])
    from cosim.study.run_judgment import judgment_record  # the vehicle's limits: hsvl1
    from cosim.study.scenarios import load_scenarios

    return judgment_record(result, load_scenarios().criterion)


def run_metrics(result: RunResult, *, activity: bool = True) -> list[MetricRow]:
    """The four metric rows of one run, each with its verdict, then (``activity``) its
    :data:`ACTIVITY_ROWS`; none for a run that failed with an error."""
    if result.status not in ("ok", "unstable") or result.data.shape[0] == 0:
        return []
    judged = _judgment(result)
    verdict, t_verdict = str(judged.get("verdict", "")), judged.get("t_verdict")
    s = result.spec
    rows = []
    for var, ref, scale, _unit in VARIABLES:
        err = (result.signal(var) - result.signal(ref)) * scale
        for metric, value in (("Linf", e_linf(err)), ("L2", e_l2(result.time, err))):
            rows.append(MetricRow(s.scenario, s.controller, var, metric, value, result.status,
                                  result.t_unstable, verdict, t_verdict))
    if activity:
        values = judged.get("activity") or {}
        rows += [MetricRow(s.scenario, s.controller, var, metric,
                           float(values.get(key, math.nan)), result.status, result.t_unstable,
                           verdict, t_verdict)
                 for var, metric, _unit, key in ACTIVITY_ROWS]
    return rows


def reduce_result(result: RunResult) -> RunResult:
    """The result without time series, its metrics in ``info["metrics"]`` (run in the worker).

    ``info["metrics"]`` maps ``"V_Linf"``, ``"V_L2"``, ``"gamma_Linf"``, ``"gamma_L2"`` to the
    values (NaN for a failed run).
    """
    values = {f"{v}_{m}": math.nan for v, m in METRIC_COLUMNS}
    for row in run_metrics(result, activity=False):
        values[f"{row.variable}_{row.metric}"] = row.value
    info = dict(result.info)
    info["metrics"] = values
    return RunResult(result.spec, result.status, result.t_unstable, result.message,
                     calculated=result.calculated, info=info,
                     fmu_messages=result.fmu_messages[:20])


_ROW_ORDER = ([(v[0], m) for v in VARIABLES for m in METRICS]
              + [(v, m) for v, m, _u, _k in ACTIVITY_ROWS])


def _sort_key(row: MetricRow) -> tuple[Any, ...]:
    s = SCENARIO_ORDER.index(row.scenario) if row.scenario in SCENARIO_ORDER else 99
    return (s, row.scenario, row.controller != "baseline", row.controller,
            _ROW_ORDER.index((row.variable, row.metric)))


def metrics_csv(rows: Iterable[MetricRow]) -> str:
    """``metrics.csv`` text: ``scenario,controller,variable,metric,value,status,t_unstable,
    verdict,t_verdict``."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(CSV_COLUMNS)
    for r in sorted(rows, key=_sort_key):
        w.writerow([r.scenario, r.controller, r.variable, r.metric, repr(float(r.value)), r.status,
                    "" if r.t_unstable is None else f"{r.t_unstable:.2f}", r.verdict,
                    "" if r.t_verdict is None else f"{r.t_verdict:.2f}"])
    return buf.getvalue()


def _fmt(x: float) -> str:
    return "n/a" if x is None or not math.isfinite(x) else f"{x:.3g}"


def _paper(paper: Mapping[str, Any], metric: str, controller: str, scen: str, var: str) -> str:
    try:
        v = paper[metric][controller][scen][var]
    except (KeyError, TypeError):
        return "-"
    return v if isinstance(v, str) else f"{v:.3g}"


def metrics_markdown(rows: Sequence[MetricRow], paper: Mapping[str, Any] | None = None,
                     failures: Mapping[str, str] | None = None) -> str:
    """``metrics.md``: Tables 4 (E_Linf) and 5 (E_L2) with our values beside the paper's.

    Parameters
    ----------
    rows : sequence of MetricRow
    paper : mapping, optional
        The paper's tables as returned by ``hsvl1.parameters.load_paper_results()``.
    failures : mapping, optional
        ``{"<scenario>_<controller>": message}`` of runs that failed with an error.
    """
    paper = paper or {}
    by = {(r.scenario, r.controller, r.variable, r.metric): r for r in rows}
    scenarios = sorted({r.scenario for r in rows} | {k.split("_")[0] for k in (failures or {})},
                       key=lambda s: (SCENARIO_ORDER.index(s) if s in SCENARIO_ORDER else 99, s))
    units = {v: u for v, _r, _s, u in VARIABLES}
    out = ["# Tracking metrics (paper eq. 28)", "",
           "E_Linf = max |psi - psi_ref| and E_L2 = sqrt(integral (psi - psi_ref)^2 dt) over the "
           "run; V in ft/s, gamma in deg. 'ours' is this project's co-simulation, 'paper' the "
           "seed's Tables 4 and 5 ('unstable' where the paper records '/'). For a run that went "
           "unstable the value covers the time up to the stop.", ""]
    titles = {"Linf": "Table 4 - E_Linf", "L2": "Table 5 - E_L2"}
    # configurations beyond the paper's two (e.g. augmented-sat): one more column each
    extra = sorted({r.controller for r in rows} - set(PAPER_CONTROLLERS))
    if extra:
        out += ["Columns marked *beyond the paper* are configurations the paper does not have "
                "(`cosim/study/scenarios.toml`); the paper's values stand beside its two.", ""]
    for metric in METRICS:
        out += [f"## {titles[metric]}", "",
                "| Scenario | Variable | Baseline (ours) | Baseline (paper) | Augmented (ours) "
                "| Augmented (paper) |" + "".join(f" {c} (ours, *beyond the paper*) |"
                                                 for c in extra),
                "|---|---|---|---|---|---|" + "---|" * len(extra)]
        for scen in scenarios:
            for var, _ref, _scale, _u in VARIABLES:
                cells = []
                for ctrl in PAPER_CONTROLLERS + tuple(extra):
                    r = by.get((scen, ctrl, var, metric))
                    if r is None:
                        fail = (failures or {}).get(f"{scen}_{ctrl}")
                        ours = f"failed: {fail.replace('|', '/')}" if fail else "not run"
                    elif r.status == "unstable":
                        ours = f"unstable at t = {r.t_unstable:.2f} s ({_fmt(r.value)} up to then)"
                    else:
                        ours = _fmt(r.value)
                    cells += [ours] + ([_paper(paper, metric, ctrl, scen, var)]
                                       if ctrl in PAPER_CONTROLLERS else [])
                out.append(f"| {scen} | {var} [{units[var]}] | " + " | ".join(cells) + " |")
        out.append("")
    return "\n".join(out + activity_markdown(rows))


def activity_markdown(rows: Sequence[MetricRow]) -> list[str]:
    """The verdict and control-activity table of ``metrics.md`` (beyond the paper)."""
    runs: dict[tuple[str, str], dict[tuple[str, str], MetricRow]] = {}
    for r in sorted(rows, key=_sort_key):
        runs.setdefault((r.scenario, r.controller), {})[(r.variable, r.metric)] = r
    if not any(len(cells) > len(VARIABLES) * len(METRICS) for cells in runs.values()):
        return []
    out = ["## Verdict and control activity (*beyond the paper*)", "",
           "The loss-of-control verdict (docs/judgment.md: `holds`, or why not and when it was "
           "decided) and how each run used its actuators: fraction of the time each command is "
           "at or beyond its limit, its largest excess over the limit, the RMS of the elevator "
           "rate and the RMS oscillation amplitude of the pitch rate over the last 60 s (for a "
           "run that does not hold, up to its verdict).", "",
           "| Scenario | Controller | Verdict | " + " | ".join(
               f"{v} {m.replace('_', ' ')} [{u}]" for v, m, u, _k in ACTIVITY_ROWS) + " |",
           "|---|---|---|" + "---|" * len(ACTIVITY_ROWS)]
    for (scen, ctrl), cells in runs.items():
        first = next(iter(cells.values()))
        verdict = first.verdict or "-"
        if first.t_verdict is not None and verdict != "holds":
            verdict += f" at {first.t_verdict:.2f} s"
        vals = [cells.get((v, m)) for v, m, _u, _k in ACTIVITY_ROWS]
        out.append(f"| {scen} | {ctrl} | {verdict} | "
                   + " | ".join(_fmt(c.value) if c else "-" for c in vals) + " |")
    out.append("")
    return out
