"""Authority test of a lost run: could any controller have held the vehicle?

For a run that leaves the envelope at ``t_loss``, the trim of the vehicle (docs/spec.md, section 2,
:func:`hsvl1.trim.solve_trim`: ``V' = gamma' = q' = 0`` for ``(alpha, Phi, delta_e)``) is solved
at every sample of the run's own trajectory over ``[t_loss - 10 s, t_loss]``, at the sample's
``(V, h, gamma)`` and with the coefficients in force then: the vehicle's diagnostic outputs
``eps_*`` (aerodynamic and geometry factors, docs/spec.md, section 4) and ``m_t``, ``Iyy_t`` (mass
and
inertia) scale the nominal coefficients (:meth:`hsvl1.model.Coefficients.scale`).

The trim need is compared with the actuators' effective limits at that time (docs/spec.md, sections
2
and 4: the command is saturated, then multiplied by the effectiveness)::

    elevator:  |delta_e_trim| <= eff_de(t) de_max
    engine:    eff_Phi(t) Phi_min <= Phi_trim <= eff_Phi(t) Phi_max

The static margin is ``min(eff_de de_max - |delta_e_trim|, eff_Phi Phi_max - Phi_trim,
Phi_trim - eff_Phi Phi_min)`` (negative: no trim within the limits; ``-inf`` where the trim
equations have no solution at all). The loss is *authority-limited* when no sample of the
second before the loss has a trim within the limits, *controller-lost* when at least one has:
an equilibrium the actuators could hold existed, and the controller did not reach it. The margin
"at the loss" is the largest margin of that last second (so its sign is the classification);
the smallest margin of the preceding 10 s is reported beside it.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from cosim.common.types import ConfigError, RunResult
from cosim.study.run_judgment import vehicle_setup
from cosim.study.verdicts import AUTHORITY_LIMITED, CONTROLLER_LOST, UNTESTED
from hsvl1.model import Coefficients
from hsvl1.parameters import VehicleParameters
from hsvl1.scenario_processes import ScenarioSettings
from hsvl1.trim import TrimError, solve_trim

#: The vehicle's diagnostic outputs read here (OUTPUTS of the core block, :mod:`hsvl1.vehicle`).
STATE_SIGNALS = ("V", "h", "gamma")
FACTOR_SIGNALS = ("eps_CL_a", "eps_CL_de", "eps_CD_a", "eps_CM_a", "eps_ce", "eps_S",
                  "eps_cbar", "eps_zT", "m_t", "Iyy_t")
#: Window of the classification and of the margin history [s].
DECISION_WINDOW = 1.0
HISTORY_WINDOW = 10.0


@dataclass(frozen=True)
class Authority:
    """Outcome of :func:`classify`.

    Attributes
    ----------
    verdict : str
        :data:`AUTHORITY_LIMITED` or :data:`CONTROLLER_LOST`.
    t_loss : float
        Time the envelope was left [s].
    margin_at_loss : float
        Largest static margin over the last :data:`DECISION_WINDOW` [rad-equivalent: the
        smaller of the elevator margin in rad and the engine margin in Phi units; see the
        two entries below].
    margin_min_10s : float
        Smallest static margin over the last :data:`HISTORY_WINDOW`.
    elevator_margin_at_loss, engine_margin_at_loss : float
        The two margins at the sample that gives ``margin_at_loss`` [rad], [-].
    elevator_margin_min_10s, engine_margin_min_10s : float
        Their smallest values over the last :data:`HISTORY_WINDOW`.
    margin_min_1s : float
        Smallest static margin over the last :data:`DECISION_WINDOW` (negative: the trim left
        the limits at some time of the last second, while ``margin_at_loss`` says whether it
        was inside them at any time).
    samples : int
        Trims solved.
    """

    verdict: str
    t_loss: float
    margin_at_loss: float
    margin_min_10s: float
    elevator_margin_at_loss: float
    engine_margin_at_loss: float
    elevator_margin_min_10s: float
    engine_margin_min_10s: float
    margin_min_1s: float
    samples: int


def effectiveness(settings: ScenarioSettings, t: float) -> tuple[float, float]:
    """``(Phi, delta_e)`` effectiveness at ``t`` (docs/spec.md, section 4, scenario V; the formula
    of
    :meth:`hsvl1.scenario_processes.ScenarioProcesses.effectiveness`)."""
    if not settings.reduced_control:
        return (1.0, 1.0)
    return (settings.Phi_effectiveness if t >= settings.Phi_fault_time else 1.0,
            settings.delta_e_effectiveness if t >= settings.delta_e_fault_time else 1.0)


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
    c = Coefficients(nominal)
    c.scale(eps_CL_a=factors["eps_CL_a"], eps_CL_de=factors["eps_CL_de"],
            eps_CD_a=factors["eps_CD_a"], eps_CM_a=factors["eps_CM_a"], eps_ce=factors["eps_ce"],
            mass_factor=factors["m_t"] / nominal.m, inertia_factor=factors["Iyy_t"] / nominal.Iyy,
            eps_S=factors["eps_S"], eps_cbar=factors["eps_cbar"], eps_zT=factors["eps_zT"])
    try:
        tp = solve_trim(V, h, gamma, c) if guess is None else solve_trim(V, h, gamma, c, guess)
    except TrimError:
        return (-math.inf, -math.inf, None)
    eff_Phi, eff_de = eff
    elevator = eff_de * nominal.de_max - abs(tp.delta_e)
    engine = min(eff_Phi * nominal.Phi_max - tp.Phi, tp.Phi - eff_Phi * nominal.Phi_min)
    return (elevator, engine, (tp.alpha, tp.Phi, tp.delta_e))


def classify(result: RunResult, *, stride: int = 10) -> Authority:
    """Authority test of one lost run along its own trajectory (module docstring).

    Parameters
    ----------
    result : RunResult
        A run with status ``unstable`` and its time series (``keep_data`` true), logging the
        vehicle's outputs :data:`STATE_SIGNALS` and :data:`FACTOR_SIGNALS`.
    stride : int
        Every ``stride``-th sample of the history window is trimmed (the last second: every
        sample), >= 1.

    Raises
    ------
    ConfigError
        The run was not lost, has no time series, or lacks a signal (one line naming it).
    """
    name = result.spec.name
    if result.status != "unstable" or result.t_unstable is None:
        raise ConfigError(f"authority test of {name}: the run did not leave the envelope "
                          f"(status {result.status})")
    if stride < 1:
        raise ConfigError(f"authority test: stride must be >= 1, got {stride}")
    if len(result.time) == 0:
        raise ConfigError(f"authority test of {name}: no time series (run with keep_data)")
    missing = [s for s in (*STATE_SIGNALS, *FACTOR_SIGNALS) if not result.has(s)]
    if missing:
        raise ConfigError(f"authority test of {name}: signal(s) {', '.join(missing)} not logged")
    nominal, settings = vehicle_setup(result.spec.start_values)
    t = result.time
    t_loss = float(result.t_unstable)
    last = int(np.searchsorted(t, t_loss, side="right")) - 1
    step = result.spec.step
    first_decision = max(0, last - int(round(DECISION_WINDOW / step)))
    first_history = max(0, last - int(round(HISTORY_WINDOW / step)))
    rows = sorted(set(range(first_history, first_decision, stride)) |
                  set(range(first_decision, last + 1)))
    cols = {s: result.signal(s) for s in (*STATE_SIGNALS, *FACTOR_SIGNALS)}
    margins: dict[int, tuple[float, float]] = {}
    guess = None
    for k in rows:
        factors = {s: float(cols[s][k]) for s in FACTOR_SIGNALS}
        el, en, trim = static_margins(float(cols["V"][k]), float(cols["h"][k]),
                                      float(cols["gamma"][k]), factors, nominal,
                                      effectiveness(settings, float(t[k])), guess)
        guess = trim or guess
        margins[k] = (el, en)
    decision = [k for k in rows if k >= first_decision]
    best = max(decision, key=lambda k: min(margins[k]))
    m_loss = min(margins[best])
    return Authority(
        verdict=CONTROLLER_LOST if m_loss >= 0.0 else AUTHORITY_LIMITED, t_loss=t_loss,
        margin_at_loss=m_loss, margin_min_10s=min(min(m) for m in margins.values()),
        elevator_margin_at_loss=margins[best][0], engine_margin_at_loss=margins[best][1],
        elevator_margin_min_10s=min(m[0] for m in margins.values()),
        engine_margin_min_10s=min(m[1] for m in margins.values()),
        margin_min_1s=min(min(margins[k]) for k in decision), samples=len(rows))


def _fmt(x: float, digits: int) -> str:
    return f"{x:.{digits}f}" if math.isfinite(x) else ("-inf" if x < 0 else "inf")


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
    return {"authority": a.verdict,
            "elevator_margin_at_loss_deg": _fmt(math.degrees(a.elevator_margin_at_loss), 3),
            "engine_margin_at_loss": _fmt(a.engine_margin_at_loss, 4),
            "elevator_margin_min_10s_deg": _fmt(math.degrees(a.elevator_margin_min_10s), 3),
            "engine_margin_min_10s": _fmt(a.engine_margin_min_10s, 4)}
