"""``OUT/study/``: ``candidates.csv`` (and ``.parquet`` with pyarrow), ``linear.csv``,
``front.png`` and ``README.md`` (the findings in words, every number read from the rows)."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from cosim.common.files import atomic_write, csv_text
from cosim.study.design_study import selection
from cosim.study.design_study.config import BASELINE, PAPER
from cosim.study.design_study.linear_screen import LINEAR_FIELDS
from cosim.study.design_study.stages import DELAY_SCENARIOS, TABLE_SCENARIOS, Study
from cosim.study.envelope import linear
from cosim.study.plots import _pyplot, _save


def columns(study: Study) -> list[str]:
    """The columns of ``candidates.csv``, in order."""
    axes = [a for a, _ in study.config.axes]
    lin = [f"{lp}_{k}" for lp in selection.LOOPS
           for k in ("gm_upper_dB", "gm_lower_dB", "pm_deg", "dm_s", "gm_ok", "pm_ok")]
    tab = [f"{s}_{k}" for s in TABLE_SCENARIOS
           for k in ("holds", "V_Linf", "V_L2", "gamma_Linf", "gamma_L2")]
    dly = [f"{s}_sim_delay_{k}" for s in DELAY_SCENARIOS for k in ("s", "beyond_limit")]
    return (["name", "variant", *axes, "stage", *lin, "min_delay_both_s", "stable",
             "meets_linear", *tab, "kept_min", "kept_cell", "holds_where_baseline_fails",
             "meets_tracking", *dly, "sim_delay_min_s", "meets_delay", "vi_n", "vi_lost",
             "vi_rate", "vi_lo", "vi_hi", "meets_loss", "pareto", "chosen", "meets_all"])


def _cell(v: Any) -> Any:
    if isinstance(v, bool) or v is None:
        return "" if v is None else v
    if isinstance(v, float):
        return f"{v:.6g}"
    return v


def write_tables(study: Study, where: Path) -> list[Path]:
    """``candidates.csv``, ``linear.csv`` and, when pyarrow is installed, ``candidates.parquet``."""
    cols = columns(study)
    rows = [{c: _cell(r.get(c)) for c in cols} for r in study.rows]
    out = [atomic_write(where / "candidates.csv", csv_text(rows, cols)),
           atomic_write(where / "linear.csv", csv_text(
               [{k: _cell(r.get(k)) for k in ("point", *LINEAR_FIELDS)}
                for r in study.linear_rows], ("point", *LINEAR_FIELDS)))]
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:
        return out
    table = pa.Table.from_pylist([{c: (None if r.get(c) is None else str(r.get(c)))
                                   if c in ("kept_cell", "name", "variant")
                                   else r.get(c) for c in cols} for r in study.rows])
    pq.write_table(table, where / "candidates.parquet")
    return [*out, where / "candidates.parquet"]


def _get(rows: Sequence[Mapping[str, Any]], name: str) -> Mapping[str, Any]:
    return next(r for r in rows if r["name"] == name)


def plot_front(study: Study, path: Path) -> Path:
    """``front.png``: the share of the paper's improvement kept (worst cell of Tables 4-5, I-IV)
    against the simulated delay margin (worst of I-IV) and against the worst linear phase margin,
    every candidate of stage 2 or later; the Pareto front, the baseline (0 kept by definition),
    the paper's design (1) and the chosen design marked."""
    plt = _pyplot()
    fig, axes = plt.subplots(1, 2, figsize=(11.5, 4.6))
    t = study.config.targets
    rows = [r for r in study.rows if r["stage"] >= 2 and r["name"] not in (BASELINE, PAPER)]
    for ax, key, label, target in (
            (axes[0], "sim_delay_min_s", "simulated delay margin, worst of I-IV [s]",
             t.delay_margin_s),
            (axes[1], "pm", "linear phase margin, worst break and condition [deg]",
             t.phase_margin_deg)):
        def x_of(r: Mapping[str, Any], key: str = key) -> float:
            return selection.worst_pm(r) if key == "pm" else float(r.get(key, math.nan))

        pts = [(x_of(r), float(r.get("kept_min", math.nan)), r) for r in rows]
        pts = [p for p in pts if math.isfinite(p[0]) and math.isfinite(p[1])]
        for var, marker in zip(study.config.variants, "os^", strict=False):
            mine = [p for p in pts if p[2]["variant"] == var]
            ax.scatter([p[0] for p in mine], [p[1] for p in mine], s=16, alpha=0.45,
                       marker=marker, label=f"candidates ({var} law)")
        front = sorted((p for p in pts if p[2].get("pareto")), key=lambda p: p[0])
        if front:
            ax.scatter([p[0] for p in front], [p[1] for p in front], s=42, facecolors="none",
                       edgecolors="k", label="Pareto front (kept, delay, phase margin)")
        for name, kept, style, text in ((BASELINE, 0.0, "rs", "baseline"),
                                        (PAPER, 1.0, "bD", "paper design")):
            x = x_of(_get(study.rows, name))
            if math.isfinite(x):
                ax.plot([x], [kept], style, ms=8, label=text)
        ch = [r for r in study.rows if r.get("chosen")]
        if ch:
            ax.plot([x_of(ch[0])], [float(ch[0]["kept_min"])], "g*", ms=16,
                    label=f"chosen ({ch[0]['name']})")
        ax.axvline(target, color="grey", ls="--", lw=0.9)
        ax.axhline(t.improvement_kept, color="grey", ls=":", lw=0.9)
        ax.set_xlabel(label)
        ax.set_ylabel("share of the paper's improvement kept (worst cell)")
        ax.set_ylim(-0.1, 1.1)
        ax.grid(True, alpha=0.3)
    axes[1].legend(fontsize=7, loc="lower left")
    fig.suptitle("L1 filter design study: tracking against robustness (dashed: targets)",
                 fontsize=11)
    fig.tight_layout()
    return _save(fig, path)


def write_loop_figure(study: Study, path: Path) -> Path | None:
    """``loop_responses.png``: the loop at both breaks (nominal) of the baseline, the paper's
    design and the chosen design (:func:`.loop_responses.plot_loops`); None when nothing was
    chosen."""
    from cosim.study.design_study.loop_responses import plot_loops

    ch = [r for r in study.rows if r.get("chosen")]
    if not ch:
        return None
    values = {a: float(ch[0][a]) for a, _ in study.config.axes}
    return plot_loops([("baseline", BASELINE, {}), ("paper design", PAPER, {}),
                       (f"chosen ({ch[0]['name']})", str(ch[0]["variant"]), values)], path)


def _f(x: Any, fmt: str = ".3g") -> str:
    try:
        v = float(x)
    except (TypeError, ValueError):
        return "-"
    return format(v, fmt) if math.isfinite(v) else ("inf" if v > 0 else "-inf")


def best_linear(study: Study) -> list[dict[str, Any]]:
    """Per loop break, margin and condition: the best value over the grid (not the references)
    and the baseline's and the paper's; where the binding requirement shows."""
    refs = {BASELINE, PAPER}
    grid = [r for r in study.linear_rows if r["point"] not in refs and "error" not in r]
    out = []
    for lp in linear.LOOPS:
        for cond in linear.CONDITIONS:
            mine = [r for r in grid if r["loop"] == lp and r["condition"] == cond]
            ref = {n: next((r for r in study.linear_rows if r["point"] == n and r["loop"] == lp
                            and r["condition"] == cond), {}) for n in refs}
            if not mine:
                continue
            out.append({"loop": lp, "condition": cond,
                        "best_gm_upper": max(float(r["gain_margin_upper_dB"]) for r in mine),
                        "best_gm_lower": min(float(r["gain_margin_lower_dB"]) for r in mine),
                        "best_pm": max(float(r["phase_margin_deg"]) for r in mine),
                        "base": ref[BASELINE], "paper": ref[PAPER]})
    return out


def _requirement_lines(study: Study) -> list[str]:
    t = study.config.targets
    lines = ["| loop | condition | best upper GM over the grid [dB] | baseline | paper | "
             "best lower GM [dB] | baseline | paper | best PM [deg] | baseline | paper |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    binding = []
    for b in best_linear(study):
        base, pap = b["base"], b["paper"]
        lines.append(
            f"| {b['loop']} | {b['condition']} | {_f(b['best_gm_upper'])} | "
            f"{_f(base.get('gain_margin_upper_dB'))} | {_f(pap.get('gain_margin_upper_dB'))} | "
            f"{_f(b['best_gm_lower'])} | {_f(base.get('gain_margin_lower_dB'))} | "
            f"{_f(pap.get('gain_margin_lower_dB'))} | {_f(b['best_pm'])} | "
            f"{_f(base.get('phase_margin_deg'))} | {_f(pap.get('phase_margin_deg'))} |")
        if b["best_gm_upper"] < t.gain_margin_dB:
            binding.append(f"the upper gain margin at the `{b['loop']}` break at "
                           f"`{b['condition']}` (best {_f(b['best_gm_upper'])} dB of any grid "
                           f"point, {_f(t.gain_margin_dB - b['best_gm_upper'])} dB short; the "
                           f"baseline alone has {_f(base.get('gain_margin_upper_dB'))} dB)")
        if b["best_gm_lower"] > -t.gain_margin_dB:
            binding.append(f"the lower gain margin at `{b['loop']}`, `{b['condition']}` (best "
                           f"{_f(b['best_gm_lower'])} dB; baseline "
                           f"{_f(base.get('gain_margin_lower_dB'))} dB)")
        if b["best_pm"] < t.phase_margin_deg:
            binding.append(f"the phase margin at `{b['loop']}`, `{b['condition']}` (best "
                           f"{_f(b['best_pm'])} deg; baseline "
                           f"{_f(base.get('phase_margin_deg'))} deg)")
    return lines + [""] + (
        ["No grid point reaches, whatever its tracking: " + "; ".join(binding) + "."]
        if binding else ["Every single-condition linear target is reached by some grid point."])


def _compare_table(study: Study, names: Sequence[str]) -> list[str]:
    rows = [_get(study.rows, n) for n in names]
    head = "| | " + " | ".join(f"`{n}`" for n in names) + " |"
    lines = [head, "|---|" + "---|" * len(names)]

    def line(label: str, fn: Any) -> None:
        lines.append(f"| {label} | " + " | ".join(fn(r) for r in rows) + " |")

    for lp in selection.LOOPS:
        line(f"{lp}: upper / lower GM [dB], worst condition",
             lambda r, lp=lp: f"{_f(r.get(f'{lp}_gm_upper_dB'))} / "
                              f"{_f(r.get(f'{lp}_gm_lower_dB'))}")
        line(f"{lp}: PM [deg], worst condition", lambda r, lp=lp: _f(r.get(f"{lp}_pm_deg")))
        line(f"{lp}: linear delay margin [s]", lambda r, lp=lp: _f(r.get(f"{lp}_dm_s")))
    line("linear delay on both commands [s]", lambda r: _f(r.get("min_delay_both_s")))
    for s in DELAY_SCENARIOS:
        line(f"simulated delay margin {s} [s]",
             lambda r, s=s: ("> " if r.get(f"{s}_sim_delay_beyond_limit") else "")
             + _f(r.get(f"{s}_sim_delay_s")) if r.get(f"{s}_sim_delay_s") is not None else "-")
    line("improvement kept, worst cell I-IV",
         lambda r: (f"{_f(r.get('kept_min'))} ({r.get('kept_cell')})"
                    if r["name"] != BASELINE else "0 (by definition)"))
    line("holds in V and VI (seed 1)",
         lambda r: "-" if "V_holds" not in r else
         ("yes" if r.get("V_holds") and r.get("VI_holds") else "no"))
    line(f"VI loss rate, {len(study.seeds)} seeds [95 % Wilson]",
         lambda r: "-" if r.get("vi_rate") is None else
         f"{r['vi_lost']}/{r['vi_n']} = {100 * r['vi_rate']:.0f} % "
         f"[{100 * r['vi_lo']:.0f} .. {100 * r['vi_hi']:.0f} %]")
    return lines


def readme(study: Study, command: str) -> str:
    """``README.md`` of the study."""
    cfg, t = study.config, study.config.targets
    n_grid = len(cfg.candidates())
    by_stage = {k: sum(r["stage"] >= k for r in study.rows
                       if r["name"] not in (BASELINE, PAPER)) for k in (1, 2, 3, 4)}
    chosen = [r for r in study.rows if r.get("chosen")]
    fin = [r["name"] for r in study.rows if r["stage"] >= 4 and r["name"] != PAPER]
    names = [BASELINE, PAPER, *fin]
    w = study.wall
    lines = [
        "# Design study: the L1 filters for robustness (issue #22)", "",
        f"Produced by `{command}` (`cosim/study/design_study/`), `[study]` of "
        "`cosim/study/scenarios.toml`; every number below is read from `candidates.csv` "
        "(one row per candidate) and `linear.csv` (every loop break and condition). Runtime "
        f"{w.get('total', math.nan):.0f} s on this machine (2 cores, shared): linear screen "
        f"{w.get('linear', math.nan):.0f} s, Tables 4-5 runs {w.get('tables', math.nan):.0f} s "
        f"({study.runs.get('tables', 0)} runs), delay search {w.get('delay', math.nan):.0f} s "
        f"({study.runs.get('delay', 0)} runs), scenario-VI loss rates "
        f"{w.get('loss', math.nan):.0f} s ({study.runs.get('loss', 0)} runs).", "",
        "## What was searched", "",
        f"{n_grid} candidates: every combination of"]
    lines += [f"- `{k}`: {', '.join(f'{x:g}' for x in v)}" for k, v in cfg.axes]
    lines += [f"on each configuration of {', '.join(f'`{v}`' for v in cfg.variants)} (the "
              "paper's law; the saturation-aware velocity loop with its thrust allocation). "
              f"At the paper's values (`hsvl1/design.py`): {_fixed(cfg)}.", "",
              "Stages (each on the survivors of the one before):", "",
              f"1. linear margins at both loop breaks, nominal and the design corners "
              f"(`[linear_margins]`, {cfg.n_freq} frequency points): {by_stage[1]} candidates;",
              f"2. Tables 4-5 (I-VI, seed 1, {study.t_end:g} s, {study.engine} engine) of "
              f"those with every condition closed-loop stable and a worst phase margin >= "
              f"{cfg.screen_pm_deg:g} deg: {by_stage[2]};",
              f"3. simulated delay margin on both commands in I-IV (loss-of-control criterion, "
              f"searched up to {cfg.delay_limit_steps * linear.T_S:.2f} s) of those meeting the "
              f"tracking requirement: {by_stage[3]};",
              f"4. scenario-VI loss rate over {len(study.seeds)} evaluation seeds "
              f"({_seed_text(study.seeds)}; the seeds a configuration was tuned on left out) of "
              f"the {by_stage[4]} best (tracking and delay met first, then worst phase margin) "
              "and of the paper's design on the same seeds.", "",
              "Targets: gain margin >= "
              f"{t.gain_margin_dB:g} dB (upper, and lower where the loop has one) and phase "
              f"margin >= {t.phase_margin_deg:g} deg at both breaks at every condition; simulated "
              f"delay margin >= {t.delay_margin_s:g} s in I-IV; at least "
              f"{100 * t.improvement_kept:.0f} % of the paper design's improvement over the "
              "baseline kept in every cell of Tables 4-5 where the baseline holds (I-IV), and "
              "holding where it does not (V, VI); a scenario-VI loss rate no larger than "
              "`augmented`'s.", "",
              "## Findings", ""]
    lines += _findings(study, chosen[0] if chosen else None)
    lines += ["", "## The linear requirement: the best any grid point reaches", ""]
    lines += _requirement_lines(study)
    lines += ["", "## Baseline, paper design and the finalists", ""]
    lines += _compare_table(study, names)
    lines += ["", "Figure `front.png`: the share kept against the simulated delay margin and "
              "against the worst linear phase margin; Pareto front (kept, delay margin, phase "
              "margin) circled, baseline, paper design and chosen design marked.", ""]
    if study.failed:
        lines += ["## Runs that failed", ""] + [f"- {f}" for f in study.failed] + [""]
    return "\n".join(lines)


def _fixed(cfg: Any) -> str:
    """The L1 filter and predictor parameters the grid does not vary."""
    from cosim.study.design_study.loop_responses import FILTERS

    varied = {a for a, _ in cfg.axes}
    names = [f"`{u}.{p}`" for u in FILTERS for p in ("k", "A_m", "omega_f")
             if f"{u}.{p}" not in varied and not (u == "L1Velocity" and p == "omega_f")]
    return ", ".join(names) or "none"


def _seed_text(seeds: Sequence[int]) -> str:
    from cosim.study.montecarlo import seed_ranges

    return f"seeds {seed_ranges(seeds)}" if seeds else "none"


def _findings(study: Study, chosen: Mapping[str, Any] | None) -> list[str]:
    t = study.config.targets
    rows = [r for r in study.rows if r["name"] not in (BASELINE, PAPER)]
    out = []
    lin = [r for r in rows if r.get("meets_linear")]
    out.append(f"- Linear requirement ({t.gain_margin_dB:g} dB / {t.phase_margin_deg:g} deg at "
               f"both breaks, every condition): met by {len(lin)} of {len(rows)} candidates.")
    track = [r for r in rows if r.get("meets_tracking")]
    out.append(f"- Tracking requirement: met by {len(track)} of "
               f"{sum(r['stage'] >= 2 for r in rows)} candidates run.")
    delay = [r for r in rows if r.get("meets_delay")]
    out.append(f"- Delay requirement (with tracking): met by {len(delay)} of "
               f"{sum(r['stage'] >= 3 for r in rows)}.")
    both = [r for r in track if r.get("meets_delay")]
    if both:
        best = max(both, key=lambda r: (selection.worst_pm(r), selection.worst_gm(r)))
        out.append(f"- Of those meeting tracking and delay, the largest worst-case phase margin "
                   f"is {_f(selection.worst_pm(best))} deg (`{best['name']}`), its worst gain "
                   f"margin {_f(selection.worst_gm(best))} dB.")
    if track:
        pm_best = max(track, key=selection.worst_pm)
        out.append(f"- Of those meeting tracking, the largest worst-case phase margin is "
                   f"{_f(selection.worst_pm(pm_best))} deg (`{pm_best['name']}`): "
                   f"Phi {_f(pm_best.get('Phi_pm_deg'))}, delta_e "
                   f"{_f(pm_best.get('delta_e_pm_deg'))} deg.")
    if chosen is None:
        out.append("- **No candidate keeps the tracking and the loss requirements together**; "
                   "no design is chosen.")
        return out
    vals = ", ".join(f"`{k}` = {chosen[k]:g}" for k, _ in study.config.axes)
    miss = selection.shortfalls(chosen, t)
    if not miss:
        out.append(f"- **Chosen**: `{chosen['name']}`, {vals} on `{chosen['variant']}`: it "
                   "meets every requirement.")
        return out
    out.append(f"- **No candidate meets every requirement.** The best trade (chosen: among the "
               f"finalists that keep the tracking and the loss requirements, the largest "
               f"simulated delay margin, then the largest phase margins of both breaks) is "
               f"`{chosen['name']}`, {vals} on `{chosen['variant']}`. It misses: "
               + "; ".join(miss) + ".")
    out.append("- Which requirement binds: the table below gives, per break and condition, the "
               "best margin any grid point reaches whatever its tracking, beside the baseline's "
               "and the paper design's.")
    return out
