"""Linear models of the vehicle at a trim point (seed eqs. 6-8 and the Appendix).

Two independent routes, compared in the tests and in ``results/design.md``:

* :func:`appendix_matrices` - the Appendix's dimensional derivatives, assembled into the 4-state
  ``A_hv, B_hv`` of eqs. 7-8 with ``chi = [d theta, q, d gamma, d V]`` and
  ``u = [d Phi, d delta_e]``;
* :func:`finite_difference_matrices` - central differences of the rigid-body rows of the model
  (:func:`hsvl1.model.derivatives`) with the flexible modes frozen at their static values and the
  actuators bypassed, reordered to the same 4 states;
* :func:`full_jacobian` - central differences of all 12 states, actuators and flexible modes
  included, used for the closed-loop eigenvalues of the design report.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .model import (
    IDE,
    IGAMMA,
    IPHI,
    IQ,
    ITHETA,
    IV,
    N_STATES,
    Coefficients,
    density,
    derivatives,
    dynamic_pressure,
    thrust,
)
from .parameters import VehicleParameters

Params = Coefficients | VehicleParameters


@dataclass(frozen=True)
class DimensionalDerivatives:
    """Dimensional derivatives of the Appendix at one flight condition (units: 1/s^2, 1/s, ...)."""

    M_alpha: float
    M_q: float
    M_V: float
    N_alpha: float
    N_V: float
    R_alpha: float
    R_V: float
    M_Phi: float
    M_delta_e: float
    N_Phi: float
    N_delta_e: float
    R_Phi: float
    R_delta_e: float


def thrust_alpha_derivative(alpha: float, Phi: float, c: Params) -> float:
    """``dT/dalpha`` of seed eq. 2 [lbf/ft/rad]."""
    return (3.0 * (c.beta1 * Phi + c.beta2) * alpha ** 2 + 2.0 * (c.beta3 * Phi + c.beta4) * alpha
            + (c.beta5 * Phi + c.beta6))


def thrust_Phi_derivative(alpha: float, c: Params) -> float:
    """``dT/dPhi`` of seed eqs. 2-3 [lbf/ft]."""
    return c.beta1 * alpha ** 3 + c.beta3 * alpha ** 2 + c.beta5 * alpha + c.beta7


def dimensional_derivatives(V: float, gamma: float, alpha: float, h: float, Phi: float,
                            delta_e: float, c: Params) -> DimensionalDerivatives:
    """Evaluate the Appendix expressions (elements of eqs. 7-8) as printed in the seed.

    ``M_q = 0`` as in the Appendix (the curve fit has no pitch damping).
    """
    rho = density(h, c)
    qbar = dynamic_pressure(V, h, c)
    m, Iyy, S, cbar = c.m, c.Iyy, c.S, c.cbar
    T = thrust(alpha, Phi, c)
    T_a = thrust_alpha_derivative(alpha, Phi, c)
    T_Phi = thrust_Phi_derivative(alpha, c)
    CL = c.CL_a * alpha + c.CL_de * delta_e + c.CL_0
    CD = (c.CD_a2 * alpha ** 2 + c.CD_a * alpha + c.CD_de2 * delta_e ** 2 + c.CD_de * delta_e
          + c.CD_0)
    CM_alpha = c.CM_a2 * alpha ** 2 + c.CM_a * alpha + c.CM_0
    CM_de = c.ce * delta_e
    return DimensionalDerivatives(
        M_alpha=(c.zT * T_a + qbar * S * cbar * (2.0 * c.CM_a2 * alpha + c.CM_a)) / Iyy,
        M_q=0.0,
        M_V=rho * V * S * cbar * (CM_alpha + CM_de) / Iyy,
        N_alpha=(-T_a * math.sin(alpha) - T * math.cos(alpha) - qbar * S * c.CL_a) / (m * V),
        N_V=(T * math.sin(alpha) / (m * V ** 2) - rho * S * CL / (2.0 * m)
             - c.g * math.cos(gamma) / V ** 2),
        R_alpha=((T_a * math.cos(alpha) - T * math.sin(alpha)
                  - qbar * S * (2.0 * c.CD_a2 * alpha + c.CD_a)) / m + c.g * math.cos(gamma)),
        R_V=-rho * V * S * CD / m,
        M_Phi=c.zT * T_Phi / Iyy,
        M_delta_e=qbar * S * cbar * c.ce / Iyy,
        N_Phi=-T_Phi * math.sin(alpha) / (m * V),
        N_delta_e=-qbar * S * c.CL_de / (m * V),
        R_Phi=T_Phi * math.cos(alpha) / m,
        R_delta_e=-qbar * S * (2.0 * c.CD_de2 * delta_e + c.CD_de) / m,
    )


def appendix_matrices(V: float, gamma: float, alpha: float, h: float, Phi: float, delta_e: float,
                      c: Params, *, as_printed: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """``A_hv`` (eq. 7) and ``B_hv`` (eq. 8) from the Appendix.

    The Appendix defines every ``N_x`` as ``-d(gamma')/dx`` (e.g. ``N_alpha`` carries the minus of
    the lift slope), and eq. 7 accounts for that sign on ``N_alpha`` only (``-N_alpha`` in the theta
    column). Placed as printed, ``N_V``, ``N_Phi`` and ``N_delta_e`` therefore enter the gamma row
    with the wrong sign. With ``as_printed=False`` (default) the gamma row is ``-N_x`` throughout,
    which agrees with the finite-difference linearization; ``as_printed=True`` gives eqs. 7-8
    verbatim. The pitch row neglects the modal inertia coupling either way (the seed's residual
    ``F``, eq. 9).
    """
    d = dimensional_derivatives(V, gamma, alpha, h, Phi, delta_e, c)
    n_sign = 1.0 if as_printed else -1.0
    A = np.array([
        [0.0, 1.0, 0.0, 0.0],
        [d.M_alpha, d.M_q, -d.M_alpha, d.M_V],
        [-d.N_alpha, 0.0, d.N_alpha, n_sign * d.N_V],
        [-c.g + d.R_alpha, 0.0, -d.R_alpha, d.R_V],
    ])                                                                                 # eq. 7
    B = np.array([
        [0.0, 0.0],
        [d.M_Phi, d.M_delta_e],
        [n_sign * d.N_Phi, n_sign * d.N_delta_e],
        [d.R_Phi, d.R_delta_e],
    ])                                                                                 # eq. 8
    return A, B


def _rigid_rates(V: float, gamma: float, theta: float, q: float, Phi: float, delta_e: float,
                 x_trim: tuple[float, ...], c: Params) -> np.ndarray:
    """``[theta', q', gamma', V']`` with modes frozen at trim and actuators bypassed."""
    x = list(x_trim)
    x[IV], x[IGAMMA], x[ITHETA], x[IQ], x[IPHI], x[IDE] = V, gamma, theta, q, Phi, delta_e
    dx = derivatives(x, Phi, delta_e, c)
    return np.array([dx[ITHETA], dx[IQ], dx[IGAMMA], dx[IV]])


def finite_difference_matrices(x_trim: tuple[float, ...], c: Params,
                               rel_step: float = 1e-6) -> tuple[np.ndarray, np.ndarray]:
    """Central-difference ``A, B`` of the model in the coordinates of eqs. 6-8.

    Parameters
    ----------
    x_trim : tuple of float
        Trimmed 12-element state (flexible modes stay frozen at their values there).
    c : Coefficients or VehicleParameters
    rel_step : float
        Relative perturbation (absolute ``rel_step`` for quantities near zero).
    """
    V, gamma, theta, q = x_trim[IV], x_trim[IGAMMA], x_trim[ITHETA], x_trim[IQ]
    Phi, de = x_trim[IPHI], x_trim[IDE]
    base = np.array([theta, q, gamma, V, Phi, de])

    def rates(z: np.ndarray) -> np.ndarray:
        return _rigid_rates(z[3], z[2], z[0], z[1], z[4], z[5], x_trim, c)

    jac = np.empty((4, 6))
    for j in range(6):
        step = rel_step * max(1.0, abs(base[j]))
        dz = np.zeros(6)
        dz[j] = step
        jac[:, j] = (rates(base + dz) - rates(base - dz)) / (2.0 * step)
    return jac[:, :4], jac[:, 4:]


def full_jacobian(x_trim: tuple[float, ...], u_trim: tuple[float, float], c: Params,
                  rel_step: float = 1e-6) -> tuple[np.ndarray, np.ndarray]:
    """Central-difference Jacobians of all 12 states w.r.t. state and actuator inputs.

    Returns
    -------
    A : ndarray, shape (12, 12)
    B : ndarray, shape (12, 2)
        Columns: engine input ``Phi_in``, elevator input ``delta_e_in``.
    """
    x0 = np.asarray(x_trim, dtype=float)
    u0 = np.asarray(u_trim, dtype=float)

    def f(x: np.ndarray, u: np.ndarray) -> np.ndarray:
        return np.asarray(derivatives(list(x), float(u[0]), float(u[1]), c))

    A = np.empty((N_STATES, N_STATES))
    for j in range(N_STATES):
        step = rel_step * max(1.0, abs(x0[j]))
        dx = np.zeros(N_STATES)
        dx[j] = step
        A[:, j] = (f(x0 + dx, u0) - f(x0 - dx, u0)) / (2.0 * step)
    B = np.empty((N_STATES, 2))
    for j in range(2):
        step = rel_step * max(1.0, abs(u0[j]))
        du = np.zeros(2)
        du[j] = step
        B[:, j] = (f(x0, u0 + du) - f(x0, u0 - du)) / (2.0 * step)
    return A, B
