"""The loss-of-control verdict and the control activity of one run (:mod:`cosim.study.judgment`
applied to a :class:`~cosim.common.types.RunResult`).

The actuator limits are those of the run's own vehicle (the nominal parameters with the run's
start values applied, :func:`vehicle_setup`); the criterion is ``[judgment]`` of the experiment
file (default: the packaged ``scenarios.toml``).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from typing import Any

import numpy as np

from cosim.common.types import RunResult, StartValue
from cosim.study.judgment import (
    DEPARTURE,
    HOLDS,
    Criterion,
    Limits,
    Memo,
    Verdict,
    control_activity,
    exposure,
    judge,
    sensitivity,
)
from hsvl1.parameters import VEHICLE_PARAMETER_NAMES, VehicleParameters
from hsvl1.scenario_processes import ScenarioSettings


def _by_variable(start_values: Mapping[str, StartValue]) -> dict[str, StartValue]:
    """``{"Component.var": x}`` as ``{var: x}`` (the vehicle's variables are unambiguous)."""
    return {k.rpartition(".")[2]: v for k, v in start_values.items()}


def vehicle_setup(start_values: Mapping[str, StartValue]) -> tuple[VehicleParameters,
                                                                     ScenarioSettings]:
    """Nominal vehicle parameters and scenario settings with the run's start values applied."""
    given = _by_variable(start_values)
    nominal = VehicleParameters.nominal()
    changes = {k: float(v) for k, v in given.items() if k in VEHICLE_PARAMETER_NAMES}
    if changes:
        nominal = nominal.with_values(**changes)
    names = {f.name for f in dataclasses.fields(ScenarioSettings)}
    # the start values (bool, int or float, as their variables) become ScenarioSettings fields
    chosen: dict[str, Any] = {k: v for k, v in given.items() if k in names}
    return nominal, ScenarioSettings(**chosen)


def limits_of(start_values: Mapping[str, StartValue]) -> Limits:
    """The actuator position limits of the run's vehicle (``de_max``, ``Phi_min``, ``Phi_max``)."""
    p, _ = vehicle_setup(start_values)
    return Limits(p.de_max, p.Phi_min, p.Phi_max)


def _columns(result: RunResult) -> dict[str, np.ndarray]:
    return {n: result.data[:, i] for i, n in enumerate(result.names)}


def verdict_of(result: RunResult, criterion: Criterion, memo: Memo | None = None) -> Verdict:
    """The verdict of a run with its time series (a departure at ``t_unstable`` if lost);
    ``memo`` keeps what it derived for further judgments of the run (:class:`Memo`)."""
    departed = result.t_unstable if result.status == "unstable" else None
    if result.data.shape[0] == 0:
        return Verdict(DEPARTURE, departed, departed) if departed is not None else Verdict("holds")
    return judge(result.time, _columns(result), limits_of(result.spec.start_values), criterion,
                 departed, memo)


def judgment_record(result: RunResult, criterion: Criterion,
                    with_sensitivity: bool = False) -> dict[str, Any]:
    """The verdict, its times and signal, and the control activity of a run as plain values
    (``info["judgment"]`` of a reduced result); with the verdicts at half and double each
    threshold under ``"sensitivity"`` if asked. The activity of a run that does not hold covers
    the time up to its verdict."""
    memo = Memo()       # the verdict's amplitudes and masks, again for the sensitivity
    v = verdict_of(result, criterion, memo)
    rec: dict[str, Any] = {"verdict": v.reason, "t_verdict": v.t_decided, "t_onset": v.t_onset,
                           "verdict_signal": v.signal}
    if result.data.shape[0]:
        limits = limits_of(result.spec.start_values)
        cols = _columns(result)
        # a run that does not hold: its activity up to the verdict (not the divergence after it)
        end = (len(result.time) if v.t_decided is None
               else int(np.searchsorted(result.time, v.t_decided, side="right")))
        whole = end == len(result.time)     # the verdict's own series: its memo applies
        rec["activity"] = control_activity(result.time[:end],
                                           {k: x[:end] for k, x in cols.items()}, limits,
                                           criterion, memo=memo if whole else None)
        if with_sensitivity:
            departed = result.t_unstable if result.status == "unstable" else None
            rec["sensitivity"] = sensitivity(result.time, cols, limits, criterion, departed,
                                             memo=memo)
            # before a departure: the divergence itself is no evidence about the thresholds
            stop = (len(result.time) if departed is None
                    else int(np.searchsorted(result.time, departed - criterion.window)))
            rec["exposure"] = exposure(result.time[:stop],
                                       {k: x[:stop] for k, x in cols.items()}, limits,
                                       criterion, memo=memo if stop == len(result.time) else None)
    return rec


def holds(result: RunResult) -> bool:
    """True if a (reduced) result holds by the loss-of-control criterion (``info["judgment"]``
    of :data:`~cosim.study.reducers.METRICS_ONLY`); a result judged without it holds unless it
    left the envelope."""
    verdict = (result.info.get("judgment") or {}).get("verdict")
    return verdict == HOLDS if verdict else result.status == "ok"
