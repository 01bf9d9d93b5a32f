"""Stage 3: the requirements of issue #22, the Pareto front and the chosen design (pure functions
of the study's rows).

Requirements (``[study.targets]``):

* **linear**: at each loop break (``Phi``, ``delta_e``), nominal and every design corner, an
  upper gain margin >= ``gain_margin_dB``, a lower one (where the loop has one: the open-loop
  unstable ``delta_e`` loop) <= ``-gain_margin_dB``, a phase margin >= ``phase_margin_deg``
  (MIL-F-9490D / MIL-DTL-9490E);
* **delay**: the simulated delay margin on both commands >= ``delay_margin_s`` in scenarios I-IV;
* **tracking**: in every cell of Tables 4-5 where the baseline holds (scenarios I-IV), the share of
  the paper design's improvement kept, ``(E_baseline - E) / (E_baseline - E_augmented)``, at least
  ``improvement_kept``; where the baseline does not hold (V, VI: there is no improvement to keep
  a share of), the candidate must hold;
* **loss**: a scenario-VI loss rate no larger than ``augmented``'s on the same evaluation seeds
  (both with their Wilson intervals in the README).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

from cosim.study.design_study.config import Targets

#: The cells of Tables 4-5 per scenario (eq. 28).
CELLS = ("V_Linf", "V_L2", "gamma_Linf", "gamma_L2")
#: The loop breaks, as the linear summary names them (:func:`.linear_screen.summary`).
LOOPS = ("Phi", "delta_e")


def improvement_kept(metrics: Mapping[str, Mapping[str, Any]],
                     baseline: Mapping[str, Mapping[str, Any]],
                     paper: Mapping[str, Mapping[str, Any]]) -> tuple[float, str]:
    """The smallest share of the paper's improvement kept over the cells where the baseline and
    the paper's design hold, and that cell (``"II gamma_Linf"``); ``(-inf, cell)`` when the
    candidate does not hold in such a scenario.

    ``metrics``, ``baseline``, ``paper``: ``{scenario: metric row}``
    (:func:`.simulated.metric_row`).
    """
    worst, where = math.inf, ""
    for scen, b in baseline.items():
        p = paper.get(scen)
        if not (b.get("holds") and p and p.get("holds")) or scen not in metrics:
            continue
        m = metrics[scen]
        if not m.get("holds"):
            return -math.inf, f"{scen} (does not hold)"
        for cell in CELLS:
            gain = float(b[cell]) - float(p[cell])
            if gain <= 0:
                continue  # the paper's design does not improve this cell: nothing to keep
            kept = (float(b[cell]) - float(m[cell])) / gain
            if kept < worst:
                worst, where = kept, f"{scen} {cell}"
    return worst, where


def holds_where_baseline_fails(metrics: Mapping[str, Mapping[str, Any]],
                               baseline: Mapping[str, Mapping[str, Any]]) -> bool:
    """Whether the candidate holds in every scenario the baseline loses (V, VI)."""
    return all(bool(metrics.get(s, {}).get("holds")) for s, b in baseline.items()
               if not b.get("holds"))


def linear_ok(lin: Mapping[str, float], t: Targets) -> dict[str, bool]:
    """Per loop whether the gain and the phase margin meet the targets at every condition."""
    out = {}
    for lp in LOOPS:
        up = lin.get(f"{lp}_gm_upper_dB", math.nan)
        lo = lin.get(f"{lp}_gm_lower_dB", math.nan)
        pm = lin.get(f"{lp}_pm_deg", math.nan)
        out[f"{lp}_gm_ok"] = bool(up >= t.gain_margin_dB and lo <= -t.gain_margin_dB)
        out[f"{lp}_pm_ok"] = bool(pm >= t.phase_margin_deg)
    return out


def worst_pm(row: Mapping[str, Any]) -> float:
    """The smallest linear phase margin over both loop breaks and all conditions [deg]."""
    return min(float(row.get(f"{lp}_pm_deg", math.nan)) for lp in LOOPS)


def worst_gm(row: Mapping[str, Any]) -> float:
    """The smallest gain margin [dB] over both breaks, upper and lower (as a positive number)."""
    vals = []
    for lp in LOOPS:
        vals.append(float(row.get(f"{lp}_gm_upper_dB", math.nan)))
        vals.append(-float(row.get(f"{lp}_gm_lower_dB", math.nan)))
    return min(vals)


def pareto(points: Sequence[Sequence[float]]) -> list[bool]:
    """Which points no other point dominates (every objective maximized; NaN: not on it)."""
    out = []
    for i, p in enumerate(points):
        if any(math.isnan(x) for x in p):
            out.append(False)
            continue
        dominated = any(all(a >= b for a, b in zip(q, p, strict=True))
                        and any(a > b for a, b in zip(q, p, strict=True))
                        for j, q in enumerate(points)
                        if j != i and not any(math.isnan(x) for x in q))
        out.append(not dominated)
    return out


def simulated_ok(row: Mapping[str, Any], t: Targets) -> bool:
    """Tracking and delay requirements met (the loss requirement is :func:`loss_ok`)."""
    return (float(row.get("kept_min", -math.inf)) >= t.improvement_kept
            and bool(row.get("holds_where_baseline_fails"))
            and float(row.get("sim_delay_min_s", -math.inf)) >= t.delay_margin_s)


def loss_ok(row: Mapping[str, Any], reference: Mapping[str, Any]) -> bool:
    """The candidate's scenario-VI loss rate is no larger than the reference's."""
    r, ref = row.get("vi_rate"), reference.get("vi_rate")
    return r is not None and ref is not None and float(r) <= float(ref)


def choose(rows: Sequence[Mapping[str, Any]], reference: Mapping[str, Any],
           t: Targets) -> Mapping[str, Any] | None:
    """The chosen design: among the finalists (a loss rate measured) that meet the tracking,
    delay and loss requirements, the one with the largest worst-case linear phase margin (then
    gain margin); None when no finalist meets them."""
    ok = [r for r in rows if r.get("vi_rate") is not None and simulated_ok(r, t)
          and loss_ok(r, reference)]
    if not ok:
        return None
    return max(ok, key=lambda r: (worst_pm(r), worst_gm(r)))


def best_trade(rows: Sequence[Mapping[str, Any]], reference: Mapping[str, Any],
               t: Targets) -> Mapping[str, Any] | None:
    """When no finalist meets every requirement (:func:`choose` is None): among the finalists
    that meet the tracking and loss requirements, the one with the largest simulated delay
    margin, then the largest phase margins of the two breaks together (sum of the worst per
    break); None when no finalist keeps tracking and loss."""
    ok = [r for r in rows if r.get("vi_rate") is not None
          and float(r.get("kept_min", -math.inf)) >= t.improvement_kept
          and bool(r.get("holds_where_baseline_fails")) and loss_ok(r, reference)]
    if not ok:
        return None
    return max(ok, key=lambda r: (float(r.get("sim_delay_min_s", -math.inf)),
                                  sum(float(r.get(f"{lp}_pm_deg", -math.inf)) for lp in LOOPS)))


def shortfalls(row: Mapping[str, Any], t: Targets) -> list[str]:
    """The requirements ``row`` misses, each with its value and the target (plain words)."""
    out = []
    for lp in LOOPS:
        up, lo = float(row.get(f"{lp}_gm_upper_dB", math.nan)), float(
            row.get(f"{lp}_gm_lower_dB", math.nan))
        if not up >= t.gain_margin_dB:
            out.append(f"upper gain margin at the {lp} break {up:.3g} dB (target "
                       f"{t.gain_margin_dB:g}, {t.gain_margin_dB - up:.3g} dB short)")
        if not lo <= -t.gain_margin_dB:
            out.append(f"lower gain margin at the {lp} break {lo:.3g} dB (target "
                       f"{-t.gain_margin_dB:g}, {lo + t.gain_margin_dB:.3g} dB short)")
        pm = float(row.get(f"{lp}_pm_deg", math.nan))
        if not pm >= t.phase_margin_deg:
            out.append(f"phase margin at the {lp} break {pm:.3g} deg (target "
                       f"{t.phase_margin_deg:g}, {t.phase_margin_deg - pm:.3g} deg short)")
    dm = float(row.get("sim_delay_min_s", math.nan))
    if not dm >= t.delay_margin_s:
        where = [s for s in ("I", "II", "III", "IV")
                 if float(row.get(f"{s}_sim_delay_s", math.inf)) < t.delay_margin_s]
        out.append(f"simulated delay margin {dm:.2f} s in {', '.join(where)} (target "
                   f"{t.delay_margin_s:g} s, {t.delay_margin_s - dm:.2f} s short)")
    kept = float(row.get("kept_min", math.nan))
    if not kept >= t.improvement_kept:
        out.append(f"improvement kept {kept:.3g} in {row.get('kept_cell')} (target "
                   f"{t.improvement_kept:g})")
    if not row.get("holds_where_baseline_fails"):
        out.append("does not hold in V or VI")
    return out
