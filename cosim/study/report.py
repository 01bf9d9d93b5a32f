"""The results report ``OUT/README.md``: what was run, the readings adopted, and the comparison.

Everything numerical in the report is read back from the files of the same output directory
(``metrics.csv``, ``run_metadata.json``, ``montecarlo/summary.md``, ``performance.md``), so the report
cannot disagree with the data beside it. The comparison with the paper is made by rules stated in the
report (better = smaller metric; the paper's pattern of SPEC section 7), not by hand.
"""

from __future__ import annotations

import csv
import json
import math
import os
from pathlib import Path
from typing import Any, Mapping

from cosim.batch import outcome
from cosim.common.files import atomic_write
from cosim.study.scenarios import load_scenarios
from hsvl1.parameters import load_paper_results

SCENARIOS = ("I", "II", "III", "IV", "V", "VI")
UNITS = {"V": "ft/s", "gamma": "deg"}

#: Readings of the ambiguous parts of the seed that this project adopts (SPEC sections 2-5 and the
#: project's own design decisions); each is a parameter or documented in the code named.
READINGS: tuple[str, ...] = (
    "Seed eq. 1 cross-coupling: the flexible-mode rows couple through the *other* mode's "
    "acceleration (`psi_i psi_j eta_j''/Iyy`); the printed `eta_i''` is read as a typo "
    "(`hsvl1/model.py`). `h_dot = V sin(gamma)` is added (the seed omits it, SPEC 2).",
    "Appendix signs: every `N_x` is defined as `-d(gamma_dot)/dx`, but eq. 7 applies the minus to "
    "`N_alpha` only; the design uses `-N_x` throughout the gamma row, which agrees with the "
    "finite-difference linearization (`hsvl1/linearization.py`, `design.md`).",
    "Scenario II: five independent factors, normal with mean 1 and sigma 0.1, a new sample every "
    "1 s, linear interpolation, clipped to [0.3, 1.3] (`aero_sigma`, `aero_corr_time`).",
    "Scenario III: white noise per 0.01 s step on both commands before saturation, 3-sigma 0.06 "
    "on `Phi_c` and 0.2 deg (not rad) on `delta_e_c`, clipped at 3 sigma.",
    "Scenario IV: `m` and `Iyy` decrease linearly by 25 % over `T_sim` = 300 s; `S`, `cbar`, `zT` "
    "are scaled by constant factors drawn once (3-sigma 0.2, clipped to [0.8, 1.2]).",
    "Scenario V: the effectiveness multiplies the *saturated* command (SPEC 2: commands saturate "
    "before the actuators), so after 200 s at most 0.5 x 30 deg = 15 deg of elevator acts, "
    "against a trim deflection of about 12.5 deg.",
    "Reference: the second flight-path step, printed at 70 s a second time, is taken at 110 s.",
    "The vehicle trims itself at t = 0 for the parameters in force then (scenario factors "
    "included); the baseline uses the nominal design trim, so off-nominal scenarios start with "
    "a trim offset the controllers must absorb.",
    "Controllers sample at t_k and hold over [t_k, t_k+1) (Gauss-Seidel order reference, "
    "L1 velocity, L1 flight path, L1 pitch, baseline, vehicle); the L1 loops work in deviations "
    "from the values latched at the first step, so a trimmed vehicle sees no start-up transient.",
    "Metrics (eq. 28): E_Linf = max |e|, E_L2 = sqrt(integral e^2 dt) over the whole run, "
    "V in ft/s and gamma in deg.",
)


def read_metrics(path: Path) -> dict[tuple[str, str, str, str], dict[str, Any]]:
    """``metrics.csv`` as ``{(scenario, controller, variable, metric): row}``."""
    rows: dict[tuple[str, str, str, str], dict[str, Any]] = {}
    with open(path, newline="") as stream:
        for r in csv.DictReader(stream):
            key = (r["scenario"], r["controller"], r["variable"], r["metric"])
            rows[key] = {"value": float(r["value"] or "nan"), "status": r["status"],
                         "t_unstable": float(r["t_unstable"]) if r["t_unstable"] else None}
    return rows


def _status(rows: Mapping, scen: str, ctrl: str) -> tuple[str, float | None] | None:
    r = rows.get((scen, ctrl, "V", "Linf"))
    return None if r is None else (r["status"], r["t_unstable"])


def _fmt(x: float) -> str:
    return f"{x:.3g}" if math.isfinite(x) else "n/a"


def _paper_status(paper: Mapping, ctrl: str, scen: str) -> str:
    v = paper["Linf"][ctrl][scen]["V"]
    return "unstable" if isinstance(v, str) else "ok"


def comparison_table(rows: Mapping, paper: Mapping) -> tuple[list[str], dict[str, Any]]:
    """Markdown lines comparing the two controllers, ours and the paper's, and a tally."""
    lines = ["| Scenario | Variable | Metric | Baseline | Augmented | Augmented / baseline "
             "(ours) | Augmented / baseline (paper) |", "|---|---|---|---|---|---|---|"]
    tally = {"compared": 0, "augmented_better": 0, "worse": []}
    for scen in SCENARIOS:
        for var in ("V", "gamma"):
            for metric in ("Linf", "L2"):
                b = rows.get((scen, "baseline", var, metric))
                a = rows.get((scen, "augmented", var, metric))
                if a is None or b is None:
                    continue
                pb, pa = paper[metric]["baseline"][scen][var], paper[metric]["augmented"][scen][var]
                p_ratio = (f"{pa / pb:.3g}" if not isinstance(pa, str) and not isinstance(pb, str)
                           else "baseline unstable" if isinstance(pb, str) else "n/a")
                both_ok = a["status"] == "ok" and b["status"] == "ok"
                if both_ok:
                    ratio = a["value"] / b["value"] if b["value"] > 0 else math.inf
                    ours = f"{ratio:.3g}"
                    tally["compared"] += 1
                    if a["value"] < b["value"]:
                        tally["augmented_better"] += 1
                    else:
                        tally["worse"].append(f"{scen} {var} {metric}")
                else:
                    ours = "; ".join(f"{c} {_describe((r['status'], r['t_unstable']))}"
                                     for c, r in (("baseline", b), ("augmented", a))
                                     if r["status"] != "ok")
                cell = lambda r: ("failed" if r["status"] == "error" else _fmt(r["value"])
                                  + ("" if r["status"] == "ok" else
                                     f" ({_describe((r['status'], r['t_unstable']))})"))
                lines.append(f"| {scen} | {var} [{UNITS[var]}] | {metric} | {cell(b)} | "
                             f"{cell(a)} | {ours} | {p_ratio} |")
    return lines, tally


def pattern_lines(rows: Mapping, paper: Mapping) -> list[str]:
    """Check the paper's pattern (SPEC section 7) scenario by scenario."""
    out = []
    for scen in SCENARIOS:
        sb, sa = _status(rows, scen, "baseline"), _status(rows, scen, "augmented")
        if sb is None or sa is None:
            continue
        ours = f"baseline {_describe(sb)}, augmented {_describe(sa)}"
        word = {"ok": "stable", "unstable": "unstable"}
        theirs = (f"baseline {word[_paper_status(paper, 'baseline', scen)]}, "
                  f"augmented {word[_paper_status(paper, 'augmented', scen)]}")
        same = (sb[0] == _paper_status(paper, "baseline", scen)
                and sa[0] == _paper_status(paper, "augmented", scen))
        verdict = ("n/a (a run failed)" if "error" in (sb[0], sa[0])
                   else "yes" if same else "**no**")
        out.append(f"| {scen} | {ours} | {theirs} | {verdict} |")
    return ["| Scenario | This project | Paper | Same stability pattern |", "|---|---|---|---|"] + out


def magnitude_lines(rows: Mapping, paper: Mapping) -> list[str]:
    """One sentence per controller: range of our stable-run metrics relative to the paper's."""
    out = []
    for ctrl in ("baseline", "augmented"):
        ratios = []
        for (scen, c, var, metric), r in rows.items():
            p = paper[metric][c][scen][var] if c == ctrl else None
            if c != ctrl or r["status"] != "ok" or isinstance(p, str) or not p:
                continue
            ratios.append(r["value"] / p)
        if ratios:
            out.append(f"- {ctrl.capitalize()}: where stable, our metrics are "
                       f"{min(ratios):.2g} to {max(ratios):.2g} times the paper's "
                       f"(median {sorted(ratios)[len(ratios) // 2]:.2g}).")
    return (["Absolute size against the paper (ours / paper, all stable entries of "
             "Tables 4-5):", ""] + out) if out else []


def beyond_paper_lines(rows: Mapping, book: Any) -> list[str]:
    """Section on the configurations beyond the paper (``beyond_paper`` in ``scenarios.toml``):
    per scenario each one's stability and its metrics relative to the paper's ``augmented``
    (ratio < 1: smaller error). Empty when none of them was run."""
    present = {c for (_s, c, _v, _m) in rows}
    extra = [k for k, c in book.controllers.items() if c.beyond_paper and k in present]
    if not extra:
        return []
    L = ["", "## Beyond the paper: " + ", ".join(f"`{c}`" for c in extra), ""]
    for c in extra:
        cfg = book.controllers[c]
        sv = ", ".join(f"`{k} = {v}`" for k, v in cfg.start_values.items()) or "none"
        L += [f"`{c}`: {cfg.description} (start values: {sv}; not in the paper; see "
              "`design.md`, section \"Saturation-aware augmentation\").", ""]
        L += [f"| Scenario | augmented | {c} | " + " | ".join(
                  f"{m} {v} ratio" for v in UNITS for m in ("Linf", "L2")) + " |",
              "|---|---|---|" + "---|" * 4]
        for scen in SCENARIOS:
            sa, sx = _status(rows, scen, "augmented"), _status(rows, scen, c)
            if sx is None:
                continue
            cells = []
            for var in UNITS:
                for metric in ("Linf", "L2"):
                    a = rows.get((scen, "augmented", var, metric))
                    x = rows.get((scen, c, var, metric))
                    ok = (a is not None and x is not None and a["status"] == x["status"] == "ok"
                          and a["value"] > 0)
                    cells.append(_fmt(x["value"] / a["value"]) if ok else "-")
            L.append(f"| {scen} | {_describe(sa) if sa else 'not run'} | {_describe(sx)} | "
                     + " | ".join(cells) + " |")
        L += ["", f"Ratio = {c} / augmented for the runs where both stayed stable (below 1: "
              "smaller error)."]
    return L


def _describe(status: tuple[str, float | None]) -> str:
    if status[0] == "ok":
        return "stable"
    if status[0] == "error":
        return "failed (error)"
    return "unstable" + ("" if status[1] is None else f" at {status[1]:.2f} s")


def _wall(x: Any) -> str:
    return f"{x:.1f} s" if isinstance(x, (int, float)) and math.isfinite(x) else "-"


def batch_lines(meta: Mapping[str, Any]) -> list[str]:
    """The section saying what this batch was: complete or interrupted after N of M runs, the
    batch-level error if any, and one table row per run present (status, wall time, reason)."""
    batch = meta.get("batch", {})
    runs = meta.get("runs", [])
    planned = batch.get("runs_planned", len(runs))
    state = batch.get("state", "interrupted" if meta.get("interrupted") else "complete")
    failed = [r for r in runs if r.get("status") == "error"]
    if state == "complete":
        head = f"Complete: all {planned} planned run(s) finished"
    elif state == "interrupted":
        head = (f"{outcome.title(batch.get('signal'))} after {len(runs)} of {planned} planned "
                "run(s)")
    else:
        head = f"Stopped by an error after {len(runs)} of {planned} planned run(s)"
    head += f"; {len(failed)} failed with an error." if failed else "."
    L = ["## This batch", "", f"{head} Batch `{batch.get('id', '?')}`; every file of this "
         "batch (metrics, time series, figures) is listed here, nothing of an earlier batch is "
         "kept.", ""]
    if batch.get("error"):
        L += [f"Batch error: {batch['error']}", ""]
    if batch.get("figures"):
        L += [f"Figures: {batch['figures']}.", ""]
    L += ["| Run | Status | Wall time | Time series | Reason |", "|---|---|---|---|---|"]
    for r in runs:
        why = (r.get("message") or "").replace("|", "/").replace("\n", " ")
        ts = f"`{r['timeseries']}`" if r.get("timeseries") else "none"
        L.append(f"| {r['name']} | {r['status']} | {_wall(r.get('wall_time_s'))} | {ts} | "
                 f"{why} |")
    return L


def write_report(out: str | os.PathLike[str]) -> Path:
    """Write ``OUT/README.md`` from the files in ``OUT``; returns its path."""
    out = Path(out)
    rows = read_metrics(out / "metrics.csv")
    meta = json.loads((out / "run_metadata.json").read_text())
    paper = load_paper_results()
    book = load_scenarios()
    opts = meta.get("options", {})
    L: list[str] = ["# Results: reproduction of the paper's scenarios I-VI", ""]
    L += ["Produced by `make run` (`python cosim/run.py`); every number below is read from the "
          "files in this directory. Regenerate with `make run`; `tests/cosim/test_freshness.py` "
          "checks that a fresh run of scenario I reproduces `metrics.csv`.", ""]
    L += ["## What was run", "",
          f"- Engine `{opts.get('engine')}`, scheme `{opts.get('scheme')}`, step "
          f"{opts.get('step')} s, horizon {opts.get('t_end')} s, seed {opts.get('seed')}; "
          f"overrides: {opts.get('overrides') or 'none'}.",
          "- Tools: " + ", ".join(f"{k} {v}" for k, v in meta.get("tools", {}).items()) + ".",
          ""]
    L += batch_lines(meta)
    L += ["", "| Scenario | Name | Start values (besides `seed`) |", "|---|---|---|"]
    for scen in SCENARIOS:
        s = book.scenarios.get(scen)
        if s is None:
            continue
        sv = ", ".join(f"`{k} = {v}`" for k, v in s.start_values.items()) or "nothing switched on"
        L.append(f"| {scen} | {s.name} | {sv} |")
    switched = sorted({t.partition(".")[0] for s in book.scenarios.values() for t in s.start_values})
    L += ["", "Magnitudes (sigmas, fault times, effectiveness) are the vehicle's parameter "
          "defaults, listed in " + ", ".join(f"`components/{c}/README.md`" for c in switched)
          + ".", "",
          "## Readings adopted where the paper is ambiguous", ""]
    L += [f"{i}. {text}" for i, text in enumerate(READINGS, 1)]
    L += ["", "## Stability against the paper's pattern", ""]
    L += pattern_lines(rows, paper)
    table, tally = comparison_table(rows, paper)
    L += ["", "## Tracking: augmented against baseline", "",
          "Ratios below 1 mean the L1 augmentation tracks better. Absolute values beside the "
          "paper's are in `metrics.md` (Tables 4 and 5).", ""]
    L += table
    L += ["", f"Where both controllers stayed stable, the augmented scheme has the smaller error in "
          f"{tally['augmented_better']} of {tally['compared']} comparisons"
          + (f"; it is worse in: {', '.join(tally['worse'])}." if tally["worse"] else ".")]
    L += [""] + magnitude_lines(rows, paper)
    L += beyond_paper_lines(rows, book)
    discussion = Path(__file__).with_name("report_discussion.md")
    if discussion.exists():
        L += ["", discussion.read_text().strip()]
    mc = out / "montecarlo" / "summary.md"
    if mc.exists():
        L += ["", "## Monte-Carlo campaign", "",
              "See `montecarlo/` (one row per run in `runs.csv`, box plots); its summary:", ""]
        body = mc.read_text().strip().splitlines()
        L += ["#" + ln if ln.startswith("## ") else ln for ln in body if not ln.startswith("# ")]
    if (out / "envelope" / "README.md").exists():
        L += ["", "## Robustness envelope (beyond the paper)", "",
              "Time-delay margins by simulation and of the linearized sampled loop, "
              "fault-severity maps, and the authority test of every lost run "
              "(`cosim/run.py --envelope`): see `envelope/README.md`."]
    if (out / "performance.md").exists():
        L += ["", "## Performance", "", "Measured by `make bench`: see `performance.md`."]
    L += ["", "## Files", "",
          "- `metrics.csv`, `metrics.md`: eq. 28 metrics (Tables 4-5 beside the paper's).",
          "- `timeseries/<scenario>_<controller>.csv`: one row per 0.01 s.",
          "- `figures/` (when written: see \"This batch\"): `fig04_reference.png` (Figure 4) and "
          "per scenario the tracking errors and control inputs, baseline above, augmented below "
          "(Figures 5-16); configurations beyond the paper in further rows, so titled.",
          "- `design.md`: the controller design (poles, gains, L1 loops, L1-norm condition).",
          "- `run_metadata.json`: tool versions, FMU GUIDs, seeds, scheme, wall time per run.", ""]
    return atomic_write(out / "README.md", "\n".join(L))
