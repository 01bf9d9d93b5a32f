"""The point of no return of a lost run, and a recovery attempt from shortly before it.

**Point of no return** (docs/judgment.md). A run that departs in angle of attack (``|alpha|``
beyond the envelope's limit ``alpha_lim``) departs to the side ``s = sign(alpha)`` at the loss.
At a sample ``t_k`` of its own trajectory, with the vehicle's actual state (``alpha``, ``q``,
speed, altitude, flexible modes) and the coefficients in force then (the logged factors
``eps_*``, ``m_t``, ``Iyy_t``), the best restoring pitch acceleration is

    ``a_k = -s * min over the admissible corners of s * q'``

where ``q'`` is the rigid-plus-flexible pitch acceleration of eq. 1 (:func:`hsvl1.model.forces`,
:func:`hsvl1.model.pitch_and_modal_accelerations`) with the elevator at either end of its
effective range (``+-eff_de de_max``) and the fuel ratio at either end of its effective range
(``eff_Phi Phi_min``, ``eff_Phi Phi_max``; the thrust moment ``zT T``). The sample is
*recoverable* if ``a_k > 0`` and the pitch rate can be stopped before the limit:
``s q_k <= 0`` or ``(s q_k)^2 / (2 a_k) < alpha_lim - s alpha_k`` (``alpha' ~ q``: the flight
path's own rate is neglected beside the pitch rate of a departure, and the acceleration is
frozen at its value at ``alpha_k``, which is optimistic because the airframe is statically
unstable, ``CM_a > 0``, so that the true stopping distance is longer). The point of no return
is the first sample from which no sample up to the loss is recoverable. It is a bound from the
physics of the vehicle, independent of any controller.

**Recovery attempt.** From the logged state ``lead`` seconds before the point of no return, the
core vehicle (:class:`hsvl1.vehicle.Vehicle`, the run's own parameters, seed and scenario
processes) is flown for ``horizon`` seconds by a simple recovery law: the commands go to the
trim of the current speed and flight-path angle (solved with the coefficients of that instant)
plus the baseline's state feedback (eq. 11, its pole-placement gain of eq. 10) about that hold
point, both divided by the actuators' effectiveness at the time (the law knows the faults, so
that the loop keeps its designed gain); the vehicle saturates them at its limits as always. The
attempt *holds* if the vehicle stays inside the angle-of-attack envelope for the whole horizon.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from cosim.common.types import RunResult, StartValue
from cosim.study.run_judgment import vehicle_setup
from hsvl1.baseline import design_baseline
from hsvl1.model import Coefficients, forces, pitch_and_modal_accelerations
from hsvl1.parameters import VehicleParameters
from hsvl1.scenario_processes import ScenarioSettings
from hsvl1.trim import TrimError, solve_trim
from hsvl1.vehicle import Vehicle

#: Logged vehicle signals the point of no return and the recovery need.
STATE_SIGNALS = ("V", "gamma", "theta", "q", "h", "eta1", "eta1_dot", "eta2", "eta2_dot",
                 "Phi", "delta_e")
FACTOR_SIGNALS = ("eps_CL_a", "eps_CL_de", "eps_CD_a", "eps_CM_a", "eps_ce", "eps_S",
                  "eps_cbar", "eps_zT", "m_t", "Iyy_t")


def coefficients_at(nominal: VehicleParameters, factors: Mapping[str, float]) -> Coefficients:
    """The coefficients in force given the vehicle's logged factors (docs/spec.md, section 4)."""
    c = Coefficients(nominal)
    c.scale(eps_CL_a=factors["eps_CL_a"], eps_CL_de=factors["eps_CL_de"],
            eps_CD_a=factors["eps_CD_a"], eps_CM_a=factors["eps_CM_a"], eps_ce=factors["eps_ce"],
            mass_factor=factors["m_t"] / nominal.m, inertia_factor=factors["Iyy_t"] / nominal.Iyy,
            eps_S=factors["eps_S"], eps_cbar=factors["eps_cbar"], eps_zT=factors["eps_zT"])
    return c


def effectiveness(settings: ScenarioSettings, t: float) -> tuple[float, float]:
    """``(Phi, delta_e)`` effectiveness at ``t`` (docs/spec.md, section 4, scenario V; the formula
    of :meth:`hsvl1.scenario_processes.ScenarioProcesses.effectiveness`)."""
    if not settings.reduced_control:
        return (1.0, 1.0)
    t_Phi, t_de = settings.fault_onsets()
    return (settings.Phi_effectiveness if t >= t_Phi else 1.0,
            settings.delta_e_effectiveness if t >= t_de else 1.0)


def restoring_acceleration(state: Mapping[str, float], c: Coefficients,
                           nominal: VehicleParameters, eff: tuple[float, float],
                           side: float) -> float:
    """``a_k`` of the module docstring [rad/s^2]: the largest pitch acceleration against
    ``side`` that any admissible corner of the effective actuator ranges gives."""
    alpha = state["theta"] - state["gamma"]
    eff_Phi, eff_de = eff
    best = -math.inf
    for de in (-eff_de * nominal.de_max, eff_de * nominal.de_max):
        for phi in (eff_Phi * nominal.Phi_min, eff_Phi * nominal.Phi_max):
            _T, _L, _D, M, N1, N2 = forces(state["V"], alpha, state["h"], phi, de, c)
            q_dot, _e1, _e2 = pitch_and_modal_accelerations(
                M, state["eta1"], state["eta1_dot"], state["eta2"], state["eta2_dot"], N1, N2, c)
            best = max(best, -side * q_dot)
    return best


def recoverable(state: Mapping[str, float], accel: float, side: float, alpha_lim: float) -> bool:
    """Whether the pitch rate can be stopped before ``alpha_lim`` (module docstring)."""
    if not accel > 0.0:
        return False
    rate = side * state["q"]
    if rate <= 0.0:
        return True
    room = alpha_lim - side * (state["theta"] - state["gamma"])
    return rate * rate / (2.0 * accel) < room


@dataclass(frozen=True)
class NoReturn:
    """Outcome of :func:`point_of_no_return`.

    Attributes
    ----------
    t_no_return : float
        The point of no return [s] (the loss itself when the last sample was recoverable).
    t_loss : float
        The departure [s].
    side : float
        ``+1`` pitch-up departure, ``-1`` pitch-down.
    accel_at_no_return : float
        The best restoring pitch acceleration there [deg/s^2].
    """

    t_no_return: float
    t_loss: float
    side: float
    accel_at_no_return: float


def _state_at(cols: Mapping[str, np.ndarray], k: int) -> dict[str, float]:
    return {s: float(cols[s][k]) for s in STATE_SIGNALS}


def alpha_limit(result: RunResult) -> float:
    """The angle-of-attack limit of the run's envelope [rad] (``alpha`` check in degrees)."""
    for check in result.spec.envelope.checks:
        if check.signal.rpartition(".")[2] == "alpha" and not check.minus:
            return math.radians(check.limit) if check.unit == "deg" else check.limit
    return math.radians(20.0)


def point_of_no_return(result: RunResult, cols: Mapping[str, np.ndarray],
                       nominal: VehicleParameters, settings: ScenarioSettings,
                       last: int) -> NoReturn:
    """The point of no return of a run lost at sample ``last`` (module docstring)."""
    t = result.time
    side = 1.0 if float(cols["theta"][last] - cols["gamma"][last]) >= 0.0 else -1.0
    lim = alpha_limit(result)
    k_pnr, accel = last, math.nan
    for k in range(last, -1, -1):
        state = _state_at(cols, k)
        c = coefficients_at(nominal, {s: float(cols[s][k]) for s in FACTOR_SIGNALS})
        a = restoring_acceleration(state, c, nominal, effectiveness(settings, float(t[k])), side)
        if recoverable(state, a, side, lim):
            break
        k_pnr, accel = k, a
    return NoReturn(float(t[k_pnr]), float(t[last]), side, math.degrees(accel))


@dataclass(frozen=True)
class Recovery:
    """Outcome of :func:`attempt_recovery`.

    Attributes
    ----------
    t_start : float
        Time the recovery law took over [s].
    holds : bool
        True if the vehicle stayed inside the angle-of-attack envelope for the horizon.
    t_departure : float or None
        When it left it [s].
    """

    t_start: float
    holds: bool
    t_departure: float | None


def _vehicle_parameters(start_values: Mapping[str, StartValue], seed: int) -> dict[str, float]:
    names = {v.name for v in Vehicle.PARAMETERS}
    given = {k.rpartition(".")[2]: v for k, v in start_values.items()
             if k.partition(".")[0] == Vehicle.MODEL_NAME}
    params: dict[str, float] = {k: float(v) for k, v in given.items() if k in names}
    if "seed" in names:
        params.setdefault("seed", seed)
    return params


def attempt_recovery(result: RunResult, cols: Mapping[str, np.ndarray], k_start: int,
                     horizon: float = 30.0) -> Recovery:
    """Fly the core vehicle from the logged state at sample ``k_start`` with the recovery law
    (module docstring)."""
    h = result.spec.step
    t0 = float(result.time[k_start])
    vehicle = Vehicle(_vehicle_parameters(result.spec.start_values, result.spec.seed))
    vehicle.initialize()
    state = _state_at(cols, k_start)
    prev = max(0, k_start - 1)
    nxt = min(len(result.time) - 1, k_start + 1)
    phi_dot = float(cols["Phi"][nxt] - cols["Phi"][prev]) / ((nxt - prev) * h or 1.0)
    vehicle.state = [state["V"], state["gamma"], state["theta"], state["q"], state["h"],
                     state["eta1"], state["eta1_dot"], state["eta2"], state["eta2_dot"],
                     state["Phi"], phi_dot, state["delta_e"]]
    vehicle.processes.apply(vehicle.coefficients, t0)
    try:
        hold = solve_trim(state["V"], state["h"], state["gamma"], vehicle.coefficients)
    except TrimError:
        return Recovery(t0, False, t0)
    K = design_baseline().K                                                  # eq. 10
    lim = alpha_limit(result)
    k0 = int(round(t0 / h))
    for j in range(int(round(horizon / h))):
        t = (k0 + j) * h
        V, gamma, theta, q = vehicle.state[0], vehicle.state[1], vehicle.state[2], vehicle.state[3]
        if not abs(theta - gamma) <= lim:
            return Recovery(t0, False, t)
        chi = np.array([theta - (state["gamma"] + hold.alpha), q, gamma - state["gamma"],
                        V - state["V"]])
        du = -K @ chi                                                         # eq. 11
        eff_Phi, eff_de = vehicle.processes.effectiveness(t)
        try:  # the commands that give the trim plus the feedback after the effectiveness
            vehicle.do_step(t, h, [(hold.Phi + float(du[0])) / eff_Phi,
                                   (hold.delta_e + float(du[1])) / eff_de])
        except (ArithmeticError, ValueError, RuntimeError):
            return Recovery(t0, False, t)
    return Recovery(t0, True, None)


def nominal_and_settings(result: RunResult) -> tuple[VehicleParameters, ScenarioSettings]:
    """The run's vehicle parameters and scenario settings (:func:`vehicle_setup`)."""
    return vehicle_setup(result.spec.start_values)
