"""Trim of the vehicle at a given speed, altitude and flight-path angle (docs/spec.md,
section 2)."""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from . import kernels, model, solver_cache
from .host import import_solver
from .model import IGAMMA, IQ, IV, N_STATES, Coefficients, derivatives, forces
from .parameters import VEHICLE_PARAMETER_NAMES, VehicleParameters

#: Initial guess (alpha [rad], Phi [-], delta_e [rad]) near the nominal trim.
_GUESS = (math.radians(1.6), 0.27, math.radians(12.5))
#: The compiled vehicle kernel, which holds the compiled trim residual (None: not built).
_RK4 = kernels.load("_rk4_kernel")
TRIM_TOLERANCE = 1e-10


class TrimError(RuntimeError):
    """The trim equations have no solution within the model's envelope from the start guess."""


@dataclass(frozen=True)
class TrimPoint:
    """A trimmed equilibrium.

    Attributes
    ----------
    alpha, Phi, delta_e : float
        Trim angle of attack [rad], fuel-to-air ratio [-], elevator deflection [rad].
    eta1, eta2 : float
        Static modal deflections.
    state : tuple of float
        Full 12-element state (see :data:`hsvl1.model.STATE_NAMES`).
    residual : float
        Largest of ``|V'|`` [ft/s^2], ``|gamma'|`` [rad/s], ``|q'|`` [rad/s^2] at the solution.
    """

    alpha: float
    Phi: float
    delta_e: float
    eta1: float
    eta2: float
    state: tuple[float, ...]
    residual: float


def trim_state(V: float, h: float, gamma: float, alpha: float, Phi: float, delta_e: float,
               c: Coefficients | VehicleParameters) -> list[float]:
    """Full state for given trim variables, modes at static equilibrium (``eta_i = N_i/omega_i^2``
    with ``M`` of the current guess, from the modal rows of seed eq. 1 at rest)."""
    _, _, _, M, N1, N2 = forces(V, alpha, h, Phi, delta_e, c)
    eta1 = (N1 - c.psi1 * M / c.Iyy) / c.omega1 ** 2
    eta2 = (N2 - c.psi2 * M / c.Iyy) / c.omega2 ** 2
    x = [0.0] * N_STATES
    x[:] = [V, gamma, alpha + gamma, 0.0, h, eta1, 0.0, eta2, 0.0, Phi, 0.0, delta_e]
    return x


def trim_residual(V: float, h: float, gamma: float, c: Coefficients | VehicleParameters
                  ) -> Callable[[Sequence[float] | np.ndarray], np.ndarray]:
    """The residual :func:`solve_trim` solves at ``(V, h, gamma)``: ``(alpha, Phi, delta_e)`` ->
    ``[V', gamma', q']`` of :func:`hsvl1.model.derivatives` at :func:`trim_state`.

    Its compiled twin (:class:`hsvl1._rk4_kernel.TrimResidual`, bit for bit the same values and
    exceptions, ``tests/core/test_trim_kernel.py``) where the vehicle kernel is in use
    (:data:`hsvl1.model.KERNEL`), else the Python reference below.
    """
    if model.KERNEL == "compiled" and _RK4 is not None:
        compiled: Callable[[Sequence[float] | np.ndarray], np.ndarray] = _RK4.TrimResidual(
            V, h, gamma, c)
        return compiled

    def residual(z: Sequence[float] | np.ndarray) -> np.ndarray:
        alpha, Phi, de = (float(v) for v in z)
        x = trim_state(V, h, gamma, alpha, Phi, de, c)
        dx = derivatives(x, Phi, de, c)
        return np.array([dx[IV], dx[IGAMMA], dx[IQ]])
    return residual


def _coefficient_values(c: Coefficients | VehicleParameters) -> np.ndarray:
    """Every coefficient in force, in :class:`VehicleParameters` field order."""
    return np.array([getattr(c, name) for name in VEHICLE_PARAMETER_NAMES], dtype=float)


def _root(residual: Callable[[np.ndarray], np.ndarray],
          guess: tuple[float, float, float], what: str) -> np.ndarray:
    """``(alpha, Phi, delta_e)`` with ``residual = 0``: :func:`scipy.optimize.root` (``hybr``),
    then up to three Newton polish steps (``what``: the problem, for the message of a host
    without scipy, :func:`hsvl1.host.import_solver`)."""
    root = import_solver("scipy.optimize", what).root

    solution = root(residual, np.asarray(guess, dtype=float), method="hybr",
                    options={"xtol": 1e-14})
    z = solution.x
    # One Newton polish with a finite-difference Jacobian gets the last digits reliably.
    for _ in range(3):
        r = residual(z)
        if np.max(np.abs(r)) < TRIM_TOLERANCE * 1e-2:
            break
        J = np.empty((3, 3))
        for j in range(3):
            dz = np.zeros(3)
            dz[j] = 1e-7 * max(1.0, abs(z[j]))
            J[:, j] = (residual(z + dz) - residual(z - dz)) / (2.0 * dz[j])
        z = z - np.linalg.solve(J, r)
    return np.asarray(z, dtype=float)


def _converged(r: np.ndarray) -> bool:
    """Whether a trim residual is finite and within :data:`TRIM_TOLERANCE`."""
    worst = float(np.max(np.abs(r)))
    return math.isfinite(worst) and worst <= TRIM_TOLERANCE


def solve_trim(V: float, h: float, gamma: float, c: Coefficients | VehicleParameters,
               guess: tuple[float, float, float] = _GUESS) -> TrimPoint:
    """Solve ``V' = gamma' = q' = 0`` for ``(alpha, Phi, delta_e)``, modes at static equilibrium.

    Parameters
    ----------
    V, h, gamma : float
        Speed [ft/s], altitude [ft], flight-path angle [rad].
    c : Coefficients or VehicleParameters
        Coefficients in force (scenario factors included).
    guess : tuple of float
        Start of the root search.

    Returns
    -------
    TrimPoint

    Raises
    ------
    TrimError
        If the solver does not converge to a residual below :data:`TRIM_TOLERANCE`.

    Notes
    -----
    The solution of a problem met before is read from :mod:`hsvl1.solver_cache` (keyed by the
    inputs, the coefficients, the guess and the residual at the guess), bit for bit what the
    solver returned, and used only if it meets :data:`TRIM_TOLERANCE` on the current model
    (else solved afresh).
    """

    residual = trim_residual(V, h, gamma, c)

    key = solver_cache.problem_key(
        "trim", [np.array([V, h, gamma], dtype=float), _coefficient_values(c),
                 np.asarray(guess, dtype=float)], tuple(float(r) for r in residual(guess)))
    what = f"The trim at V={V!r} ft/s, h={h!r} ft, gamma={gamma!r} rad for these parameters"
    z = solver_cache.cached("trim", key, (1, 3),
                            lambda: _root(residual, guess, what).reshape(1, 3),
                            accept=lambda hit: _converged(residual(hit[0])))[0]
    worst = float(np.max(np.abs(residual(z))))
    if not math.isfinite(worst) or worst > TRIM_TOLERANCE:
        raise TrimError(
            f"trim did not converge at V={V!r} ft/s, h={h!r} ft, gamma={gamma!r} rad "
            f"(residual {worst:.3e}): the parameters leave no equilibrium near the start guess")
    alpha, Phi, de = (float(v) for v in z)
    x = trim_state(V, h, gamma, alpha, Phi, de, c)
    return TrimPoint(alpha=alpha, Phi=Phi, delta_e=de, eta1=x[5], eta2=x[7], state=tuple(x),
                     residual=worst)
