"""The design report ``design.md`` of a results directory.

:func:`write_design_report` writes ``<out_dir>/design.md``, the template
``cosim/study/templates/design.md.j2`` (with ``design_saturation.md.j2``, section 6, and
``design_robust.md.j2``, section 7: the robust filter design of the study) rendered over
the context of :func:`design_context` and :func:`closed_loop_context`: trim and linearization, the
baseline pole placement, the three L1 augmenters and the L1-norm condition, all computed from
:mod:`hsvl1.design` and the core functions (:func:`hsvl1.baseline.design_baseline`,
:func:`hsvl1.l1_norm.evaluate_design`); and the closed-loop results read from the batch's own
``metrics.csv`` and ``montecarlo/runs.csv`` in ``out_dir`` (never pasted numbers: a section whose
file is absent says so). The text is byte-stable for the same inputs: eigenvalues are printed with
4 significant digits, and a real or imaginary part below :data:`ZERO_REL` times the largest
magnitude of its set prints as 0 (:func:`cosim.study.rendering.format_eigenvalues`).

The FMU build does not write it (``build_fmus.py`` writes no tracked file but a changed unit
README).
"""

from __future__ import annotations

import csv
import math
import os
import sys
from collections import defaultdict
from collections.abc import Iterable, Sequence
from functools import cache
from pathlib import Path
from typing import Any

import numpy as np

from cosim.common.files import atomic_write
from cosim.study.judgment import row_verdict
from cosim.study.montecarlo import wilson_interval
from cosim.study.rendering import ZERO_REL, format_eigenvalues, render
from cosim.study.scenarios import load_scenarios
from cosim.study.verdicts import AUTHORITY_LIMITED, CONTROLLER_LOST
from hsvl1 import design
from hsvl1.baseline import design_baseline
from hsvl1.l1_blocks import b_flight_path, b_pitch, b_velocity
from hsvl1.l1_norm import evaluate_design
from hsvl1.parameters import VehicleParameters

__all__ = ["ZERO_REL", "closed_loop_context", "design_context", "design_report_text",
           "format_eigenvalues", "write_design_report"]

#: File name of the report inside the output directory.
REPORT_NAME = "design.md"
#: Template of the report (``cosim/study/templates/``).
TEMPLATE = "design.md.j2"
#: The metrics of the closed-loop table, in its column order.
_TABLE_METRICS = ("V Linf", "gamma Linf", "V L2", "gamma L2")


# -- closed-loop results from the batch's files (section 5) --------------------------------------
def metrics_rows(path: Path) -> list[dict[str, Any]]:
    """``metrics.csv`` as one row per (scenario, controller): status, ``t_unstable`` as written,
    and the values of :data:`_TABLE_METRICS` (``None`` where absent)."""
    runs: dict[tuple[str, str], dict[str, str]] = defaultdict(dict)
    with path.open(newline="") as f:
        for row in csv.DictReader(f):
            key = (row["scenario"], row["controller"])
            runs[key][f"{row['variable']} {row['metric']}"] = row["value"]
            runs[key]["status"] = row["status"]
            runs[key]["t_unstable"] = row.get("t_unstable") or ""
    return [{"scenario": sc, "controller": ctl, "status": r["status"],
             "t_unstable": r["t_unstable"],
             "values": [float(r[k]) if r.get(k) else None for k in _TABLE_METRICS]}
            for (sc, ctl), r in runs.items()]


def campaign_rows(path: Path) -> list[dict[str, Any]]:
    """Per (scenario, controller) of ``montecarlo/runs.csv``: seeds, stable count, the losses'
    verdicts (``tested``: every lost run has one) and the runs not ok, by seed."""
    groups: dict[tuple[str, str], list[dict[str, str]]] = defaultdict(list)
    with path.open(newline="") as f:
        for row in csv.DictReader(f):
            groups[(row["scenario"], row["controller"])].append(row)
    out = []
    for (sc, ctl), rows in groups.items():
        bad = sorted((r for r in rows if row_verdict(r) != "holds"), key=lambda r: int(r["seed"]))
        lost = [r for r in bad if r["status"] == "unstable"]
        judged = [r for r in rows if r["status"] != "error"]
        n_bad = sum(r["status"] != "error" for r in bad)
        out.append({
            "scenario": sc, "controller": ctl, "runs": len(rows), "ok": len(rows) - len(bad),
            "rate": n_bad / len(judged) if judged else math.nan,
            "interval": wilson_interval(n_bad, len(judged)),
            "lost": len(lost), "tested": all(r.get("authority") for r in lost),
            "authority_limited": sum(r.get("authority") == AUTHORITY_LIMITED for r in lost),
            "controller_lost": sum(r.get("authority") == CONTROLLER_LOST for r in lost),
            "recovered": sum(r.get("recovery") == "holds" for r in lost),
            "not_ok": [{"seed": r["seed"], "status": row_verdict(r),
                        "t_unstable": r.get("t_verdict") or r.get("t_unstable") or "",
                        "authority_limited": r.get("authority") == AUTHORITY_LIMITED}
                       for r in bad]})
    return out


def loss_counts(path: Path) -> dict[str, Any]:
    """The campaign's lost runs for the authority reading (``authority`` of ``runs.csv``,
    cosim/study/authority.py): how many, whether the campaign has the test, how many are
    authority-limited."""
    with path.open(newline="") as f:
        lost = [r for r in csv.DictReader(f) if r["status"] == "unstable"]
    tested = bool(lost) and "authority" in lost[0]
    return {"lost": len(lost), "tested": tested,
            "authority_limited": sum(r["authority"] == AUTHORITY_LIMITED for r in lost)
            if tested else 0}


def closed_loop_context(out_dir: str | os.PathLike[str]) -> dict[str, Any]:
    """Section 5's context, from ``metrics.csv`` and ``montecarlo/runs.csv`` of ``out_dir``
    (``None`` for a file that is absent)."""
    out = Path(out_dir)
    metrics = out / "metrics.csv"
    runs = out / "montecarlo" / "runs.csv"
    return {"metrics": metrics_rows(metrics) if metrics.is_file() else None,
            "campaign": campaign_rows(runs) if runs.is_file() else None,
            "losses": loss_counts(runs) if runs.is_file() else None,
            "de_max_deg": math.degrees(VehicleParameters.nominal().de_max)}


# -- the design (sections 1-4 and 6) --------------------------------------------------------------
def _flexible_mode(full_open: Iterable[complex]) -> complex:
    """The first bending mode: the slowest lightly damped (zeta < 0.1) oscillatory open-loop pair
    above 1 rad/s (0 if none)."""
    flex = sorted((complex(z) for z in full_open
                   if complex(z).imag > 0.0 and -complex(z).real / abs(z) < 0.1
                   and abs(z) > 1.0), key=lambda z: z.imag)
    return flex[0] if flex else complex(0.0, 0.0)


def _second_order(loop: dict[str, float]) -> tuple[float, float]:
    """Natural frequency and damping of C(s) for D(s) = omega_f/(s (s + omega_f)) (eq. 21)."""
    wn = math.sqrt(loop["omega_0"] * loop["k"] * loop["omega_f"])
    return wn, loop["omega_f"] / (2 * wn)


def _l1_norm_context() -> dict[str, Any]:
    """Section 4: the L1-norm checks and the loops that fail them (worst case, at the smallest
    input gain, at omega_0)."""
    checks = evaluate_design()
    failed = [r for r in checks if not r.satisfied]
    return {"checks": checks, "failed": [r.name for r in failed],
            "failed_at_low": [r.name for r in failed if r.omega_worst == r.omega_range[0]],
            "failed_nominal": [r.name for r in failed if r.lam_nominal >= 1.0]}


@cache
def design_context() -> dict[str, Any]:
    """Sections 1-4's context, computed from the design module and the core (cached per process;
    the section 6 context :func:`saturation_context` included).

    Returns
    -------
    dict
        Numbers (trim, matrices, eigenvalues, gains), the design's loop dictionaries and the
        L1-norm checks; the template formats them.
    """
    d = design_baseline(design.BASELINE_POLES)
    tp = d.trim
    x = tp.state
    bend = _flexible_mode(d.full_open)
    v, f, p = design.VELOCITY, design.FLIGHT_PATH, design.PITCH
    (f_wn, f_zeta), (p_wn, p_zeta) = _second_order(f), _second_order(p)
    return {
        "trim": {"V": x[0], "h": x[4], "alpha_deg": np.degrees(tp.alpha), "Phi": tp.Phi,
                 "delta_e_deg": np.degrees(tp.delta_e), "residual": tp.residual},
        "A": d.A, "B": d.B, "A_fd": d.A_fd, "B_fd": d.B_fd, "K": d.K,
        "M_alpha_fd": d.A_fd[1, 0], "M_alpha": d.A[1, 0], "modal": d.B_fd[1, 1] / d.B[1, 1],
        "poles": d.poles, "placed": d.placed, "full_closed": d.full_closed,
        "full_open": d.full_open,
        "short_period": max(np.linalg.eigvals(d.A).real),
        "bend": abs(bend), "bend_zeta": -bend.real / abs(bend) if abs(bend) > 0 else 0.0,
        "slowest": max(np.asarray(d.full_closed).real),
        "b_V": b_velocity(tp.alpha), "b_g": b_flight_path(x[0], tp.alpha, x[4], tp.Phi),
        "b_q": b_pitch(x[0], x[4]), "v": v, "f": f, "p": p, "T_S": design.T_S,
        "v_pole": v["omega_0"] * v["k"], "f_wn": f_wn, "f_zeta": f_zeta, "p_wn": p_wn,
        "p_zeta": p_zeta,
        # gain attenuation of the roll-off D_q at the bending mode: |j w_b + omega_f| / omega_f
        "bend_attenuation": abs(complex(0, abs(bend)) + p["omega_f"]) / p["omega_f"],
        **_l1_norm_context(), **saturation_context(), **robust_context()}


def robust_context() -> dict[str, Any]:
    """Section 7's context: the robust design of the study (``[study] robust`` of
    ``scenarios.toml``, issue #22) against the baseline and the paper's design: margins and loop
    gain at the bending modes and actuators at both loop breaks (nominal), and where each L1
    filter's bandwidth sits (:mod:`cosim.study.design_study.loop_responses`). ``robust`` is None
    when that configuration is not in the file."""
    from cosim.study.design_study.config import robust_configuration
    from cosim.study.design_study.loop_responses import loop_table, plant_frequencies

    name = robust_configuration()
    if name is None:
        return {"robust": None}
    designs: list[tuple[str, str, dict[str, float]]] = [
        ("baseline", "baseline", {}), ("augmented", "augmented", {}), (name, name, {})]
    cfg = load_scenarios().controller(name)
    return {"robust": {"name": name, "start_values": dict(cfg.start_values),
                       "rows": loop_table(designs), "plant": plant_frequencies()}}


def _start_value(cfg: Any, variable: str, default: float) -> float:
    """The start value a controller configuration gives ``variable`` (of whichever component
    declares it; the report names no model), else ``default``."""
    return next((float(v) for k, v in cfg.start_values.items()
                 if k.rpartition(".")[2] == variable), default)


def _beyond_paper(cfg: Any, name: str, c: VehicleParameters, kappa: float,
                  trim_phi: float) -> dict[str, Any]:
    """One configuration beyond the paper: its start values, the S6/S7 gains and the S7 numbers
    (command band, where the whole thrust cut is asked for)."""
    g_p = _start_value(cfg, "preemptive_gain", 0.0)
    onset = _start_value(cfg, "allocation_onset", 1.0)
    row = {"name": name, "start_values": dict(cfg.start_values), "preemptive_gain": g_p,
           "allocation_onset": onset, "allocation_gain": _start_value(cfg, "allocation_gain", 1.0),
           "onset_command_deg": math.degrees(onset * c.de_max),
           # the elevator's effectiveness is 50 % after the fault of scenarios V, VI
           "onset_effective_deg": math.degrees(onset * c.de_max) / 2}
    if g_p != 0.0:
        full_cut = onset * c.de_max + (trim_phi - c.Phi_min) / (g_p * abs(kappa))
        row.update(band_deg=math.degrees((1.0 - onset) * c.de_max),
                   full_cut_deg=math.degrees(full_cut),
                   before_limit_deg=math.degrees(c.de_max - full_cut), gain_ratio=1.0 + g_p)
    return row


def saturation_context() -> dict[str, Any]:
    """Section 6's context: the saturation-aware augmentation ``augmented-sat`` (beyond the
    paper), the pitch-moment numbers of the linear analysis behind it, and the configurations
    marked ``beyond_paper`` in ``scenarios.toml``."""
    d = design_baseline(design.BASELINE_POLES)
    tp = d.trim
    c = VehicleParameters.nominal()
    M_Phi, M_de = float(d.B[1, 0]), float(d.B[1, 1])      # q row of B_hv (eq. 8): q' per input
    kappa = M_de / M_Phi
    from cosim.study.design_study.config import robust_configuration

    robust = robust_configuration()  # section 7 (it repeats augmented-sat's S1-S7 settings)
    beyond = [_beyond_paper(cfg, k, c, kappa, tp.Phi)
              for k, cfg in load_scenarios().controllers.items() if cfg.beyond_paper
              and k != robust]
    return {
        "vehicle": c, "de_max": math.degrees(c.de_max),
        "de_max_effective": math.degrees(c.de_max) / 2, "M_Phi": M_Phi, "M_de": M_de,
        "kappa": kappa, "Phi_per_deg": abs(kappa) * math.pi / 180, "trim_Phi": tp.Phi,
        # thrust moment freed by cutting Phi from trim to Phi_min, in degrees of elevator (eq. 2)
        "cut_deg": math.degrees((tp.Phi - c.Phi_min) * M_Phi / abs(M_de)),
        "K_thrust": [float(k) for k in d.K[0]], "beyond": beyond,
        "preemptive": [b for b in beyond if b["preemptive_gain"] > 0.0]}


# -- the report -----------------------------------------------------------------------------------
def design_report_text(out_dir: str | os.PathLike[str]) -> str:
    """The Markdown text of ``design.md`` for the results directory ``out_dir``.

    Parameters
    ----------
    out_dir : path-like
        Results directory; its ``metrics.csv`` and ``montecarlo/runs.csv`` (when present) give the
        closed-loop section.

    Returns
    -------
    str
    """
    return render(TEMPLATE, {**design_context(), **closed_loop_context(out_dir)})


def write_design_report(out_dir: str | os.PathLike[str]) -> Path:
    """Write ``<out_dir>/design.md`` (:func:`design_report_text`); return its path.

    The file is written under a temporary name and renamed into place
    (:func:`cosim.common.files.atomic_write`), so that a ``design.md`` hard-linked from an earlier
    batch (``cosim.batch.output_dir`` carry-over) is replaced, not modified.

    Parameters
    ----------
    out_dir : path-like
        The results directory (created if missing).

    Returns
    -------
    pathlib.Path
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    return atomic_write(out / REPORT_NAME, design_report_text(out))


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m cosim.study.design_report [OUT_DIR]`` (default ``results``)."""
    args = list(sys.argv[1:] if argv is None else argv)
    if len(args) > 1 or (args and args[0].startswith("-")):
        print("usage: python -m cosim.study.design_report [OUT_DIR]", file=sys.stderr)
        return 2
    print(write_design_report(args[0] if args else "results"))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
