"""Authority test of a lost run: could any controller have held the vehicle?

Decided at the **point of no return** (:mod:`cosim.study.no_return`): the first time from which
even the most restoring admissible control (elevator and fuel ratio at either end of their
effective ranges) cannot stop the vehicle's pitch rate before the angle-of-attack limit, from the
vehicle's actual ``alpha``, ``q`` and flexible state. What happens after it says nothing about the
controller; the verdict is made on the interval before it.

On ``[t_nr - 10 s, t_nr + 1 s]`` (the 10 s before the point of no return and the second in which
it is passed; a fault that removes the authority makes the point of no return at the fault
itself, so the interval must include it) the trim of the vehicle (docs/spec.md, section 2,
:func:`hsvl1.trim.solve_trim`: ``V' = gamma' = q' = 0`` for ``(alpha, Phi, delta_e)``) is solved at
every ``stride``-th sample of the run's own trajectory, at the sample's ``(V, h, gamma)`` and with
the coefficients in force then (the logged factors ``eps_*``, ``m_t``, ``Iyy_t``), and its need
is compared with the actuators' effective limits at that time (docs/spec.md, sections 2 and 4)::

    elevator:  |delta_e_trim| <= eff_de(t) de_max
    engine:    eff_Phi(t) Phi_min <= Phi_trim <= eff_Phi(t) Phi_max

The static margin is ``min(eff_de de_max - |delta_e_trim|, eff_Phi Phi_max - Phi_trim,
Phi_trim - eff_Phi Phi_min)`` (negative: no trim within the limits; ``-inf`` where the trim
equations have no solution). The loss is *authority-limited* when the margin stayed negative for
a sustained time (:data:`NO_TRIM_SUSTAIN`) of that interval: the vehicle needed more than its
actuators could give before it was past recovery. It is *controller-lost* otherwise: an
equilibrium the actuators could hold existed up to the point of no return, and the controller
did not reach it.

The verdict is then checked constructively (:func:`cosim.study.no_return.attempt_recovery`): from
the state :data:`RECOVERY_LEAD` before the point of no return, a simple recovery law flies the
run's own vehicle; whether it holds is reported beside the verdict.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from cosim.common.types import ConfigError, RunResult
from cosim.study.no_return import (
    FACTOR_SIGNALS,
    STATE_SIGNALS,
    attempt_recovery,
    coefficients_at,
    effectiveness,
    point_of_no_return,
)
from cosim.study.run_judgment import vehicle_setup
from cosim.study.verdicts import AUTHORITY_LIMITED, CONTROLLER_LOST, UNTESTED
from hsvl1.parameters import VehicleParameters
from hsvl1.trim import TrimError, solve_trim

__all__ = ["AUTHORITY_LIMITED", "CONTROLLER_LOST", "NO_TRIM_SUSTAIN", "Authority",
           "authority_record", "classify", "effectiveness", "static_margins"]

#: Interval before the point of no return on which the verdict is made [s].
HISTORY_WINDOW = 10.0
#: Time without a trim within the limits that makes a loss authority-limited [s]; also how far
#: past the point of no return the interval reaches.
NO_TRIM_SUSTAIN = 1.0
#: How long before the point of no return the recovery law takes over [s].
RECOVERY_LEAD = 1.0
#: How long the recovery law flies [s].
RECOVERY_HORIZON = 30.0


@dataclass(frozen=True)
class Authority:
    """Outcome of :func:`classify`.

    Attributes
    ----------
    verdict : str
        :data:`AUTHORITY_LIMITED` or :data:`CONTROLLER_LOST`.
    t_loss, t_no_return : float
        The departure and the point of no return [s].
    no_trim_s : float
        Longest continuous time without a trim within the limits on the interval
        ``[t_no_return - HISTORY_WINDOW, t_no_return + NO_TRIM_SUSTAIN]`` [s].
    elevator_margin_min, engine_margin_min : float
        Smallest static margins on the interval [rad], [-].
    recovery_holds : bool
        Whether the recovery law held the vehicle from :data:`RECOVERY_LEAD` before ``t_no_return``.
    recovery_t_departure : float or None
        When the recovery attempt departed [s].
    samples : int
        Trims solved.
    """

    verdict: str
    t_loss: float
    t_no_return: float
    no_trim_s: float
    elevator_margin_min: float
    engine_margin_min: float
    recovery_holds: bool
    recovery_t_departure: float | None
    samples: int


def static_margins(V: float, h: float, gamma: float, factors: Mapping[str, float],
                   nominal: VehicleParameters, eff: tuple[float, float],
                   guess: tuple[float, float, float] | None = None
                   ) -> tuple[float, float, tuple[float, float, float] | None]:
    """Elevator and engine static margins at one condition (module docstring).

    Returns
    -------
    elevator, engine, trim
        Margins [rad], [-] (``-inf`` both when no trim exists) and ``(alpha, Phi, delta_e)``
        of the trim (None when none), a good guess for the next sample.
    """
    c = coefficients_at(nominal, factors)
    try:
        tp = solve_trim(V, h, gamma, c) if guess is None else solve_trim(V, h, gamma, c, guess)
    except TrimError:
        return (-math.inf, -math.inf, None)
    eff_Phi, eff_de = eff
    elevator = eff_de * nominal.de_max - abs(tp.delta_e)
    engine = min(eff_Phi * nominal.Phi_max - tp.Phi, tp.Phi - eff_Phi * nominal.Phi_min)
    return (elevator, engine, (tp.alpha, tp.Phi, tp.delta_e))


def _check(result: RunResult, stride: int) -> None:
    name = result.spec.name
    if result.status != "unstable" or result.t_unstable is None:
        raise ConfigError(f"authority test of {name}: the run did not leave the envelope "
                          f"(status {result.status})")
    if stride < 1:
        raise ConfigError(f"authority test: stride must be >= 1, got {stride}")
    if len(result.time) == 0:
        raise ConfigError(f"authority test of {name}: no time series (run with keep_data)")
    missing = [s for s in dict.fromkeys((*STATE_SIGNALS, *FACTOR_SIGNALS)) if not result.has(s)]
    if missing:
        raise ConfigError(f"authority test of {name}: signal(s) {', '.join(missing)} not logged")


def _longest_negative(times: list[float], margins: list[float], spacing: float) -> float:
    """Longest run of consecutive samples with a negative margin, as a duration [s]."""
    best, start = 0.0, None
    for t, m in zip(times, margins, strict=True):
        if m < 0.0:
            start = t if start is None else start
            best = max(best, t - start + spacing)
        else:
            start = None
    return best


def classify(result: RunResult, *, stride: int = 10) -> Authority:
    """Authority test of one lost run along its own trajectory (module docstring).

    Parameters
    ----------
    result : RunResult
        A run with status ``unstable`` and its time series, logging the vehicle's outputs
        (:data:`cosim.study.no_return.STATE_SIGNALS`, ``FACTOR_SIGNALS``).
    stride : int
        Every ``stride``-th sample of the interval is trimmed, >= 1.

    Raises
    ------
    ConfigError
        The run was not lost, has no time series, or lacks a signal (one line naming it).
    """
    _check(result, stride)
    nominal, settings = vehicle_setup(result.spec.start_values)
    t = result.time
    cols = {s: result.signal(s) for s in dict.fromkeys((*STATE_SIGNALS, *FACTOR_SIGNALS))}
    t_loss = float(result.t_unstable or 0.0)  # set: checked by _check
    last = int(np.searchsorted(t, t_loss, side="right")) - 1
    nr = point_of_no_return(result, cols, nominal, settings, last)
    step = result.spec.step
    k_nr = int(np.searchsorted(t, nr.t_no_return - 1e-9))
    first = max(0, k_nr - int(round(HISTORY_WINDOW / step)))
    end = min(last, k_nr + int(round(NO_TRIM_SUSTAIN / step)))
    rows = list(range(end, first - 1, -stride))[::-1]
    guess = None
    el_m, en_m = [], []
    for k in rows:
        factors = {s: float(cols[s][k]) for s in FACTOR_SIGNALS}
        el, en, trim = static_margins(float(cols["V"][k]), float(cols["h"][k]),
                                      float(cols["gamma"][k]), factors, nominal,
                                      effectiveness(settings, float(t[k])), guess)
        guess = trim or guess
        el_m.append(el)
        en_m.append(en)
    no_trim = _longest_negative([float(t[k]) for k in rows],
                                [min(a, b) for a, b in zip(el_m, en_m, strict=True)],
                                stride * step)
    k_rec = max(0, k_nr - int(round(RECOVERY_LEAD / step)))
    rec = attempt_recovery(result, cols, k_rec, RECOVERY_HORIZON)
    return Authority(
        verdict=AUTHORITY_LIMITED if no_trim >= NO_TRIM_SUSTAIN - 1e-9 else CONTROLLER_LOST,
        t_loss=nr.t_loss, t_no_return=nr.t_no_return, no_trim_s=no_trim,
        elevator_margin_min=min(el_m), engine_margin_min=min(en_m),
        recovery_holds=rec.holds, recovery_t_departure=rec.t_departure, samples=len(rows))


def _fmt(x: float, digits: int) -> str:
    return f"{x:.{digits}f}" if math.isfinite(x) else ("-inf" if x < 0 else "inf")


def recovery_text(a: Authority) -> str:
    """``holds`` or ``lost at 231.40 s`` (the recovery attempt)."""
    return "holds" if a.recovery_holds else f"lost at {a.recovery_t_departure:.2f} s"


def authority_record(result: RunResult) -> dict[str, str]:
    """:func:`classify` of a lost run as plain strings
    (:data:`cosim.study.verdicts.RECORD_KEYS`).

    Never raises: a run the test cannot be made on (a signal not logged, no time series) gets
    the verdict :data:`UNTESTED` and the reason under ``authority_error``, so that one bad run
    does not lose a campaign.
    """
    try:
        a = classify(result)
    except (ConfigError, ValueError, ArithmeticError) as exc:
        return {"authority": UNTESTED, "authority_error": " ".join(str(exc).split())}
    return {"authority": a.verdict, "t_no_return": f"{a.t_no_return:.2f}",
            "no_trim_s": f"{a.no_trim_s:.2f}",
            "elevator_margin_min_deg": _fmt(math.degrees(a.elevator_margin_min), 3),
            "engine_margin_min": _fmt(a.engine_margin_min, 4),
            "recovery": recovery_text(a)}
