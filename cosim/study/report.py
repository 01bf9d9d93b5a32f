"""The results report ``OUT/README.md``: what was run, the readings adopted, and the comparison.

Everything numerical in the report is read back from the files of the same output directory
(``metrics.csv``, ``run_metadata.json``, ``montecarlo/summary.md``, ``performance.md``), so the
report cannot disagree with the data beside it. The comparison with the paper is made by rules
stated in the report (better = smaller metric; the paper's stability pattern), not by hand.

:func:`report_context` computes the numbers and rows; the template
``cosim/study/templates/report.md.j2`` holds the wording, the readings adopted where the paper is
ambiguous and, included, the hand-written discussion ``templates/report_discussion.md``.
"""

from __future__ import annotations

import csv
import json
import math
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from cosim.batch import outcome
from cosim.common.files import atomic_write
from cosim.study.rendering import render
from cosim.study.scenarios import load_scenarios
from hsvl1.parameters import load_paper_results

__all__ = ["SCENARIOS", "UNITS", "batch_context", "beyond_paper_context", "comparison_rows",
           "magnitude_ratios", "pattern_rows", "read_metrics", "report_context", "write_report"]

SCENARIOS = ("I", "II", "III", "IV", "V", "VI")
UNITS = {"V": "ft/s", "gamma": "deg"}
METRICS = ("Linf", "L2")
#: Template of the report (``cosim/study/templates/``).
TEMPLATE = "report.md.j2"

Rows = Mapping[tuple[str, str, str, str], Mapping[str, Any]]


def read_metrics(path: Path) -> dict[tuple[str, str, str, str], dict[str, Any]]:
    """The tracking rows (eq. 28) of ``metrics.csv`` as ``{(scenario, controller, variable,
    metric): row}``."""
    rows: dict[tuple[str, str, str, str], dict[str, Any]] = {}
    with open(path, newline="") as stream:
        for r in csv.DictReader(stream):
            if r["metric"] not in METRICS:  # the control-activity rows: not the paper's tables
                continue
            key = (r["scenario"], r["controller"], r["variable"], r["metric"])
            rows[key] = {"value": float(r["value"] or "nan"), "status": r["status"],
                         "t_unstable": float(r["t_unstable"]) if r["t_unstable"] else None,
                         "verdict": r.get("verdict") or ""}
    return rows


def _outcome(rows: Rows, scen: str, ctrl: str) -> dict[str, Any] | None:
    """``{"status", "t_unstable"}`` of one run (from its V Linf row), None if not run."""
    r = rows.get((scen, ctrl, "V", "Linf"))
    return None if r is None else {"status": r["status"], "t_unstable": r["t_unstable"]}


def _paper_status(paper: Mapping[str, Any], ctrl: str, scen: str) -> str:
    v = paper["Linf"][ctrl][scen]["V"]
    return "unstable" if isinstance(v, str) else "ok"


def pattern_rows(rows: Rows, paper: Mapping[str, Any]) -> list[dict[str, Any]]:
    """Per scenario run by both controllers: our outcomes, the paper's statuses, and whether the
    stability pattern is the same (``None`` when a run failed)."""
    out = []
    for scen in SCENARIOS:
        sb, sa = _outcome(rows, scen, "baseline"), _outcome(rows, scen, "augmented")
        if sb is None or sa is None:
            continue
        pb, pa = _paper_status(paper, "baseline", scen), _paper_status(paper, "augmented", scen)
        failed = "error" in (sb["status"], sa["status"])
        out.append({"scenario": scen, "baseline": sb, "augmented": sa, "paper_baseline": pb,
                    "paper_augmented": pa,
                    "same": None if failed else sb["status"] == pb and sa["status"] == pa})
    return out


def verdict_rows(rows: Rows) -> list[dict[str, Any]]:
    """Per run (its V Linf row): the loss-of-control verdict, when recorded (docs/judgment.md);
    the runs whose verdict is not what their status alone says (a run inside the envelope that
    does not hold) first."""
    out = [{"scenario": s, "controller": c, "status": r["status"], "verdict": r["verdict"]}
           for (s, c, v, m), r in rows.items() if (v, m) == ("V", "Linf") and r["verdict"]]
    return sorted(out, key=lambda r: (r["status"] != "ok" or r["verdict"] == "holds"))


def _cell(r: Mapping[str, Any]) -> dict[str, Any]:
    return {"value": r["value"], "status": r["status"], "t_unstable": r["t_unstable"]}


def comparison_rows(rows: Rows, paper: Mapping[str, Any]) -> tuple[list[dict[str, Any]],
                                                                  dict[str, Any]]:
    """Per scenario, variable and metric run by both controllers: both runs, our ratio
    augmented / baseline where both stayed stable, the paper's ratio (``"baseline unstable"``,
    ``None`` when the paper has no number); and a tally of the comparisons."""
    out: list[dict[str, Any]] = []
    tally: dict[str, Any] = {"compared": 0, "augmented_better": 0, "worse": []}
    for scen in SCENARIOS:
        for var in UNITS:
            for metric in METRICS:
                b = rows.get((scen, "baseline", var, metric))
                a = rows.get((scen, "augmented", var, metric))
                if a is None or b is None:
                    continue
                pb, pa = paper[metric]["baseline"][scen][var], paper[metric]["augmented"][scen][var]
                p_ratio: float | str | None = (
                    pa / pb if not isinstance(pa, str) and not isinstance(pb, str)
                    else "baseline unstable" if isinstance(pb, str) else None)
                ratio = None
                if a["status"] == "ok" and b["status"] == "ok":
                    ratio = a["value"] / b["value"] if b["value"] > 0 else math.inf
                    tally["compared"] += 1
                    if a["value"] < b["value"]:
                        tally["augmented_better"] += 1
                    else:
                        tally["worse"].append(f"{scen} {var} {metric}")
                out.append({"scenario": scen, "variable": var, "unit": UNITS[var],
                            "metric": metric, "baseline": _cell(b), "augmented": _cell(a),
                            "ratio": ratio, "paper_ratio": p_ratio})
    return out, tally


def magnitude_ratios(rows: Rows, paper: Mapping[str, Any]) -> list[dict[str, Any]]:
    """Per controller with stable entries: min, max and median (upper) of ours / paper's over
    the stable entries of Tables 4-5."""
    out = []
    for ctrl in ("baseline", "augmented"):
        ratios = []
        for (scen, c, var, metric), r in rows.items():
            p = paper[metric][c][scen][var] if c == ctrl else None
            if c != ctrl or r["status"] != "ok" or isinstance(p, str) or not p:
                continue
            ratios.append(r["value"] / p)
        if ratios:
            out.append({"controller": ctrl, "min": min(ratios), "max": max(ratios),
                        "median": sorted(ratios)[len(ratios) // 2]})
    return out


def beyond_paper_context(rows: Rows, book: Any) -> list[dict[str, Any]]:
    """The configurations beyond the paper (``beyond_paper`` in ``scenarios.toml``) that were run:
    per scenario each one's outcome, the ``augmented`` outcome, and its metrics relative to the
    paper's ``augmented`` (ratio < 1: smaller error; ``None`` unless both stayed stable)."""
    present = {c for (_s, c, _v, _m) in rows}
    out = []
    for c in (k for k, cfg in book.controllers.items() if cfg.beyond_paper and k in present):
        cfg = book.controllers[c]
        table = []
        for scen in SCENARIOS:
            sx = _outcome(rows, scen, c)
            if sx is None:
                continue
            ratios = []
            for var in UNITS:
                for metric in METRICS:
                    a = rows.get((scen, "augmented", var, metric))
                    x = rows.get((scen, c, var, metric))
                    ok = (a is not None and x is not None and a["status"] == x["status"] == "ok"
                          and a["value"] > 0)
                    ratios.append(x["value"] / a["value"] if ok and a and x else None)
            table.append({"scenario": scen, "augmented": _outcome(rows, scen, "augmented"),
                          "outcome": sx, "ratios": ratios})
        out.append({"name": c, "description": cfg.description,
                    "start_values": dict(cfg.start_values), "rows": table})
    return out


def _finite(x: Any) -> float | None:
    return float(x) if isinstance(x, int | float) and math.isfinite(x) else None


def batch_context(meta: Mapping[str, Any]) -> dict[str, Any]:
    """What this batch was: its state (complete, interrupted, failed), runs planned and present,
    failures, the batch-level error and figures, and one row per run present."""
    batch = meta.get("batch", {})
    runs = meta.get("runs", [])
    return {
        "state": batch.get("state", "interrupted" if meta.get("interrupted") else "complete"),
        "stop": outcome.title(batch.get("signal")),
        "planned": batch.get("runs_planned", len(runs)),
        "present": len(runs), "failed": sum(r.get("status") == "error" for r in runs),
        "id": batch.get("id", "?"), "error": batch.get("error"), "figures": batch.get("figures"),
        "runs": [{"name": r["name"], "status": r["status"],
                  "wall_time_s": _finite(r.get("wall_time_s")),
                  "timeseries": r.get("timeseries"),
                  # a table cell: no column separator, one line
                  "reason": (r.get("message") or "").replace("|", "/").replace("\n", " ")}
                 for r in runs]}


def _campaign_summary(path: Path) -> list[str] | None:
    """The Monte-Carlo summary's lines below its title, headings one level down (None if
    absent)."""
    if not path.exists():
        return None
    body = path.read_text().strip().splitlines()
    return ["#" + ln if ln.startswith("## ") else ln for ln in body if not ln.startswith("# ")]


def _table_lines(path: Path) -> list[str] | None:
    """The table lines of a Markdown file (None if absent)."""
    if not path.exists():
        return None
    return [ln for ln in path.read_text().splitlines() if ln.startswith("|")]


def _section_lines(path: Path, heading: str) -> list[str] | None:
    """The bullet lines of one section of a Markdown file (None if absent)."""
    if not path.exists() or heading not in path.read_text():
        return None
    body = path.read_text().split(heading, 1)[1].split("\n## ", 1)[0]
    return [ln for ln in body.splitlines() if ln.startswith("- ")]


def report_context(out: str | os.PathLike[str]) -> dict[str, Any]:
    """The report's context, from the files in ``out``.

    Parameters
    ----------
    out : path-like
        The results directory (``metrics.csv``, ``run_metadata.json`` and, when present,
        ``montecarlo/summary.md``, ``envelope/README.md``, ``performance.md``).

    Returns
    -------
    dict
    """
    out = Path(out)
    rows = read_metrics(out / "metrics.csv")
    meta = json.loads((out / "run_metadata.json").read_text())
    paper = load_paper_results()
    book = load_scenarios()
    opts = meta.get("options", {})
    comparison, tally = comparison_rows(rows, paper)
    return {
        "options": {k: opts.get(k) for k in ("engine", "scheme", "step", "t_end", "seed",
                                             "overrides")},
        "tools": dict(meta.get("tools", {})), "batch": batch_context(meta),
        "scenarios": [{"id": scen, "name": book.scenarios[scen].name,
                       "start_values": dict(book.scenarios[scen].start_values)}
                      for scen in SCENARIOS if scen in book.scenarios],
        # the components whose parameters the scenarios switch on
        "switched": sorted({t.partition(".")[0] for s in book.scenarios.values()
                            for t in s.start_values}),
        "pattern": pattern_rows(rows, paper), "verdicts": verdict_rows(rows),
        "comparison": comparison, "tally": tally,
        "magnitudes": magnitude_ratios(rows, paper), "beyond": beyond_paper_context(rows, book),
        "montecarlo": _campaign_summary(out / "montecarlo" / "summary.md"),
        "paired": _table_lines(out / "montecarlo" / "paired.md"),
        "costs": _section_lines(out / "generalization" / "README.md", "## Where it costs"),
        "envelope": (out / "envelope" / "README.md").exists(),
        "performance": (out / "performance.md").exists(),
        "produced_by": produced_by(opts, book)}


def produced_by(options: Mapping[str, Any], book: Any) -> str:
    """The command that wrote a batch with ``options`` (``run_metadata.json["options"]``), ``""``
    for the paper's reproduction (``make run``: every scenario and configuration, the experiment
    file's horizon and seed, no overrides, the FMI engine and Gauss-Seidel, ``build/``'s system,
    CSV only)."""
    args: list[str] = []
    scen, ctrls = list(options.get("scenarios") or []), list(options.get("controllers") or [])
    if scen and scen != list(book.scenarios):
        args += ["--scenarios", ",".join(scen)]
    if ctrls and ctrls != list(book.controllers):
        args += ["--controllers", ",".join(ctrls)]
    if options.get("t_end") not in (None, book.t_end):
        args += ["--t-end", f"{options['t_end']:g}"]
    if options.get("seed") not in (None, book.seed):
        args += ["--seed", str(options["seed"])]
    for key, default in (("engine", "fmi"), ("scheme", "gauss-seidel")):
        if options.get(key) not in (None, default):
            args += [f"--{key}", str(options[key])]
    if Path(str(options.get("ssp") or "build/HypersonicL1.ssp")).name != "HypersonicL1.ssp":
        args += ["--ssp", str(options["ssp"])]
    for target, value in dict(options.get("overrides") or {}).items():
        args += ["--set", f"{target}={value}"]
    if list(options.get("formats") or ["csv"]) != ["csv"]:
        args += ["--format", ",".join(options["formats"])]
    return " ".join(["hsvl1-cosim run", *args]) if args else ""


def write_report(out: str | os.PathLike[str]) -> Path:
    """Write ``OUT/README.md`` from the files in ``OUT``; returns its path."""
    text = render(TEMPLATE, report_context(out))
    return atomic_write(Path(out) / "README.md", text)
