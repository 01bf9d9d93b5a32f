"""Why a filter setting changes the margins: the loop's frequency response at each break and
where the L1 filters' bandwidths sit against the flexible modes and the actuators.

The loop transfer is the one of :mod:`cosim.study.envelope.linear` (``L(z) = -C (zI - A)^-1 B``
of the sampled loop broken at one plant input, python-control), evaluated at ``z = e^{j w T_s}``.
The filter bandwidths are those of eq. 21: ``C(s) = omega_0 k / (s + omega_0 k)`` for the
velocity loop (bandwidth ``omega_0 k``), ``C(s) = omega_0 k omega_f / (s^2 + omega_f s + omega_0 k
omega_f)`` for the pitch and flight-path loops (natural frequency ``sqrt(omega_0 k omega_f)``;
:func:`hsvl1.l1_law.second_order_filter`). The plant's frequencies are the vehicle's parameters
(``components/hsvl1/data/parameters.toml``: bending modes ``omega1``, ``omega2``, engine
``omega_e``, elevator ``1/tau_e``).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import control
import numpy as np

from cosim.engine.direct import block_class
from cosim.study.design_study.linear_screen import loop_model
from cosim.study.envelope import linear
from cosim.study.plots import _pyplot, _save
from cosim.study.scenarios import load_scenarios

#: The L1 units and their filter: ``first`` (D = 1/s) or ``second`` order (eq. 21).
FILTERS = {"L1Velocity": "first", "L1Pitch": "second", "L1FlightPath": "second"}


def response(controller: str, values: Mapping[str, float], loop: str, omega: np.ndarray,
             condition: str = "nominal") -> np.ndarray:
    """``L(e^{j w T_s})`` of ``controller`` with ``values`` broken at ``loop`` (complex)."""
    A, B, C = loop_model(condition, controller, loop, values)
    sys = control.ss(A, B, -C, 0.0, linear.T_S)
    return np.asarray(sys(np.exp(1j * omega * linear.T_S)), dtype=complex).reshape(-1)


def filter_parameters(controller: str, values: Mapping[str, float]) -> dict[str, dict[str, float]]:
    """``{unit: {A_m, k, omega_0[, omega_f]}}`` of a configuration: the units' defaults, its
    start values, then ``values``."""
    cfg = load_scenarios().controller(controller)
    starts = {**{k: float(v) for k, v in cfg.start_values.items()
                 if isinstance(v, int | float) and not isinstance(v, bool)}, **values}
    out = {}
    for unit in FILTERS:
        if unit in cfg.drop:
            continue
        params = {p.name: float(p.start) for p in block_class(unit).PARAMETERS
                  if p.name in ("A_m", "k", "omega_0", "omega_f")}
        params.update({k.split(".", 1)[1]: v for k, v in starts.items()
                       if k.split(".", 1)[0] == unit and k.split(".", 1)[1] in params})
        out[unit] = params
    return out


def bandwidth(unit: str, p: Mapping[str, float]) -> float:
    """The filter's bandwidth [rad/s] (eq. 21): ``omega_0 k`` (first order) or the natural
    frequency ``sqrt(omega_0 k omega_f)`` (second order)."""
    if FILTERS[unit] == "first":
        return p["omega_0"] * p["k"]
    return math.sqrt(p["omega_0"] * p["k"] * p["omega_f"])


def filter_gain(unit: str, p: Mapping[str, float], w: float) -> float:
    """``|C(j w)|`` of the unit's filter (eq. 21)."""
    s = complex(0.0, w)
    if FILTERS[unit] == "first":
        a = p["omega_0"] * p["k"]
        return abs(a / (s + a))
    wn2 = p["omega_0"] * p["k"] * p["omega_f"]
    return abs(wn2 / (s * s + p["omega_f"] * s + wn2))


def plant_frequencies() -> dict[str, float]:
    """The vehicle's bending modes and actuator bandwidths [rad/s]."""
    from cosim.study.envelope.linear import PLANT, SSD_NAME
    from cosim.system.ssp import load_system
    from unitdecl import components_dir

    full = load_system(str(components_dir() / SSD_NAME), require_fmus=False)
    model = next(c.model_name for c in full.components if c.name == PLANT)
    p = {q.name: float(q.start) for q in block_class(model).PARAMETERS}
    return {"first bending mode": p["omega1"], "second bending mode": p["omega2"],
            "engine actuator": p["omega_e"], "elevator actuator (1/tau_e)": 1.0 / p["tau_e"]}


def plot_loops(designs: Sequence[tuple[str, str, Mapping[str, float]]], path: Path,
               condition: str = "nominal") -> Path:
    """Bode plots of the loop at both breaks for each ``(label, controller, values)``, with the
    plant's frequencies and the designs' filter bandwidths marked."""
    plt = _pyplot()
    omega = np.logspace(-1, math.log10(math.pi / linear.T_S), 600)[:-1]
    fig, axes = plt.subplots(2, len(linear.LOOPS), figsize=(12, 7), sharex=True)
    marks = plant_frequencies()
    unit_of = {"Phi": "L1Velocity", "delta_e": "L1Pitch"}   # the filter nearest each break
    for col, lp in enumerate(linear.LOOPS):
        for label, ctrl, values in designs:
            L = response(ctrl, values, lp, omega, condition)
            line, = axes[0][col].semilogx(omega, 20 * np.log10(np.abs(L)), label=label, lw=1.2)
            axes[1][col].semilogx(omega, np.degrees(np.unwrap(np.angle(L))), lw=1.2)
            filt = filter_parameters(ctrl, values).get(unit_of[lp])
            if filt is not None:  # dashed, in the design's colour: its filter's bandwidth
                axes[0][col].axvline(bandwidth(unit_of[lp], filt), color=line.get_color(),
                                     lw=0.9, ls="--")
        by_w: dict[float, list[str]] = {}
        for name, w in marks.items():
            by_w.setdefault(w, []).append(name)
        lowest = min(by_w)
        for w, names in by_w.items():  # the lowest frequency's label left of its line
            for row in (0, 1):
                axes[row][col].axvline(w, color="grey", lw=0.7, ls=":")
            axes[0][col].annotate(" / ".join(names), (w, 0.97), xycoords=("data", "axes fraction"),
                                  rotation=90, fontsize=6, va="top",
                                  ha="right" if w == lowest else "left")
        axes[0][col].axhline(0.0, color="k", lw=0.7)
        axes[0][col].set_title(f"loop broken at {linear.LOOPS[lp]} ({condition})", fontsize=10)
        axes[0][col].set_ylabel("|L| [dB]")
        axes[1][col].set_ylabel("phase of L [deg]")
        axes[1][col].set_xlabel("frequency [rad/s]")
        for row in (0, 1):
            axes[row][col].grid(True, which="both", alpha=0.25)
    axes[0][0].legend(fontsize=8)
    fig.suptitle("Loop frequency responses at the plant inputs (dotted: bending modes, "
                 "actuators; dashed: the L1 filter's bandwidth, velocity left, pitch right)",
                 fontsize=10)
    fig.tight_layout()
    return _save(fig, path)


def loop_table(designs: Sequence[tuple[str, str, Mapping[str, float]]],
               condition: str = "nominal") -> list[dict[str, Any]]:
    """Per design and loop break: the margins (:func:`cosim.study.envelope.linear.margins_of`),
    ``|L|`` at the plant's frequencies, and per L1 unit its bandwidth and ``|C|`` at the first
    bending mode (the rows of the design report's section 7)."""
    marks = plant_frequencies()
    omega = np.array(list(marks.values()))
    out = []
    for label, ctrl, values in designs:
        filters = filter_parameters(ctrl, values)
        for lp in linear.LOOPS:
            A, B, C = loop_model(condition, ctrl, lp, values)
            m = linear.margins_of(control.ss(A, B, -C, 0.0, linear.T_S))
            L = response(ctrl, values, lp, omega, condition)
            out.append({"design": label, "loop": lp, **m,
                        "gain_at": {n: 20 * math.log10(abs(x)) for n, x in
                                    zip(marks, L, strict=True)},
                        "filters": {u: {"bandwidth": bandwidth(u, p),
                                        "at_bending_dB": 20 * math.log10(
                                            filter_gain(u, p, marks["first bending mode"]))}
                                    for u, p in filters.items()}})
    return out
