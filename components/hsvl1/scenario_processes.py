"""Random and scheduled processes of the test scenarios (seed section 4.1; docs/spec.md, section 4).

All randomness comes from one integer ``seed``: a :class:`numpy.random.SeedSequence` of it is
spawned into independent child streams, one per process, so switching one process on or off never
changes the draws of another, and the same seed gives the same sequence bit for bit.

Readings adopted (docs/spec.md, section 4; each a parameter of :class:`ScenarioSettings`):

* II, aerodynamic uncertainty: the factors ``eps_CL_a, eps_CL_de, eps_CD_a, eps_CM_a, eps_ce`` are
  independent normal processes with mean 1 and standard deviation ``aero_sigma``; a new sample every
  ``aero_corr_time`` seconds (sample ``j`` at ``t = j aero_corr_time``), linearly interpolated in
  between, each sample clipped to [0.3, 1.3].
* III, input disturbances: two normal sequences with 3-sigma values ``Phi_dist_3sigma`` [-] and
  ``delta_e_dist_3sigma`` [rad], one sample ``k`` per sample period ``T_s`` = 0.01 s (held over
  ``[k T_s, (k + 1) T_s)``, whatever the communication step:
  :data:`hsvl1.vehicle.DISTURBANCE_PERIOD`), clipped at 3 sigma.
* IV, parametric variation: ``m(t) = (1 - mass_loss_fraction t/T_sim) m0``, the same for ``Iyy``;
  ``S, cbar, zT`` scaled by constant factors drawn once from a normal with mean 1 and 3-sigma
  ``geometry_3sigma``, clipped to [0.8, 1.2].
* V, reduced control functionality: from ``Phi_fault_time`` the engine receives
  ``Phi_effectiveness`` times the commanded (saturated) ``Phi``; from ``delta_e_fault_time`` the
  elevator actuator receives ``delta_e_effectiveness`` times the commanded (saturated) deflection.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, fields
from typing import Any

import numpy as np

from .sampling import event_onset

#: Clipping range of the aerodynamic factors (docs/spec.md, section 4; Table 2: 3-sigma upper
#: limit 1.3).
AERO_CLIP = (0.3, 1.3)
#: Clipping range of the geometry factors (docs/spec.md, section 4).
GEOMETRY_CLIP = (0.8, 1.2)
#: Number of samples drawn at a time by the lazily extended sequences.
_CHUNK = 512

AERO_FACTOR_NAMES: tuple[str, ...] = ("eps_CL_a", "eps_CL_de", "eps_CD_a", "eps_CM_a", "eps_ce")


@dataclass(frozen=True)
class ScenarioSettings:
    """Switches and sizes of the scenario processes (docs/spec.md, section 1: vehicle
    parameters)."""

    aero_uncertainty: bool = False
    aero_sigma: float = 0.1
    aero_corr_time: float = 1.0
    input_disturbance: bool = False
    Phi_dist_3sigma: float = 0.06
    delta_e_dist_3sigma: float = math.radians(0.2)
    parametric_variation: bool = False
    mass_loss_fraction: float = 0.25
    T_sim: float = 300.0
    geometry_3sigma: float = 0.2
    reduced_control: bool = False
    Phi_effectiveness: float = 0.8
    Phi_fault_time: float = 120.0
    delta_e_effectiveness: float = 0.5
    delta_e_fault_time: float = 200.0
    seed: int = 0

    def fault_onsets(self) -> tuple[float, float]:
        """``(Phi, delta_e)``: the host times from which the effectiveness losses are in force
        (:func:`hsvl1.sampling.event_onset` of the fault times)."""
        return (event_onset(self.Phi_fault_time), event_onset(self.delta_e_fault_time))

    def validate(self) -> None:
        """Refuse meaningless settings.

        Raises
        ------
        ValueError
            Naming the parameter: non-finite values, negative sigmas, a non-positive correlation
            time or ``T_sim``, a mass loss outside [0, 1), an effectiveness outside (0, 1], a
            negative seed.
        """
        for f in fields(self):
            value = getattr(self, f.name)
            if isinstance(value, float) and not math.isfinite(value):
                raise ValueError(f"parameter {f.name} must be finite, got {value!r}")
        for name in ("aero_sigma", "Phi_dist_3sigma", "delta_e_dist_3sigma", "geometry_3sigma"):
            if getattr(self, name) < 0.0:
                raise ValueError(f"parameter {name} must be >= 0, got {getattr(self, name)!r}")
        for name in ("aero_corr_time", "T_sim"):
            if getattr(self, name) <= 0.0:
                raise ValueError(f"parameter {name} must be > 0, got {getattr(self, name)!r}")
        if not 0.0 <= self.mass_loss_fraction < 1.0:
            raise ValueError(
                f"parameter mass_loss_fraction must lie in [0, 1), got {self.mass_loss_fraction!r}")
        for name in ("Phi_effectiveness", "delta_e_effectiveness"):
            value = getattr(self, name)
            if not 0.0 < value <= 1.0:
                raise ValueError(f"parameter {name} must lie in (0, 1], got {value!r}")
        if self.seed < 0:
            raise ValueError(f"parameter seed must be >= 0, got {self.seed!r}")


class _LazyNormalSequence:
    """Clipped normal samples ``s[j]`` of ``width`` channels, drawn in chunks on demand.

    Sample ``j`` depends only on the generator seed and ``j`` (chunks are drawn in order), so the
    sequence does not depend on how far or in which pattern it is read. The samples are kept in
    one float64 buffer that doubles when full (a Python tuple per sample cost about a tenth of a
    scenario VI run); ``self[j]`` gives row ``j`` as Python floats, the same numbers.
    """

    def __init__(self, seed_sequence: np.random.SeedSequence, width: int, mean: float,
                 sigma: float, low: float, high: float) -> None:
        self._rng = np.random.Generator(np.random.PCG64(seed_sequence))
        self._width = width
        self._mean = mean
        self._sigma = sigma
        self._low = low
        self._high = high
        self._buf = np.zeros((0, width))
        self._n = 0

    def __len__(self) -> int:
        """Samples drawn so far."""
        return self._n

    @property
    def array(self) -> np.ndarray:
        """The samples drawn so far as a C-contiguous ``(n, width)`` float64 array (row ``j`` is
        ``self[j]``; read by the compiled kernels, :class:`hsvl1._rk4_kernel.Processes` and
        :class:`hsvl1._processes_kernel.VehicleStep`). A view: valid until the next draw."""
        return self._buf[:self._n]

    def _draw(self) -> None:
        draw = self._rng.normal(self._mean, self._sigma, size=(_CHUNK, self._width))
        np.clip(draw, self._low, self._high, out=draw)
        if self._n + _CHUNK > self._buf.shape[0]:
            grown = np.zeros((max(2 * self._buf.shape[0], self._n + _CHUNK), self._width))
            grown[:self._n] = self._buf[:self._n]
            self._buf = grown
        self._buf[self._n:self._n + _CHUNK] = draw
        self._n += _CHUNK

    def __getitem__(self, j: int) -> tuple[float, ...]:
        while j >= self._n:
            self._draw()
        return tuple(self._buf[j].tolist())

    def get_state(self) -> dict[str, Any]:
        return {"rng": self._rng.bit_generator.state, "samples": self.array.tolist()}

    def set_state(self, state: Mapping[str, Any]) -> None:
        self._rng.bit_generator.state = state["rng"]
        rows = [[float(v) for v in s] for s in state["samples"]]
        self._buf = np.array(rows, dtype=float).reshape(-1, self._width)
        self._n = self._buf.shape[0]


class ScenarioProcesses:
    """Evaluates every scenario process at a time or step index.

    Parameters
    ----------
    settings : ScenarioSettings
        Switches, sizes and seed (validated here).

    Notes
    -----
    Child streams of ``SeedSequence(seed)``: 0 aerodynamic factors, 1 input disturbances,
    2 geometry factors.
    """

    def __init__(self, settings: ScenarioSettings) -> None:
        settings.validate()
        self.settings = settings
        self._fault_onsets = settings.fault_onsets()
        aero_ss, dist_ss, geom_ss = np.random.SeedSequence(settings.seed).spawn(3)
        s = settings
        self._aero = _LazyNormalSequence(aero_ss, len(AERO_FACTOR_NAMES), 1.0, s.aero_sigma,
                                         *AERO_CLIP)
        Phi_sigma = s.Phi_dist_3sigma / 3.0
        de_sigma = s.delta_e_dist_3sigma / 3.0
        # Unit normals clipped at +-3, scaled per channel: clipping at 3 sigma on each channel.
        self._dist = _LazyNormalSequence(dist_ss, 2, 0.0, 1.0, -3.0, 3.0)
        self._dist_scale = (Phi_sigma, de_sigma)
        if s.parametric_variation:
            geom_sigma = s.geometry_3sigma / 3.0
            draw = np.random.Generator(np.random.PCG64(geom_ss)).normal(1.0, geom_sigma, size=3)
            self.geometry_factors: tuple[float, float, float] = tuple(
                float(v) for v in np.clip(draw, *GEOMETRY_CLIP))  # type: ignore[assignment]
        else:
            self.geometry_factors = (1.0, 1.0, 1.0)

    @property
    def aero_sequence(self) -> _LazyNormalSequence:
        """The aerodynamic factor samples (``aero_factors`` interpolates them); the compiled
        kernel reads and extends the same sequence."""
        return self._aero

    @property
    def time_varying(self) -> bool:
        """True when some coefficient changes with time (aerodynamic or parametric processes)."""
        return self.settings.aero_uncertainty or self.settings.parametric_variation

    def aero_factors(self, t: float) -> tuple[float, ...]:
        """``(eps_CL_a, eps_CL_de, eps_CD_a, eps_CM_a, eps_ce)`` at time ``t`` [s] (all 1 when
        off)."""
        if not self.settings.aero_uncertainty:
            return (1.0, 1.0, 1.0, 1.0, 1.0)
        u = max(t, 0.0) / self.settings.aero_corr_time
        j = int(math.floor(u))
        w = u - j
        a = self._aero[j]
        b = self._aero[j + 1]
        return tuple(ai + w * (bi - ai) for ai, bi in zip(a, b, strict=True))

    def mass_inertia_factor(self, t: float) -> float:
        """``m(t)/m0 = Iyy(t)/Iyy0`` (1 when parametric variation is off)."""
        if not self.settings.parametric_variation:
            return 1.0
        return 1.0 - self.settings.mass_loss_fraction * t / self.settings.T_sim

    def disturbances(self, k: int) -> tuple[float, float]:
        """``(d_Phi, d_delta_e)`` held over sample period ``k`` (``[k T_s, (k + 1) T_s)``; zeros
        when off)."""
        if not self.settings.input_disturbance:
            return (0.0, 0.0)
        z = self._dist[k]
        return (z[0] * self._dist_scale[0], z[1] * self._dist_scale[1])

    def effectiveness(self, t: float) -> tuple[float, float]:
        """``(Phi, delta_e)`` actuator effectiveness at time ``t`` (ones when off)."""
        s = self.settings
        if not s.reduced_control:
            return (1.0, 1.0)
        t_Phi, t_de = self._fault_onsets
        return (s.Phi_effectiveness if t >= t_Phi else 1.0,
                s.delta_e_effectiveness if t >= t_de else 1.0)

    def apply(self, coefficients: Any, t: float) -> None:
        """Scale ``coefficients`` (a :class:`hsvl1.model.Coefficients`) to the values in force at
        ``t``."""
        a = self.aero_factors(t)
        mi = self.mass_inertia_factor(t)
        g = self.geometry_factors
        coefficients.scale(eps_CL_a=a[0], eps_CL_de=a[1], eps_CD_a=a[2], eps_CM_a=a[3],
                           eps_ce=a[4], mass_factor=mi, inertia_factor=mi, eps_S=g[0],
                           eps_cbar=g[1], eps_zT=g[2])

    def get_state(self) -> dict[str, Any]:
        """Generator states and samples drawn so far (JSON-serializable)."""
        return {"aero": self._aero.get_state(), "dist": self._dist.get_state()}

    def set_state(self, state: Mapping[str, Any]) -> None:
        """Restore :meth:`get_state`."""
        self._aero.set_state(state["aero"])
        self._dist.set_state(state["dist"])
