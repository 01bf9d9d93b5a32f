"""Stage 1: linear margins of a candidate at each loop break, nominal and the design corners.

The loop, its equilibrium, the finite-difference model and the margins are those of
:mod:`cosim.study.envelope.linear` (python-control's ``stability_margins`` on the loop's frequency
response; docs in that module): this module only adds the candidate's start values to a
condition's. A condition of ``[linear_margins.conditions]`` is a set of factors on the plant's
nominal parameters; the candidate's L1 start values are applied on top of the configuration's.

The margins do not depend on ``augmented-sat``'s saturation awareness and allocation: around the
equilibrium no command is near its limit, where these act (the committed
``results/envelope/linear_margins.csv`` has the same numbers for ``augmented`` and
``augmented-sat``); a grid point is linearized once, with its configuration.
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping, Sequence
from concurrent.futures import ProcessPoolExecutor
from multiprocessing import get_context
from typing import Any

import control
import numpy as np
from tqdm import tqdm

from cosim.engine.direct import block_class
from cosim.study.envelope import linear

#: Columns of a linear row (the study's table adds the candidate's columns).
LINEAR_FIELDS = ("condition", "loop", "gain_margin_upper_dB", "gain_margin_lower_dB",
                 "phase_margin_deg", "crossover_rad_s", "delay_margin_s", "closed_loop_stable",
                 "delay_both_s")


def condition_values(condition: str, values: Mapping[str, float]) -> dict[str, float]:
    """The start values of ``condition`` (factors times the plant's nominal parameters, as
    :func:`cosim.study.envelope.linear.build_loop` forms them) with ``values`` on top.

    Raises
    ------
    LinearMarginError
        Unknown condition.
    """
    if condition not in linear.CONDITIONS:
        raise linear.LinearMarginError(f"unknown condition {condition!r} "
                                       f"(one of {', '.join(linear.CONDITIONS)})")
    plant = block_class(_plant_model())
    nominal = {p.name: float(p.start) for p in plant.PARAMETERS}
    out = {key: f * nominal[key.split(".", 1)[1]]
           for key, f in linear.CONDITIONS[condition].items()}
    return {**out, **values}


def _plant_model() -> str:
    from cosim.system.ssp import load_system
    from unitdecl import components_dir

    full = load_system(str(components_dir() / linear.SSD_NAME), require_fmus=False)
    return next(c.model_name for c in full.components if c.name == linear.PLANT)


def loop_model(condition: str, controller: str, loops: str | Sequence[str],
               values: Mapping[str, float]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(A, B, C)`` of the candidate's sampled loop broken at ``loops`` around its equilibrium."""
    sl = linear.build_loop(condition, controller, loops, condition_values(condition, values))
    x, y, f = linear.equilibrium(sl)
    return linear.drop_constant_states(*linear.jacobians(f, x, y))


def margins(controller: str, values: Mapping[str, float], condition: str,
            n_freq: int = linear.N_FREQ, max_delay_steps: int = 60) -> list[dict[str, Any]]:
    """One row per loop break (:data:`LINEAR_FIELDS`) of ``controller`` with ``values`` at
    ``condition``; ``delay_both_s`` is the whole-step delay on both commands that destabilizes
    the linear loop (:func:`cosim.study.envelope.linear.linear_delay_steps`)."""
    both = linear.linear_delay_steps(*loop_model(condition, controller, tuple(linear.LOOPS),
                                                 values), max_steps=max_delay_steps)
    rows = []
    for lp in linear.LOOPS:
        A, B, C = loop_model(condition, controller, lp, values)
        m = linear.margins_of(control.ss(A, B, -C, 0.0, linear.T_S), n_freq=n_freq)
        eig = float(np.abs(np.linalg.eigvals(A + B @ C)).max())
        rows.append({"condition": condition, "loop": lp,
                     "gain_margin_upper_dB": m["gain_margin_upper_dB"],
                     "gain_margin_lower_dB": m["gain_margin_lower_dB"],
                     "phase_margin_deg": m["phase_margin_deg"],
                     "crossover_rad_s": m["crossover_rad_s"],
                     "delay_margin_s": m["delay_margin_s"],
                     "closed_loop_stable": eig <= 1.0 + linear.NEUTRAL_TOL,
                     "delay_both_s": both * linear.T_S})
    return rows


def _all_conditions(job: tuple[str, tuple[tuple[str, float], ...], int]) -> list[dict[str, Any]]:
    controller, values, n_freq = job
    out = []
    for cond in linear.CONDITIONS:
        try:
            out += margins(controller, dict(values), cond, n_freq)
        except linear.LinearMarginError as exc:  # no equilibrium: recorded, not fatal
            out += [{"condition": cond, "loop": lp, "error": str(exc)} for lp in linear.LOOPS]
    return out


def screen(jobs: Sequence[tuple[str, tuple[tuple[str, float], ...]]], n_freq: int,
           workers: int | None = None, progress: bool = True) -> list[list[dict[str, Any]]]:
    """The rows of every ``(controller, values)`` job at every condition, in forked processes
    (``workers``, default one per core); the linearization runs in this machine's processes,
    not on a dask cluster (it needs no FMU)."""
    n = workers or os.cpu_count() or 1
    args = [(c, v, n_freq) for c, v in jobs]
    if n == 1:
        return [_all_conditions(a) for a in tqdm(args, desc="linear", disable=not progress)]
    with ProcessPoolExecutor(n, mp_context=get_context("fork")) as pool:
        return list(tqdm(pool.map(_all_conditions, args), total=len(args), desc="linear",
                         disable=not progress))


def summary(rows: Sequence[Mapping[str, Any]]) -> dict[str, float]:
    """Per loop the worst value over the conditions: the smallest upper gain margin, the
    largest (closest to 0) lower one, the smallest phase margin and linear delay margin; and the
    smallest whole-step delay on both commands (``nan`` where a condition failed)."""
    out: dict[str, float] = {}
    if any("error" in r for r in rows):
        return {k: math.nan for k in ("min_delay_both_s",)}
    for lp in linear.LOOPS:
        mine = [r for r in rows if r["loop"] == lp]
        out[f"{lp}_gm_upper_dB"] = min(float(r["gain_margin_upper_dB"]) for r in mine)
        out[f"{lp}_gm_lower_dB"] = max(float(r["gain_margin_lower_dB"]) for r in mine)
        out[f"{lp}_pm_deg"] = min(float(r["phase_margin_deg"]) for r in mine)
        out[f"{lp}_dm_s"] = min(float(r["delay_margin_s"]) for r in mine)
    out["min_delay_both_s"] = min(float(r["delay_both_s"]) for r in rows)
    out["stable"] = float(all(bool(r["closed_loop_stable"]) for r in rows))
    return out
