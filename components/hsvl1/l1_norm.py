"""Numerical check of the L1-norm condition of each L1 loop (seed 3.2.3; Hovakimyan & Cao).

For the scalar loop ``x' = A_m x + b (omega u + theta(t) x + sigma(t))`` with ``|theta| <= L`` and
an unknown ``omega`` in ``[omega_l, omega_u]``, the condition for the L1 reference system to be
stable is (Hovakimyan & Cao, L1 Adaptive Control Theory, sec. 2.2/2.4)::

    lambda = || G(s) ||_L1 * L < 1,    G(s) = H(s) (1 - C(s)),    H(s) = (s - A_m)^-1 b,
    C(s) = omega k D(s) / (1 + omega k D(s))     for every omega in [omega_l, omega_u].

The L1 norm of a stable, strictly proper system is the integral of the absolute value of its impulse
response, computed here on a dense grid (:func:`scipy.signal.impulse`) over a horizon of many
slowest time constants, with an analytic cross-check for the first-order ``C(s)`` (tests).

Reading of the uncertainty bounds (stated in ``results/design.md``): the scalar loops treat the
coupling to the other states (e.g. ``M_alpha alpha`` in the pitch loop) as the bounded time-varying
part ``sigma(t)``; ``L`` bounds only the gap between the loop's own state coefficient ``a``
(``R_V``, ``N_alpha``, ``M_q``) over the scenario box and ``A_m``: ``L = max |a - A_m| /
|b_nominal|``. The box: aerodynamic factors within their 3-sigma range [0.7, 1.3] (the clipping at
0.3 of docs/spec.md, section 4, is only a numerical guard, 7 sigma away), mass and inertia down to
75 %, ``S, cbar, zT`` within [0.8, 1.2], engine effectiveness 80 %, elevator 50 %, speed between the
initial 7702 and the commanded 8502 ft/s.
The input-gain range ``[omega_l, omega_u]`` (actual ``b`` over the nominal ``b`` the loop computes)
follows from the same box, including the modal-inertia factor 0.889 of the pitch channel.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.signal import impulse

from . import design
from .l1_law import ScalarL1Loop, integrator_filter, second_order_filter
from .linearization import dimensional_derivatives
from .parameters import CruiseCondition, VehicleParameters
from .trim import solve_trim

#: Ratio of the fastest commanded to the initial speed (docs/spec.md, section 5): 8502/7702.
_V_RATIO = (7702.0808 + 800.0) / 7702.0808
#: Pitch-channel modal inertia factor Iyy/(Iyy + psi1^2 + psi2^2) (design report).
_MODAL = 5.0e5 / (5.0e5 + 200.0 ** 2 + 150.0 ** 2)


def l1_norm(A: np.ndarray, B: np.ndarray, C: np.ndarray, n_points: int = 200_001,
            horizon: float | None = None) -> float:
    """L1 norm ``int_0^inf |g(t)| dt`` of the impulse response of a stable strictly proper system.

    Parameters
    ----------
    A, B, C : ndarray
        State-space matrices (single input, single output).
    n_points : int
        Grid points of the numerical integration.
    horizon : float, optional
        Integration horizon [s]; default 40 times the slowest time constant.
    """
    A = np.atleast_2d(np.asarray(A, dtype=float))
    B = np.asarray(B, dtype=float).reshape(-1, 1)
    C = np.asarray(C, dtype=float).reshape(1, -1)
    eig = np.linalg.eigvals(A)
    if not np.all(eig.real < 0):
        return math.inf
    if horizon is None:
        horizon = 40.0 / float(np.min(-eig.real))
    t = np.linspace(0.0, horizon, n_points)
    _, g = impulse((A, B, C, np.zeros((1, 1))), T=t)
    return float(np.trapezoid(np.abs(g), t))


def G_state_space(loop: ScalarL1Loop, b: float, omega: float) -> tuple[np.ndarray, np.ndarray,
                                                                        np.ndarray]:
    """State space of ``G(s) = H(s)(1 - C(s))`` with ``H = b/(s - A_m)`` and ``C`` at ``omega``."""
    Ac, Bc, Cc = loop.C_state_space(omega)
    n = Ac.shape[0]
    # v = (1 - C) w ; x' = A_m x + b v
    A = np.zeros((n + 1, n + 1))
    A[:n, :n] = Ac
    A[n, :n] = -b * Cc
    A[n, n] = loop.A_m
    B = np.zeros(n + 1)
    B[:n] = Bc
    B[n] = b
    C = np.zeros(n + 1)
    C[n] = 1.0
    return A, B, C


def first_order_G_l1_norm(A_m: float, wc: float, b: float) -> float:
    """Analytic ``||b s / ((s - A_m)(s + wc))||_L1`` (first-order ``C = wc/(s+wc)``), for tests."""
    a = -A_m
    if abs(wc - a) < 1e-12:
        # g = b e^{-a t}(1 - a t): sign change at t = 1/a
        f = lambda t: (t * math.exp(-a * t))                                      # noqa: E731
        return abs(b) * 2.0 * f(1.0 / a)
    # g(t) = b (wc e^{-wc t} - a e^{-a t}) / (wc - a); one sign change at t* = ln(wc/a)/(wc - a)
    ts = math.log(wc / a) / (wc - a)
    G = lambda t: (math.exp(-a * t) - math.exp(-wc * t)) / (wc - a)               # noqa: E731
    # b G(t) is the antiderivative of g with G(0) = 0 and G(inf) = 0, hence ||g||_1 = 2|b G(t*)|
    return abs(b) * 2.0 * abs(G(ts))


@dataclass(frozen=True)
class LoopCheck:
    """Result of the L1-norm condition of one loop."""

    name: str
    A_m: float
    k: float
    filter: str
    b_nominal: float
    a_range: tuple[float, float]
    omega_range: tuple[float, float]
    L: float
    G_norm_worst: float
    omega_worst: float
    lam: float
    lam_nominal: float

    @property
    def satisfied(self) -> bool:
        """``lambda < 1``."""
        return self.lam < 1.0


def _check(name: str, loop: ScalarL1Loop, b: float, a_range: tuple[float, float],
           omega_range: tuple[float, float]) -> LoopCheck:
    L = max(abs(a - loop.A_m) for a in a_range) / abs(b)
    worst = (0.0, omega_range[0])
    for om in np.linspace(omega_range[0], omega_range[1], 9):
        g = l1_norm(*G_state_space(loop, b, float(om)), n_points=40_001)
        if g > worst[0]:
            worst = (g, float(om))
    g_nom = l1_norm(*G_state_space(loop, b, loop.omega_0), n_points=40_001)
    return LoopCheck(name=name, A_m=loop.A_m, k=loop.k, filter=loop.filt.description,
                     b_nominal=b, a_range=a_range, omega_range=omega_range, L=L,
                     G_norm_worst=worst[0], omega_worst=worst[1], lam=worst[0] * L,
                     lam_nominal=g_nom * L)


def evaluate_design() -> list[LoopCheck]:
    """Evaluate the condition for the three loops of :mod:`hsvl1.design` at the nominal trim."""
    c = VehicleParameters.nominal()
    cc = CruiseCondition()
    tp = solve_trim(cc.V_init, cc.h_init, cc.gamma_init, c)
    x = tp.state
    d = dimensional_derivatives(x[0], x[1], tp.alpha, x[4], tp.Phi, tp.delta_e, c)
    hi_q = _V_RATIO ** 2                           # dynamic pressure at the commanded speed
    geo_hi, geo_lo = 1.2, 0.8
    aero_hi, aero_lo = 1.3, 0.7
    m_lo = 0.75
    out = []
    # velocity: a = R_V = -rho V S C_D/m; omega: R_Phi ~ 1/m, engine effectiveness 0.8
    p = design.VELOCITY
    loop = ScalarL1Loop(p["A_m"], p["k"], p["omega_0"], design.T_S, integrator_filter())
    aV = (d.R_V * geo_lo * aero_lo / _V_RATIO, d.R_V * geo_hi * aero_hi * _V_RATIO / m_lo)
    out.append(_check("velocity", loop, d.R_Phi, aV, (0.8, 1.0 / m_lo)))
    # flight path: a = N_alpha ~ qbar S CL_a/(m V); omega the same factor
    p = design.FLIGHT_PATH
    loop = ScalarL1Loop(p["A_m"], p["k"], p["omega_0"], design.T_S,
                        second_order_filter(p["omega_f"]))
    f_lo = aero_lo * geo_lo
    f_hi = aero_hi * geo_hi / m_lo * _V_RATIO
    aG = (d.N_alpha * f_lo, d.N_alpha * f_hi)
    out.append(_check("flight path", loop, -d.N_alpha, aG, (f_lo, f_hi)))
    # pitch: a = M_q = 0 in every scenario; omega: ce S cbar/Iyy, effectiveness 0.5, modal factor
    p = design.PITCH
    loop = ScalarL1Loop(p["A_m"], p["k"], p["omega_0"], design.T_S,
                        second_order_filter(p["omega_f"]))       # D_q with roll-off (eq. 20)
    om_lo = aero_lo * geo_lo * geo_lo * 0.5 * _MODAL
    om_hi = aero_hi * geo_hi * geo_hi / m_lo * hi_q
    out.append(_check("pitch rate", loop, d.M_delta_e, (0.0, 0.0), (om_lo, om_hi)))
    return out
