"""What the figures mark on a run: its faults and its actuator limits (docs/spec.md, sections 2
and 4; the signal path in :mod:`hsvl1.vehicle`).

The limits are the vehicle's command clips, ``Phi`` in ``[Phi_min, Phi_max]`` and ``delta_e`` in
``[-de_max, de_max]`` (``components/hsvl1/data/parameters.toml``); the clipped command is then
multiplied by the actuator's effectiveness, so after a fault of scenario V (``reduced_control``)
the position the actuator can reach is the limit times the effectiveness: the *effective limit*.
Fault times and effectiveness are the vehicle's declared defaults (``hsvl1.vehicle``'s
``Phi_fault_time``, ``delta_e_fault_time``, ...), overridden by the run's own start values
(scenario, configuration, ``--set``).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from cosim.common.types import RunSpec, StartValue

#: The vehicle's component name in the project's SSDs.
VEHICLE = "HypersonicVehicle"


@dataclass(frozen=True)
class ActuatorFacts:
    """Limits and faults of one run.

    Attributes
    ----------
    Phi_min, Phi_max : float
        Throttle (fuel-to-air ratio) command limits [-].
    de_max : float
        Elevator command limit [rad] (symmetric).
    faults : tuple of (float, str)
        ``(time [s], "engine fault" | "elevator fault")`` of the faults the run has, by time.
    Phi_effectiveness, delta_e_effectiveness : float
        Effectiveness after the respective fault (1 when the run has no fault).
    Phi_fault_time, delta_e_fault_time : float
        Fault times [s] (``inf`` when the run has no fault).
    """

    Phi_min: float
    Phi_max: float
    de_max: float
    faults: tuple[tuple[float, str], ...] = ()
    Phi_effectiveness: float = 1.0
    delta_e_effectiveness: float = 1.0
    Phi_fault_time: float = math.inf
    delta_e_fault_time: float = math.inf

    def limit_steps(self, var: str, t_end: float, degrees: bool = False
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
        """``(t, upper, lower)`` of the effective limit of ``var`` (``"Phi"`` or ``"delta_e"``)
        as steps (``where="post"``) over ``[0, t_end]``; ``lower`` is ``None`` for a lower limit
        that stays at zero (``Phi_min = 0``). ``degrees``: the elevator limit in degrees."""
        if var == "Phi":
            t_f, eff, hi, lo = self.Phi_fault_time, self.Phi_effectiveness, self.Phi_max, \
                self.Phi_min
        else:
            scale = 180.0 / math.pi if degrees else 1.0
            t_f, eff, hi, lo = (self.delta_e_fault_time, self.delta_e_effectiveness,
                                self.de_max * scale, -self.de_max * scale)
        if t_f < t_end:
            t = np.array([0.0, t_f, t_end])
            upper, lower = np.array([hi, hi * eff, hi * eff]), np.array([lo, lo * eff, lo * eff])
        else:
            t, upper, lower = np.array([0.0, t_end]), np.array([hi, hi]), np.array([lo, lo])
        return t, upper, (None if var == "Phi" and lo == 0.0 else lower)


def _vehicle_defaults() -> dict[str, float]:
    from hsvl1.vehicle import Vehicle

    return {v.name: float(v.start) for v in Vehicle.PARAMETERS}


def actuator_facts(spec: RunSpec) -> ActuatorFacts:
    """The :class:`ActuatorFacts` of a run of ``spec``."""
    from hsvl1.parameters import PARAMETER_ENTRIES

    starts: Mapping[str, StartValue] = spec.start_values
    defaults = _vehicle_defaults()

    def value(name: str) -> float:
        return float(starts.get(f"{VEHICLE}.{name}", defaults.get(name, 0.0)))

    lo, hi, de = (float(PARAMETER_ENTRIES[k].value) for k in ("Phi_min", "Phi_max", "de_max"))
    if not value("reduced_control") or VEHICLE in spec.drop:
        return ActuatorFacts(lo, hi, de)
    t_phi, t_de = value("Phi_fault_time"), value("delta_e_fault_time")
    faults = tuple(sorted(((t_phi, "engine fault"), (t_de, "elevator fault"))))
    return ActuatorFacts(lo, hi, de, faults=faults, Phi_effectiveness=value("Phi_effectiveness"),
                         delta_e_effectiveness=value("delta_e_effectiveness"),
                         Phi_fault_time=t_phi, delta_e_fault_time=t_de)
