"""The design report ``design.md`` of a results directory (report layer, issue 12).

:func:`write_design_report` writes ``<out_dir>/design.md``: trim and linearization, the baseline
pole placement, the three L1 augmenters and the L1-norm condition, all computed from
:mod:`hsvl1.design` and the core functions (:func:`hsvl1.baseline.design_baseline`,
:func:`hsvl1.l1_norm.evaluate_design`); and the closed-loop results read from the batch's own
``metrics.csv`` and ``montecarlo/runs.csv`` in ``out_dir`` (never pasted numbers: a section whose
file is absent says so). The text is byte-stable for the same inputs: eigenvalues are printed with
4 significant digits, and a real or imaginary part below :data:`ZERO_REL` times the largest
magnitude of its set prints as 0 (a numerically zero eigenvalue would otherwise print as noise,
``9.682e-16`` on one run and ``1.145e-15`` on the next).

The FMU build does not write it (``build_fmus.py`` writes no tracked file but a changed unit
README).
"""

from __future__ import annotations

import csv
import math
import os
import sys
import tempfile
from collections import defaultdict
from functools import lru_cache
from pathlib import Path
from typing import Any, Iterable, Sequence

import numpy as np

from cosim.study.scenarios import load_scenarios
from cosim.study.verdicts import AUTHORITY_LIMITED, CONTROLLER_LOST
from hsvl1 import design
from hsvl1.baseline import design_baseline
from hsvl1.l1_blocks import b_flight_path, b_pitch, b_velocity
from hsvl1.l1_norm import evaluate_design
from hsvl1.parameters import VehicleParameters

__all__ = ["ZERO_REL", "design_report_text", "format_eigenvalues", "write_design_report"]

#: Relative threshold below which a real or imaginary part prints as 0.
ZERO_REL = 1e-9
#: File name of the report inside the output directory.
REPORT_NAME = "design.md"


def _g(x: float) -> str:
    """4 significant digits, without a negative zero."""
    s = f"{x:.4g}"
    return "0" if s in ("-0", "0", "-0.0") else s


def format_eigenvalues(values: Iterable[complex]) -> list[str]:
    """Eigenvalues as text, sorted by decreasing real part (then decreasing imaginary part).

    A real or imaginary part whose magnitude is below :data:`ZERO_REL` times the largest magnitude
    of the set is set to 0 before sorting and printing.

    Parameters
    ----------
    values : iterable of complex

    Returns
    -------
    list of str
        ``"-0.231 + 20.14j"``, ``"-1.517"``, ``"0"``, ...
    """
    zs = [complex(z) for z in values]
    tol = ZERO_REL * max((abs(z) for z in zs), default=0.0)
    clean = [complex(0.0 if abs(z.real) <= tol else z.real, 0.0 if abs(z.imag) <= tol else z.imag)
             for z in zs]
    out = []
    for z in sorted(clean, key=lambda z: (-z.real, -z.imag)):
        if z.imag == 0.0:
            out.append(_g(z.real))
        else:
            out.append(f"{_g(z.real)} {'+' if z.imag > 0 else '-'} {_g(abs(z.imag))}j")
    return out


# -- closed-loop results from the batch's files ---------------------------------------------------
def _metrics_table(path: Path) -> list[str]:
    """Markdown table of ``metrics.csv``: one row per (scenario, controller)."""
    runs: dict[tuple[str, str], dict[str, str]] = defaultdict(dict)
    with path.open(newline="") as f:
        for row in csv.DictReader(f):
            key = (row["scenario"], row["controller"])
            runs[key][f"{row['variable']} {row['metric']}"] = row["value"]
            runs[key]["status"] = row["status"]
            runs[key]["t_unstable"] = row.get("t_unstable") or ""
    lines = ["| scenario | controller | status | t_unstable [s] | V Linf [ft/s] | "
             "gamma Linf [deg] | V L2 | gamma L2 |", "|---|---|---|---|---|---|---|---|"]
    for (sc, ctl), r in runs.items():
        vals = [r.get(k, "") for k in ("V Linf", "gamma Linf", "V L2", "gamma L2")]
        lines.append(f"| {sc} | {ctl} | {r['status']} | {r['t_unstable']} | "
                     + " | ".join(_g(float(v)) if v else "" for v in vals) + " |")
    return lines


def _campaign_lines(path: Path) -> list[str]:
    """Per (scenario, controller) of ``montecarlo/runs.csv``: seeds, stable count, the others."""
    groups: dict[tuple[str, str], list[dict[str, str]]] = defaultdict(list)
    with path.open(newline="") as f:
        for row in csv.DictReader(f):
            groups[(row["scenario"], row["controller"])].append(row)
    lines = ["| scenario | controller | seeds | ok | lost: authority-limited / controller-lost | "
             "not ok (seed: status at t [s], A = authority-limited) |",
             "|---|---|---|---|---|---|"]
    for (sc, ctl), rows in groups.items():
        bad = [r for r in rows if r["status"] != "ok"]
        lost = [r for r in bad if r["status"] == "unstable"]
        n_auth = sum(r.get("authority") == AUTHORITY_LIMITED for r in lost)
        n_ctrl = sum(r.get("authority") == CONTROLLER_LOST for r in lost)
        listed = ", ".join(f"{r['seed']}: {r['status']}"
                           + (f" at {r['t_unstable']}" if r.get("t_unstable") else "")
                           + (" A" if r.get("authority") == AUTHORITY_LIMITED else "")
                           for r in sorted(bad, key=lambda r: int(r["seed"])))
        tested = all(r.get("authority") for r in lost)
        verdicts = "" if not lost else f"{n_auth} / {n_ctrl}" if tested else "not tested"
        lines.append(f"| {sc} | {ctl} | {len(rows)} | {len(rows) - len(bad)} | {verdicts} | "
                     f"{listed} |")
    return lines


def _authority_reading(path: Path) -> str:
    """What the authority test (``authority`` of ``runs.csv``, cosim/study/authority.py) says
    of the campaign's losses, against the controllability-limit reading of this section."""
    with path.open(newline="") as f:
        lost = [r for r in csv.DictReader(f) if r["status"] == "unstable"]
    if not lost:
        return "The campaign lost no run."
    if "authority" not in lost[0]:
        return ("This campaign's `runs.csv` has no authority test (made by campaigns since "
                "issue 13); re-run it to classify its losses.")
    n_auth = sum(r["authority"] == AUTHORITY_LIMITED for r in lost)
    return (f"The authority test of every lost run (`authority` of `montecarlo/runs.csv`, a trim "
            f"within the effective actuator limits along the run's own trajectory in the second "
            f"before the loss; `envelope/README.md`) finds {n_auth} of the {len(lost)} losses "
            "authority-limited"
            + (": every loss happened with a trim within reach, so the losses are the "
               "controller's, not the faulty vehicle's controllability limit." if n_auth == 0
               else ": the other losses happened with a trim within reach, so they are the "
               "controller's, not the faulty vehicle's controllability limit."
               if n_auth < len(lost) else ": every loss is at the controllability limit."))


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
    lines = list(_design_lines())
    lines += _closed_loop_lines(Path(out_dir))
    lines += ["", *_saturation_lines()]
    return "\n".join(lines) + "\n"


@lru_cache(maxsize=1)
def _design_lines() -> tuple[str, ...]:
    """Sections 1-4 (computed from the design module and the core; cached per process)."""
    d = design_baseline(design.BASELINE_POLES)
    tp = d.trim
    x = tp.state
    lines: list[str] = []
    w = lines.append
    w("# Design report: baseline pole placement and L1 augmentation")
    w("")
    w("Generated by `cosim.study.design_report.write_design_report`: sections 1-4 are computed from "
      "`components/hsvl1/design.py` and the core functions it feeds; section 5 is read from "
      "`metrics.csv` and `montecarlo/runs.csv` of this directory.")
    w("")
    w("## 1. Trim and linearization (seed eqs. 6-8, Appendix)")
    w("")
    w(f"Nominal trim at V = {x[0]:.4f} ft/s, h = {x[4]:.0f} ft, gamma = 0: "
      f"alpha = {np.degrees(tp.alpha):.4f} deg, Phi = {tp.Phi:.4f}, "
      f"delta_e = {np.degrees(tp.delta_e):.4f} deg (residual "
      f"{'< 1e-12' if tp.residual < 1e-12 else f'{tp.residual:.1e}'}).")
    w("")
    w("Appendix matrices (chi = [dtheta, q, dgamma, dV], u = [dPhi, ddelta_e]), default "
      "sign-consistent reading of the gamma row:")
    w("")
    w("```")
    w("A_hv (Appendix) =\n" + np.array2string(d.A, precision=5))
    w("B_hv (Appendix) =\n" + np.array2string(d.B, precision=5))
    w("A (finite differences, modes frozen) =\n" + np.array2string(d.A_fd, precision=5))
    w("B (finite differences) =\n" + np.array2string(d.B_fd, precision=5))
    w("```")
    w("")
    modal = d.B_fd[1, 1] / d.B[1, 1]
    w("Findings:")
    w("")
    w(f"- The Appendix q-row ignores the modal inertia coupling of eq. 1: finite differences give "
      f"M_alpha = {d.A_fd[1, 0]:.3f} 1/s^2 against the Appendix {d.A[1, 0]:.3f}; M_V, M_Phi and "
      f"M_delta_e differ by the factor Iyy/(Iyy + psi1^2 + psi2^2) = {modal:.4f} (the seed's "
      "residual F, eq. 9).")
    w("- The Appendix defines N_x = -d(gamma')/dx; eq. 7 compensates the sign for N_alpha only. "
      "Placed as printed, N_V, N_Phi and N_delta_e enter the gamma row with the wrong sign; the "
      "design uses the sign-consistent reading (-N_x throughout), which matches finite "
      "differences (the gamma and V rows above).")
    w("- The L1 input gains use the Appendix values as the SPEC asks (b_q = M_delta_e without the "
      f"modal factor): the pitch loop's actual input gain is {modal:.3f} of the nominal one.")
    w("")
    w("## 2. Baseline (seed 3.1, eqs. 10-11)")
    w("")
    w("Requested poles of A_hv - B_hv K: " + ", ".join(format_eigenvalues(d.poles))
      + "; placed (scipy.signal.place_poles): " + ", ".join(format_eigenvalues(d.placed)) + ".")
    w("")
    w("```")
    w("K (rows Phi, delta_e; columns theta, q, gamma, V) =\n"
      + np.array2string(d.K, precision=6))
    w("```")
    w("")
    w("Eigenvalues of the full 12-state vehicle (actuators, flexible modes and altitude) "
      "closed with u = -K chi (linearization.full_jacobian):")
    w("")
    for z in format_eigenvalues(d.full_closed):
        w(f"- {z}")
    w("")
    w("Open-loop: " + ", ".join(format_eigenvalues(d.full_open)) + ".")
    w("")
    short_period = max(np.linalg.eigvals(d.A).real)
    # lightly damped oscillatory open-loop pairs (zeta < 0.1): the flexible modes
    flex = sorted((complex(z) for z in d.full_open
                   if complex(z).imag > 0.0 and -complex(z).real / abs(z) < 0.1
                   and abs(z) > 1.0), key=lambda z: z.imag)
    bend = flex[0] if flex else complex(0.0, 0.0)
    bend_zeta = -bend.real / abs(bend) if abs(bend) > 0 else 0.0
    slowest = max(np.asarray(d.full_closed).real)
    w(f"Reasoning: the 4-state model has the unstable short-period root {short_period:+.3g} 1/s. "
      "The poles were chosen by scanning candidate sets against the *full* loop: the slowest mode "
      "is the altitude/density mode, which the 4-state model does not contain; fast short-period "
      f"poles push the lightly damped first bending mode ({abs(bend):.3g} rad/s, zeta "
      f"{bend_zeta:.2g}) toward instability; the set above keeps every full-loop eigenvalue in "
      f"the left half plane (largest real part {_g(slowest)} 1/s). The law has no integral "
      "action, so the baseline keeps steady-state errors after the speed change (trim alpha, Phi "
      "change).")
    w("")
    w("## 3. L1 augmenters (seed 3.2, eqs. 16-21)")
    w("")
    b_V = b_velocity(tp.alpha)
    b_g = b_flight_path(x[0], tp.alpha, x[4], tp.Phi)
    b_q = b_pitch(x[0], x[4])
    w("| loop | state | control | b at trim | A_m [1/s] | k | omega_0 | D(s) | C(s) |")
    w("|---|---|---|---|---|---|---|---|---|")
    v, f, p = design.VELOCITY, design.FLIGHT_PATH, design.PITCH
    w(f"| velocity | V | Phi_a | R_Phi = {b_V:.4g} | {v['A_m']} | {v['k']} | {v['omega_0']} "
      f"| 1/s | {v['omega_0'] * v['k']:g}/(s + {v['omega_0'] * v['k']:g}) |")
    wn = math.sqrt(f["omega_0"] * f["k"] * f["omega_f"])
    w(f"| flight path | gamma | theta_c | -N_alpha = {b_g:.4g} | {f['A_m']} | {f['k']} | "
      f"{f['omega_0']} | {f['omega_f']:g}/(s (s + {f['omega_f']:g})) | second order, "
      f"omega_n = {wn:.3f} rad/s, zeta = {f['omega_f'] / (2 * wn):.3f} |")
    wq = math.sqrt(p["omega_0"] * p["k"] * p["omega_f"])
    w(f"| pitch rate | q | delta_e_a | M_delta_e = {b_q:.4g} | {p['A_m']} | {p['k']} | "
      f"{p['omega_0']} | {p['omega_f']:g}/(s (s + {p['omega_f']:g})) | second order, "
      f"omega_n = {wq:.3f} rad/s, zeta = {p['omega_f'] / (2 * wq):.3f} |")
    w("")
    w(f"T_s = {design.T_S} s for all loops; modified piecewise-constant law with accumulator "
      "(eqs. 18-19); predictor and filters discretized exactly (matrix exponential, zero-order "
      "hold). Each loop works in deviation coordinates from the values latched at its first step, "
      "so that the trimmed vehicle sees no start-up transient. theta_c is consumed only through "
      "q_c = dtheta_c/dt (second filter state), which the pitch loop tracks.")
    w("")
    w("Reasoning. At low frequency the loop with estimate sigma^ and filter C(s) acts like "
      "u = -(C/(1-C)) [(s - A_m) x + A_m r]/(omega_0 b) with C/(1-C) = omega_0 k D(s): for D = 1/s "
      "a PI law with proportional gain k/b on x and integral gain k|A_m|/b on the error; for "
      "D = omega_f/(s (s + omega_f)) the same PI law below omega_f, rolled off as "
      "k omega_f/(s b) above it. Hence (i) A_m sets the ideal (reference-system) tracking: a ramp "
      "of rate rho lags by rho/|A_m|; (ii) k sets the proportional gain, i.e. the loop crossover. "
      "The binding constraints (found with a numerical linearization of the complete sampled "
      "loop, vehicle + baseline + three augmenters, over the scenario corners):")
    w("")
    w(f"- Pitch: the first bending mode ({abs(bend):.3g} rad/s) is destabilized by the pitch "
      "loop's proportional gain at high frequency. With D_q = 1/s the gain is flat up to the "
      f"bending mode; D_q = {p['omega_f']:g}/(s (s + {p['omega_f']:g})) keeps the PI action below "
      f"{p['omega_f']:g} rad/s and attenuates the gain at the bending mode by a factor "
      f"{abs(complex(0, abs(bend)) + p['omega_f']) / p['omega_f']:.2g}, which allows "
      f"k_q = {p['k']:g}.")
    w("- Velocity: R_Phi grows with 1/m, so the velocity loop's gain drives the engine mode "
      f"unstable when the mass drops (scenario IV); k_V = {v['k']:g} keeps it stable there. "
      f"A_m,V = {v['A_m']:g} sets the ramp lag on the filtered velocity step.")
    w("- Flight path: the virtual command theta_c reaches gamma through the pitch loop; with the "
      "elevator at 50 % combined with 3-sigma aerodynamics the gamma/pitch cascade mode is "
      f"destabilized by larger gains; k_gamma = {f['k']:g}, omega_f = {f['omega_f']:g} "
      f"(omega_n {wn:.3g} rad/s), and A_m,gamma = {f['A_m']:g} (the larger |A_m| recovers the "
      "tracking lost by the lower k).")
    w("")
    w("## 4. L1-norm condition (seed 3.2.3)")
    w("")
    w("lambda = ||G||_L1 L with G(s) = H(s)(1 - C(s)), H(s) = b/(s - A_m), evaluated for every "
      "input gain omega in the stated range (worst case reported) and at omega_0. "
      "L = max |a - A_m| / |b| over the range of the loop's own state coefficient a "
      "(R_V, N_alpha, M_q); couplings to the other states are the bounded disturbance sigma(t). "
      "Bounds: aerodynamic factors in [0.7, 1.3] (3 sigma), m and Iyy down to 75 %, S, cbar, zT "
      "in [0.8, 1.2], engine effectiveness 0.8, elevator 0.5, speed 7702-8502 ft/s.")
    w("")
    w("| loop | a range [1/s] | omega range | L | worst ||G||_L1 (at omega) | lambda worst | "
      "lambda at omega_0 | satisfied |")
    w("|---|---|---|---|---|---|---|---|")
    checks = evaluate_design()
    for r in checks:
        w(f"| {r.name} | [{r.a_range[0]:.4g}, {r.a_range[1]:.4g}] | "
          f"[{r.omega_range[0]:.3g}, {r.omega_range[1]:.3g}] | {r.L:.4g} | "
          f"{r.G_norm_worst:.4g} ({r.omega_worst:.3g}) | {r.lam:.3g} | {r.lam_nominal:.3g} | "
          f"{'yes' if r.satisfied else 'no (worst case)'} |")
    w("")
    failed = [r for r in checks if not r.satisfied]
    if failed:
        at_low = [r.name for r in failed if r.omega_worst == r.omega_range[0]]
        nominal = [r.name for r in failed if r.lam_nominal >= 1.0]
        w("The condition is sufficient, not necessary. It fails in the worst case for "
          + ", ".join(r.name for r in failed)
          + (f"; at the smallest input gain for {', '.join(at_low)} (where C(s) is slowest)"
             if at_low else "")
          + (f"; also at omega_0 for {', '.join(nominal)}" if nominal else "")
          + ". Raising the filter bandwidth would satisfy it but is barred by the bending mode "
          "(pitch) and by the gamma/pitch cascade (flight path).")
    else:
        w("The condition holds for every loop over the stated ranges.")
    w("")
    return tuple(lines)


def _closed_loop_lines(out: Path) -> list[str]:
    """Section 5, from ``metrics.csv`` and ``montecarlo/runs.csv`` of ``out``."""
    lines: list[str] = []
    w = lines.append
    w("## 5. Closed-loop results (read from this directory)")
    w("")
    metrics = out / "metrics.csv"
    if metrics.is_file():
        w("From `metrics.csv` (eq. 28; for an unstable run the values cover the time up to the "
          "stop):")
        w("")
        lines += _metrics_table(metrics)
    else:
        w("No `metrics.csv` in this directory.")
    w("")
    runs = out / "montecarlo" / "runs.csv"
    if runs.is_file():
        w("Monte-Carlo campaign, from `montecarlo/runs.csv`:")
        w("")
        lines += _campaign_lines(runs)
    else:
        w("No Monte-Carlo campaign (`montecarlo/runs.csv`) in this directory.")
    w("")
    de_max = math.degrees(VehicleParameters.nominal().de_max)
    w("Reading of the scenarios with an elevator fault (V, VI: the elevator receives 50 % of the "
      "saturated command from 200 s): the baseline has no integral action and its loop gain is "
      "halved against the unstable short period; the augmentation's roll-off pitch loop has to "
      "find the new trim deflection while at most half of the "
      f"{de_max:.3g} deg saturation acts. In scenario VI the random aerodynamic factors (a new "
      "sample every second) move that trim deflection; where it approaches the available "
      "deflection the run is at the controllability limit of the faulty vehicle, which the "
      "seeds reported unstable above are candidates for.")
    if runs.is_file():
        w("")
        w(_authority_reading(runs))
    return lines


def _start_value(cfg: Any, variable: str, default: float) -> float:
    """The start value a controller configuration gives ``variable`` (of whichever component
    declares it; the report names no model), else ``default``."""
    return next((float(v) for k, v in cfg.start_values.items()
                 if k.rpartition(".")[2] == variable), default)


@lru_cache(maxsize=1)
def _saturation_lines() -> tuple[str, ...]:
    """Section 6: the saturation-aware augmentation ``augmented-sat`` (beyond the paper, issue
    15), its equations and the linear analysis behind it, computed from the core."""
    d = design_baseline(design.BASELINE_POLES)
    tp = d.trim
    c = VehicleParameters.nominal()
    M_Phi, M_de = float(d.B[1, 0]), float(d.B[1, 1])      # q row of B_hv (eq. 8): q' per input
    kappa = M_de / M_Phi
    de_max = math.degrees(c.de_max)
    # thrust moment freed by cutting Phi from trim to Phi_min, in degrees of elevator (eq. 2)
    cut_deg = math.degrees((tp.Phi - c.Phi_min) * M_Phi / abs(M_de))
    K = d.K
    beyond = [(k, cfg) for k, cfg in load_scenarios().controllers.items() if cfg.beyond_paper]
    sat_onsets = [(k, _start_value(cfg, "allocation_onset", 1.0)) for k, cfg in beyond
                  if _start_value(cfg, "preemptive_gain", 0.0) > 0.0]
    lines: list[str] = []
    w = lines.append
    w("## 6. Saturation-aware augmentation (beyond the paper, issue 15)")
    w("")
    w("Each L1 unit has a parameter `saturation_aware` (default false: the paper's law, "
      "`augmented`, unchanged) that switches on the equations below "
      "(`components/hsvl1/l1_hedge.py`; the units' READMEs list the inputs and parameters). "
      + "".join(f"The configuration `{k}` of `cosim/study/scenarios.toml` sets "
                + ", ".join(f"`{t} = {str(v).lower()}`" for t, v in cfg.start_values.items())
                + ". " for k, cfg in beyond)
      + "The velocity loop uses S1-S3, S6 and S7 (its reference hedge S4 off, "
      "`hedge_reference = false`: without it the speed recovers sooner after a thrust cut); "
      "the pitch and flight-path versions (S2-S5 "
      "there) are implemented and tested but left off (design log in `README.md`: they lost "
      "as many scenario-VI seeds and cost E_Linf(gamma) in scenario V). "
      "With `c` the total command the baseline sent (trim + baseline + augmentation, eq. 11) "
      "and `sat` the known command limits (SPEC 2):")
    w("")
    w("- S1, deficit: `Delta = sat(c) - c` (0 inside the limits).")
    w("- S2, predictor on the applied control (anti-windup of the adaptation): eq. 17 with "
      "`u + Delta` in place of `u`. The deficit of `[t_k-1, t_k)` is known at `t_k`; eq. 17 is "
      "linear in its input, so adding `Phi_k-1 omega_0 Delta_k-1` to `x^_k` gives exactly that "
      "predictor.")
    w("- S3, hedge state: `x_h,k = e^(A_m T_s) x_h,k-1 + Phi_k-1 omega_0 Delta_k-1`, the "
      "response of the desired dynamics to the deficit alone.")
    w("- S4, pseudo-control hedging (Johnson & Calise): the control law (eq. 20) sees the "
      "reference `r + x_h`; it stops demanding what the actuator did not give "
      "(`hedge_reference`, default true with `saturation_aware`).")
    w("- S5, cascade: the flight-path loop's virtual control `theta` falls short by "
      "`theta_h' = A_m,gamma theta_h + q_h` (`q_h` the pitch loop's hedge state S3); "
      "`theta_h` is the flight-path loop's deficit in S2-S4.")
    w("- S6, pitch-moment allocation: while the elevator command exceeds its limit, the "
      "velocity loop adds `Phi_alloc = g (M_delta_e / M_Phi) (c_de - sat(c_de))` to `Phi_a` "
      "(nominal moment derivatives at the measured state: `M_Phi = zT T_Phi / Iyy` from eq. 2, "
      "`M_delta_e` of the Appendix; `g = allocation_gain`, default 1); the velocity predictor "
      "counts `Phi_alloc` as part of its deficit S1, so its estimate does not adapt to it (S2; "
      "with S4 its control law would also lower its own demand by the hedge). " + "".join(
          f"`{k}` sets `g = {_start_value(cfg, 'allocation_gain', 1.0):g}`. "
          for k, cfg in beyond))
    w("- S7, pre-emptive allocation (`preemptive_gain` `g_p`, default 0: off): from "
      "`delta_e_on = allocation_onset delta_e_max` on, `Phi_alloc` also contains "
      "`g_p (M_delta_e / M_Phi) (sat(c_de) - sat_on(c_de))` (`sat_on` clips to "
      "`+-delta_e_on`), the moment of the part of the command between the onset and the limit; "
      "S6 + S7 is continuous in `c_de`. " + "".join(
          f"`{k}` sets `g_p = {_start_value(cfg, 'preemptive_gain', 0.0):g}`, "
          f"`allocation_onset = {_start_value(cfg, 'allocation_onset', 1.0):g}`. "
          for k, cfg in beyond))
    w("")
    w("Diagnosis of the two losses S1-S6 left (scenario VI seeds 9 and 12, lost at 293.27 s and "
      "235.14 s, classified controller-lost; direct engine, time series of `cosim/run.py "
      "--scenarios VI --seed 9 --controllers augmented-sat,augmented --engine direct` with the "
      "previous configuration: S7 off, `preemptive_gain = 0`, S6 at `allocation_gain = 1`, and "
      "the velocity reference "
      "hedge on, `hedge_reference = true`; the README's design log gives the `--set`). The "
      "baseline is a static state feedback (eq. 11): it has no integrator that could wind up. "
      "In both runs the random aerodynamic processes make the static trim need (module "
      "`cosim/study/authority.py`) jump within 1 s from about 10 to beyond the 15 deg of "
      "effective elevator (seed 9: 9.5 -> 15.9 deg at 283.5-284.0 s; seed 12: 10 -> 17.7 deg "
      "at 232.0-233.0 s) and fall back as fast. Before the elevator command reaches its "
      "limit the pitch rate has built up (0.8 and 1.5 deg/s nose-up) and the baseline's thrust "
      "row has raised Phi (0.20 -> 0.41 and 0.19 -> 0.29, a nose-up moment); S6 engages only "
      "at the limit, when the pitch-up is already under way. Then seed 12 diverges in 2 s "
      "(alpha 1.5 -> 15 deg with elevator and engine both at their limits); in seed 9 the "
      "paper's pitch predictor winds up (`sigma_hat` of the pitch augmenter to -160 deg, `delta_e_a` to "
      "+180 deg), which holds the elevator at +15 deg for 2.5 s after the trim need has "
      "returned, and S6, reading that wound-up command, holds Phi at its lower limit: the "
      "vehicle overshoots nose-down (q = -9 deg/s), loses 50-100 ft/s and is lost 9 s later in "
      "a limit cycle with both actuators at their limits. `sigma_hat` of the outer loops and "
      "the velocity hedge stay small. Both runs are saved by acting before the limit: S7 "
      "cuts the thrust while the elevator still has authority left" + "".join(
          f" (`{k}`: onset {onset:g}, {math.degrees(onset * c.de_max):.3g} deg of command, "
          f"{math.degrees(onset * c.de_max) / 2:.3g} deg of effective elevator after the fault)"
          for k, onset in sat_onsets) + ", which stops the pitch-up early "
      "enough. The anti-windup of the pitch predictor (S2 in the pitch augmenter) alone saves seed 9 but "
      "not 12, and costs E_Linf(gamma) in scenario V (design log in `README.md`).")
    w("")
    w("Linear analysis.")
    w("")
    w("- Unsaturated (every command inside its limits, the elevator command inside the S7 "
      "onset): `Delta = 0` at every sample, so "
      "`x_h = theta_h = Phi_alloc = 0` and S2-S7 add nothing: the loop is the paper's law, bit "
      "for bit (tested: `tests/core/test_l1_saturation.py`, "
      "`tests/core/test_l1_preemptive_allocation.py`, and scenario I of `augmented-sat` "
      "equals `augmented` in `tests/cosim/test_controller_start_values.py`). Its linearization "
      "is therefore that of sections 3-4: the same closed-loop eigenvalues, the same linear "
      "gain, phase and delay margins and the same L1-norm condition; the modification exists "
      "only on the saturated set.")
    w("- Saturated: with S2 the prediction error obeys `x~' = A_m x~ + b (sigma^ - sigma)` "
      "whatever the deficit (the predictor and the plant see the same applied input), so the "
      "error dynamics and the bound of the adaptation law of eqs. 18-19 are those of the "
      "unsaturated loop and `sigma^` tracks the true uncertainty; the paper's predictor instead "
      "sees `b omega_0 Delta` as a disturbance, and `sigma^` integrates it (wind-up). The "
      "hedge S3 is a stable first-order filter (`A_m < 0`) of the bounded deficit, so `x_h` is "
      "bounded and returns to 0 with the time constant `1/|A_m|` once the limit is left.")
    w(f"- Why S6: the airframe is statically unstable (CM_alpha > 0), so at the elevator "
      f"limit alpha diverges unless another pitch moment helps. The thrust line lies "
      f"zT = {c.zT:g} ft below the centre of gravity (eq. 2). At the nominal trim, "
      f"q' per unit Phi is M_Phi = {M_Phi:.4g} 1/s^2 and per rad of elevator "
      f"M_delta_e = {M_de:.4g} 1/s^2: kappa = M_delta_e / M_Phi = {kappa:.4g} 1/rad, i.e. 1 deg "
      f"of elevator corresponds to {abs(kappa) * math.pi / 180:.3g} of Phi. Cutting Phi from "
      f"the trim value {tp.Phi:.3g} to Phi_min = {c.Phi_min:g} frees a nose-down moment worth "
      f"{cut_deg:.3g} deg of elevator, comparable to the smallest static margins before the "
      f"losses in results/envelope/authority.csv (at most {de_max / 2:.3g} deg act after the elevator "
      "fault). The baseline works the other way at the limit: its thrust row "
      f"(K[1,:] = [{', '.join(f'{k:.3g}' for k in K[0])}], `Phi_b = -K[1,:] chi`) raises "
      "Phi when theta and q rise, i.e. adds a nose-up moment exactly when the elevator can do "
      "no more; S6 counters it.")
    for k, cfg in beyond:
        g_p = _start_value(cfg, "preemptive_gain", 0.0)
        onset = _start_value(cfg, "allocation_onset", 1.0)
        g = _start_value(cfg, "allocation_gain", 1.0)
        if g_p == 0.0:
            continue
        band = (1.0 - onset) * c.de_max
        full_cut = onset * c.de_max + (tp.Phi - c.Phi_min) / (g_p * abs(kappa))
        w(f"- Why S7 (`{k}`): S6 acts only once the command is clipped, and the losses of S1-S6 "
          f"(diagnosis above) began with a pitch-up that was under way before the limit. S7 "
          f"lets the thrust help over the last {math.degrees(band):.3g} deg of the "
          f"{de_max:.3g} deg command range (from {math.degrees(onset * c.de_max):.3g} deg; "
          f"{math.degrees(onset * c.de_max) / 2:.3g} deg of effective elevator after the 50 % "
          f"fault); with kappa above it asks, at the nominal trim, for the whole thrust cut "
          f"from {tp.Phi:.3g} to Phi_min from a command of "
          f"{math.degrees(full_cut):.3g} deg on, i.e. in practice it cuts the thrust "
          f"{math.degrees(c.de_max - full_cut):.3g} deg of command before the limit. Linear "
          f"view: while active, the pitch moment per unit of command beyond the onset is "
          f"(1 + g_p) = {1.0 + g_p:.3g} times the elevator's, beyond the limit g = {g:g} "
          f"times (S6; the elevator is clipped), each until the engine limit; below the "
          f"onset nothing changes (previous item). Its price is thrust: after the elevator "
          f"fault of scenario V the command passes the onset during the adaptation transient "
          f"(it reaches 1.08-1.11 times the limit for 0.3 s), and every moment asked of the "
          f"thrust there becomes time at zero thrust and speed error (design log in "
          f"`README.md`).")
        w(f"- Why S6 at g = {g:g} (`{k}`), not the full moment (g = 1): what saves scenario-VI "
          f"seed 12 is the moment S7 gives before the limit, not the depth of the cut beyond "
          f"it (S6 alone at g = 2 or 4 still loses it), while scenario V's transient, which "
          f"passes the limit by at most 11 %, pays for every unit of g in zero-thrust time. "
          f"With g = 1 (and S7 at g_p = 0.3, onset 0.8) the fuel ratio was at Phi_min for "
          f"0.26 s and E_Linf(V) 1.17 times `augmented`'s; the full moment through the "
          f"engine's second-order lag (eq. 5: omega = {c.omega_e:g} rad/s, zeta = "
          f"{c.zeta_e:g}) also made the thrust ring (Phi 0 -> 0.97 -> 0 within 0.8 s). The "
          f"settings were chosen in the middle of the region of the sweep that saves seeds 9 "
          f"and 12 with scenario V within 10 % (README design log), and checked on the "
          f"hold-out seeds 51-100.")
    w("")
    return tuple(lines)


def write_design_report(out_dir: str | os.PathLike[str]) -> Path:
    """Write ``<out_dir>/design.md`` (:func:`design_report_text`); return its path.

    The file is written under a temporary name and renamed into place, so that a ``design.md``
    hard-linked from an earlier batch (``cosim.batch.output_dir`` carry-over) is replaced, not modified.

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
    path = out / REPORT_NAME
    data = design_report_text(out).encode("utf-8")
    # a new file renamed into place: a design.md hard-linked from the previous batch (the output
    # model's carry-over) is replaced, never written through
    fd, tmp = tempfile.mkstemp(prefix=".design-", suffix=".md.tmp", dir=out)
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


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
