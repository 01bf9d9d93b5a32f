"""Equations of motion of the curve-fitted flexible vehicle (seed eqs. 1-5), in plain floats.

State vector (index: name, unit)::

    0 V [ft/s]   1 gamma [rad]   2 theta [rad]   3 q [rad/s]   4 h [ft]
    5 eta1       6 eta1_dot      7 eta2          8 eta2_dot
    9 Phi [-]    10 Phi_dot [1/s]  11 delta_e [rad]

The functions here take the *actuator inputs* (the commands after disturbance, saturation and
effectiveness loss, see :mod:`hsvl1.vehicle`) and a :class:`Coefficients` object holding the values
in force at that instant (nominal values times the scenario factors). Plain ``math`` on floats is
used on purpose: for a 12-state model it is several times faster than numpy, and this right-hand
side is the hot path of every simulation. The vehicle's integrator :func:`rk4_hold` runs a compiled
twin of :func:`rk4_hold_python` (``hsvl1/_rk4_kernel.pyx``, Cython) where it is built, bit-identical
to it.

Reading of seed eq. 1 adopted here: the seed prints the cross-coupling term of mode ``i`` as
``psi_i psi_j eta_i''/Iyy``; the derivation from ``q' = (M + psi_1 eta_1'' + psi_2 eta_2'')/Iyy``
and ``eta_i'' + 2 zeta_i omega_i eta_i' + omega_i^2 eta_i = N_i - psi_i q'`` (Parker et al. 2007)
gives the *other* mode, ``psi_i psi_j eta_j''/Iyy``, which is what is implemented (docs/spec.md,
section 2).
"""

from __future__ import annotations

import math
import os
import sys
from collections.abc import Callable
from dataclasses import fields
from typing import Any

from .parameters import VEHICLE_PARAMETER_NAMES, VehicleParameters

STATE_NAMES: tuple[str, ...] = (
    "V", "gamma", "theta", "q", "h", "eta1", "eta1_dot", "eta2", "eta2_dot",
    "Phi", "Phi_dot", "delta_e",
)
N_STATES = len(STATE_NAMES)
IV, IGAMMA, ITHETA, IQ, IH, IETA1, IETA1D, IETA2, IETA2D, IPHI, IPHID, IDE = range(N_STATES)


class Coefficients:
    """Mutable set of model coefficients in force at one instant.

    Starts as a copy of a :class:`~hsvl1.parameters.VehicleParameters`; the scenario processes scale
    some entries in place (aerodynamic factors, mass, inertia, geometry) without allocating.

    Parameters
    ----------
    nominal : VehicleParameters
        Values to start from; also kept as :attr:`nominal` for later rescaling.
    """

    __slots__ = tuple(f.name for f in fields(VehicleParameters)) + ("nominal",)

    # The fields of VehicleParameters, for the type checker (the slots above are what exists;
    # tests/core/test_vehicle_model.py checks that the two lists agree).
    nominal: VehicleParameters
    m: float
    Iyy: float
    S: float
    cbar: float
    zT: float
    g: float
    rho0: float
    h0: float
    hs: float
    CL_a: float
    CL_de: float
    CL_0: float
    CD_a2: float
    CD_a: float
    CD_de2: float
    CD_de: float
    CD_0: float
    CM_a2: float
    CM_a: float
    CM_0: float
    ce: float
    beta1: float
    beta2: float
    beta3: float
    beta4: float
    beta5: float
    beta6: float
    beta7: float
    beta8: float
    zeta1: float
    zeta2: float
    omega1: float
    omega2: float
    psi1: float
    psi2: float
    N1_a2: float
    N1_a: float
    N1_0: float
    N2_a2: float
    N2_a: float
    N2_0: float
    zeta_e: float
    omega_e: float
    Phi_min: float
    Phi_max: float
    tau_e: float
    de_max: float

    def __init__(self, nominal: VehicleParameters) -> None:
        self.nominal = nominal
        for name in VEHICLE_PARAMETER_NAMES:  # the names once: fields() per call cost 5 us
            setattr(self, name, getattr(nominal, name))

    def scale(self, *, eps_CL_a: float = 1.0, eps_CL_de: float = 1.0, eps_CD_a: float = 1.0,
              eps_CM_a: float = 1.0, eps_ce: float = 1.0, mass_factor: float = 1.0,
              inertia_factor: float = 1.0, eps_S: float = 1.0, eps_cbar: float = 1.0,
              eps_zT: float = 1.0) -> None:
        """Set the scaled entries to ``factor * nominal`` (docs/spec.md, section 4; seed eq. 26,
        Table 3)."""
        n = self.nominal
        self.CL_a = eps_CL_a * n.CL_a
        self.CL_de = eps_CL_de * n.CL_de
        self.CD_a = eps_CD_a * n.CD_a
        self.CM_a = eps_CM_a * n.CM_a
        self.ce = eps_ce * n.ce
        self.m = mass_factor * n.m
        self.Iyy = inertia_factor * n.Iyy
        self.S = eps_S * n.S
        self.cbar = eps_cbar * n.cbar
        self.zT = eps_zT * n.zT


def density(h: float, c: Coefficients | VehicleParameters) -> float:
    """Air density [slug/ft^3] at altitude ``h`` [ft] (seed eq. 4)."""
    return c.rho0 * math.exp(-(h - c.h0) / c.hs)


def dynamic_pressure(V: float, h: float, c: Coefficients | VehicleParameters) -> float:
    """Dynamic pressure ``qbar = rho(h) V^2 / 2`` [lbf/ft^2] at speed ``V`` [ft/s], altitude ``h``
    [ft] (density of seed eq. 4)."""
    return 0.5 * density(h, c) * V * V


def thrust(alpha: float, Phi: float, c: Coefficients | VehicleParameters) -> float:
    """Thrust T [lbf/ft] (seed eq. 2, coefficients of seed eq. 3)."""
    return ((c.beta1 * Phi + c.beta2) * alpha ** 3 + (c.beta3 * Phi + c.beta4) * alpha ** 2
            + (c.beta5 * Phi + c.beta6) * alpha + (c.beta7 * Phi + c.beta8))


def forces(V: float, alpha: float, h: float, Phi: float, delta_e: float,
           c: Coefficients | VehicleParameters) -> tuple[float, float, float, float, float, float]:
    """Thrust, lift, drag, pitching moment and generalized modal forces.

    Parameters
    ----------
    V, alpha, h, Phi, delta_e : float
        Speed [ft/s], angle of attack [rad], altitude [ft], fuel-to-air ratio [-], elevator [rad].
    c : Coefficients or VehicleParameters
        Coefficients in force.

    Returns
    -------
    tuple of float
        ``(T, L, D, M, N1, N2)`` in lbf/ft, lbf/ft, lbf/ft, lbf ft/ft, and modal units (seed eq. 2).
    """
    qbar = dynamic_pressure(V, h, c)                                                   # eq. 4
    a2 = alpha * alpha
    CL = c.CL_a * alpha + c.CL_de * delta_e + c.CL_0                                   # eq. 3
    CD = (c.CD_a2 * a2 + c.CD_a * alpha + c.CD_de2 * delta_e * delta_e
          + c.CD_de * delta_e + c.CD_0)                                               # eq. 3
    CM = c.CM_a2 * a2 + c.CM_a * alpha + c.CM_0 + c.ce * delta_e                      # eq. 3
    T = thrust(alpha, Phi, c)                                                         # eq. 2
    L = qbar * c.S * CL                                                               # eq. 2
    D = qbar * c.S * CD                                                               # eq. 2
    M = c.zT * T + qbar * c.S * c.cbar * CM                                           # eq. 2
    N1 = c.N1_a2 * a2 + c.N1_a * alpha + c.N1_0                                       # eq. 2
    N2 = c.N2_a2 * a2 + c.N2_a * alpha + c.N2_0                                       # eq. 2
    return T, L, D, M, N1, N2


def pitch_and_modal_accelerations(M: float, eta1: float, eta1_dot: float, eta2: float,
                                  eta2_dot: float, N1: float, N2: float,
                                  c: Coefficients | VehicleParameters
                                  ) -> tuple[float, float, float]:
    """Solve the coupled rows of seed eq. 1 for ``(q', eta1'', eta2'')``.

    The three rows are linear in the accelerations. With ``k_i = 1 + psi_i^2/Iyy`` and the modal
    right-hand sides ``F_i = -2 zeta_i omega_i eta_i' - omega_i^2 eta_i + N_i - psi_i M/Iyy``::

        k1 eta1'' + (psi1 psi2/Iyy) eta2'' = F1
        (psi1 psi2/Iyy) eta1'' + k2 eta2'' = F2
        q' = (M + psi1 eta1'' + psi2 eta2'') / Iyy

    which is solved in closed form (Cramer's rule on the 2x2 block).
    """
    Iyy = c.Iyy
    p1 = c.psi1
    p2 = c.psi2
    k1 = 1.0 + p1 * p1 / Iyy                                                          # eq. 1
    k2 = 1.0 + p2 * p2 / Iyy                                                          # eq. 1
    k12 = p1 * p2 / Iyy
    F1 = -2.0 * c.zeta1 * c.omega1 * eta1_dot - c.omega1 ** 2 * eta1 + N1 - p1 * M / Iyy
    F2 = -2.0 * c.zeta2 * c.omega2 * eta2_dot - c.omega2 ** 2 * eta2 + N2 - p2 * M / Iyy
    det = k1 * k2 - k12 * k12
    eta1_dd = (F1 * k2 - k12 * F2) / det
    eta2_dd = (k1 * F2 - k12 * F1) / det
    q_dot = (M + p1 * eta1_dd + p2 * eta2_dd) / Iyy                                    # eq. 1
    return q_dot, eta1_dd, eta2_dd


def derivatives(x: list[float] | tuple[float, ...], Phi_in: float, delta_e_in: float,
                c: Coefficients | VehicleParameters) -> list[float]:
    """Time derivative of the 12-element state (seed eqs. 1-5; docs/spec.md, section 2).

    Parameters
    ----------
    x : sequence of float
        State in the order of :data:`STATE_NAMES`.
    Phi_in : float
        Input of the engine model (seed eq. 5's ``Phi_c`` after saturation and effectiveness).
    delta_e_in : float
        Input of the first-order elevator actuator [rad].
    c : Coefficients or VehicleParameters
        Coefficients in force.

    Returns
    -------
    list of float
        ``dx/dt`` in the same order.
    """
    V, gamma, theta, q, h, eta1, eta1_dot, eta2, eta2_dot, Phi, Phi_dot, de = x
    alpha = theta - gamma
    T, L, D, M, N1, N2 = forces(V, alpha, h, Phi, de, c)
    m = c.m
    sin_g = math.sin(gamma)
    cos_g = math.cos(gamma)
    V_dot = (T * math.cos(alpha) - D) / m - c.g * sin_g                               # eq. 1
    gamma_dot = (L + T * math.sin(alpha)) / (m * V) - c.g * cos_g / V                 # eq. 1
    q_dot, eta1_dd, eta2_dd = pitch_and_modal_accelerations(
        M, eta1, eta1_dot, eta2, eta2_dot, N1, N2, c)                                 # eq. 1
    h_dot = V * sin_g                                                      # docs/spec.md, section 2
    we = c.omega_e
    Phi_dd = -2.0 * c.zeta_e * we * Phi_dot - we * we * Phi + we * we * Phi_in        # eq. 5
    de_dot = (delta_e_in - de) / c.tau_e                                   # docs/spec.md, section 2
    return [V_dot, gamma_dot, q, q_dot, h_dot, eta1_dot, eta1_dd, eta2_dot, eta2_dd,
            Phi_dot, Phi_dd, de_dot]


def _scaled_terms(c: Coefficients, p11: float, p22: float, p12: float) -> tuple[float, ...]:
    """Coefficients the scenario processes rescale, and the modal-coupling terms of eq. 1 that
    depend on ``Iyy`` (``k_i = 1 + psi_i^2/Iyy``, ``k12 = psi1 psi2/Iyy``, the 2x2 determinant)."""
    Iyy = c.Iyy
    k1 = 1.0 + p11 / Iyy                                                              # eq. 1
    k2 = 1.0 + p22 / Iyy                                                              # eq. 1
    k12 = p12 / Iyy
    return (c.CL_a, c.CL_de, c.CD_a, c.CM_a, c.ce, c.m, Iyy, c.S, c.cbar, c.zT,
            k1, k2, k12, k1 * k2 - k12 * k12)


def rk4_hold_python(x: list[float], Phi_in: float, delta_e_in: float, c: Coefficients,
                    t: float, h: float, substeps: int,
                    apply: Callable[[Coefficients, float], None] | None = None) -> list[float]:
    """Integrate :func:`derivatives` over ``[t, t + h]`` with the actuator inputs held.

    This is the pure-Python reference of the vehicle kernel; :func:`rk4_hold` runs its compiled
    twin (``hsvl1._rk4_kernel``, bit-identical) when that is built, and this function otherwise.

    This is ``substeps`` calls of :func:`hsvl1.integrator.rk4_step` on :func:`derivatives`, written
    out on scalar locals: the coefficients are read once per step (once per stage when ``apply``
    rescales them), constant sub-expressions are computed once, and no list is built per stage.
    Every floating-point operation is the one of the reference functions, in the same order, so
    the result is identical bit for bit (``tests/core/test_vehicle_model.py`` checks it).

    Parameters
    ----------
    x : list of float
        State at ``t`` (see :data:`STATE_NAMES`).
    Phi_in, delta_e_in : float
        Actuator inputs held over the step.
    c : Coefficients
        Coefficients in force (rescaled in place by ``apply`` if given).
    t, h : float
        Start and length of the step [s].
    substeps : int
        Equal RK4 substeps ``dt = h / substeps``.
    apply : callable, optional
        ``apply(c, tau)`` sets the coefficients in force at stage time ``tau`` (time-varying
        scenario processes); ``None`` when they are constant.

    Returns
    -------
    list of float
        State at ``t + h``.

    Raises
    ------
    ArithmeticError, ValueError
        As the reference functions (overflow, division by zero, ``sin(inf)``).
    """
    exp, sin, cos = math.exp, math.sin, math.cos
    # coefficients never rescaled by the scenario processes, and constants derived from them
    rho0, h0, hs, g = c.rho0, c.h0, c.hs, c.g
    CL_0, CD_a2, CD_de2, CD_de, CD_0 = c.CL_0, c.CD_a2, c.CD_de2, c.CD_de, c.CD_0
    CM_a2, CM_0 = c.CM_a2, c.CM_0
    b1, b2, b3, b4, b5, b6, b7, b8 = (c.beta1, c.beta2, c.beta3, c.beta4, c.beta5, c.beta6,
                                      c.beta7, c.beta8)
    p1, p2 = c.psi1, c.psi2
    p11, p22, p12 = p1 * p1, p2 * p2, p1 * p2
    zw1 = -2.0 * c.zeta1 * c.omega1
    zw2 = -2.0 * c.zeta2 * c.omega2
    w1sq = c.omega1 ** 2
    w2sq = c.omega2 ** 2
    N1_a2, N1_a, N1_0, N2_a2, N2_a, N2_0 = c.N1_a2, c.N1_a, c.N1_0, c.N2_a2, c.N2_a, c.N2_0
    we = c.omega_e
    zwe = -2.0 * c.zeta_e * we
    we2 = we * we
    we2_in = we * we * Phi_in
    tau_e = c.tau_e
    # rescaled coefficients (re-read per stage when apply is given)
    CL_a, CL_de, CD_a, CM_a, ce, m, Iyy, S, cbar, zT, k1, k2, k12, det = _scaled_terms(
        c, p11, p22, p12)

    def f(V: float, gamma: float, theta: float, q: float, hh: float, eta1: float,
          eta1_dot: float, eta2: float, eta2_dot: float, Phi: float, Phi_dot: float,
          de: float) -> tuple[float, ...]:
        alpha = theta - gamma
        qbar = 0.5 * (rho0 * exp(-(hh - h0) / hs)) * V * V
        a2 = alpha * alpha
        CL = CL_a * alpha + CL_de * de + CL_0
        CD = CD_a2 * a2 + CD_a * alpha + CD_de2 * de * de + CD_de * de + CD_0
        CM = CM_a2 * a2 + CM_a * alpha + CM_0 + ce * de
        T = ((b1 * Phi + b2) * alpha ** 3 + (b3 * Phi + b4) * alpha ** 2
             + (b5 * Phi + b6) * alpha + (b7 * Phi + b8))
        qS = qbar * S
        M = zT * T + qS * cbar * CM
        sin_g = sin(gamma)
        F1 = zw1 * eta1_dot - w1sq * eta1 + (N1_a2 * a2 + N1_a * alpha + N1_0) - p1 * M / Iyy
        F2 = zw2 * eta2_dot - w2sq * eta2 + (N2_a2 * a2 + N2_a * alpha + N2_0) - p2 * M / Iyy
        e1 = (F1 * k2 - k12 * F2) / det
        e2 = (k1 * F2 - k12 * F1) / det
        return ((T * cos(alpha) - qS * CD) / m - g * sin_g,
                (qS * CL + T * sin(alpha)) / (m * V) - g * cos(gamma) / V,
                q,
                (M + p1 * e1 + p2 * e2) / Iyy,
                V * sin_g,
                eta1_dot, e1, eta2_dot, e2,
                Phi_dot, zwe * Phi_dot - we2 * Phi + we2_in,
                (delta_e_in - de) / tau_e)

    def rescale(tau: float) -> None:
        nonlocal CL_a, CL_de, CD_a, CM_a, ce, m, Iyy, S, cbar, zT, k1, k2, k12, det
        apply(c, tau)  # type: ignore[misc]
        CL_a, CL_de, CD_a, CM_a, ce, m, Iyy, S, cbar, zT, k1, k2, k12, det = _scaled_terms(
            c, p11, p22, p12)

    x0, x1, x2, x3, x4, x5, x6, x7, x8, x9, x10, x11 = x
    dt = h / substeps
    half = 0.5 * dt
    sixth = dt / 6.0
    for i in range(substeps):
        ts = t + i * dt
        if apply is not None:
            rescale(ts)
        a = f(x0, x1, x2, x3, x4, x5, x6, x7, x8, x9, x10, x11)
        if apply is not None:
            rescale(ts + half)
        b = f(x0 + half * a[0], x1 + half * a[1], x2 + half * a[2], x3 + half * a[3],
              x4 + half * a[4], x5 + half * a[5], x6 + half * a[6], x7 + half * a[7],
              x8 + half * a[8], x9 + half * a[9], x10 + half * a[10], x11 + half * a[11])
        if apply is not None:
            rescale(ts + half)
        cc = f(x0 + half * b[0], x1 + half * b[1], x2 + half * b[2], x3 + half * b[3],
               x4 + half * b[4], x5 + half * b[5], x6 + half * b[6], x7 + half * b[7],
               x8 + half * b[8], x9 + half * b[9], x10 + half * b[10], x11 + half * b[11])
        if apply is not None:
            rescale(ts + dt)
        d = f(x0 + dt * cc[0], x1 + dt * cc[1], x2 + dt * cc[2], x3 + dt * cc[3],
              x4 + dt * cc[4], x5 + dt * cc[5], x6 + dt * cc[6], x7 + dt * cc[7],
              x8 + dt * cc[8], x9 + dt * cc[9], x10 + dt * cc[10], x11 + dt * cc[11])
        x0 = x0 + sixth * (a[0] + 2.0 * b[0] + 2.0 * cc[0] + d[0])
        x1 = x1 + sixth * (a[1] + 2.0 * b[1] + 2.0 * cc[1] + d[1])
        x2 = x2 + sixth * (a[2] + 2.0 * b[2] + 2.0 * cc[2] + d[2])
        x3 = x3 + sixth * (a[3] + 2.0 * b[3] + 2.0 * cc[3] + d[3])
        x4 = x4 + sixth * (a[4] + 2.0 * b[4] + 2.0 * cc[4] + d[4])
        x5 = x5 + sixth * (a[5] + 2.0 * b[5] + 2.0 * cc[5] + d[5])
        x6 = x6 + sixth * (a[6] + 2.0 * b[6] + 2.0 * cc[6] + d[6])
        x7 = x7 + sixth * (a[7] + 2.0 * b[7] + 2.0 * cc[7] + d[7])
        x8 = x8 + sixth * (a[8] + 2.0 * b[8] + 2.0 * cc[8] + d[8])
        x9 = x9 + sixth * (a[9] + 2.0 * b[9] + 2.0 * cc[9] + d[9])
        x10 = x10 + sixth * (a[10] + 2.0 * b[10] + 2.0 * cc[10] + d[10])
        x11 = x11 + sixth * (a[11] + 2.0 * b[11] + 2.0 * cc[11] + d[11])
    return [x0, x1, x2, x3, x4, x5, x6, x7, x8, x9, x10, x11]


try:  # the compiled twin of rk4_hold_python, built by the editable install (pyproject.toml)
    from . import _rk4_kernel as _kernel_module
    from ._rk4_kernel import rk4_hold as _compiled_rk4_hold
    from ._rk4_kernel import rk4_hold_processes as _compiled_rk4_hold_processes
except ImportError:  # not built, or built for another Python: the reference runs instead
    _compiled_rk4_hold = None
    _compiled_rk4_hold_processes = None
else:
    # Inside an FMU this package has a per-build name (hsvl1_<hash>, build_fmus.py), but Cython also
    # files the module under the name it was compiled with, ``hsvl1._rk4_kernel``, when that entry
    # is free; it would then shadow the host's own kernel (docs/architecture.md, "Isolated code per
    # FMU"). Take that alias back.
    if __package__ != "hsvl1" and sys.modules.get("hsvl1._rk4_kernel") is _kernel_module:
        del sys.modules["hsvl1._rk4_kernel"]

#: Set ``HSVL1_PURE_PYTHON=1`` to run the pure-Python reference even where the kernel is built.
_FORCE_PYTHON = os.environ.get("HSVL1_PURE_PYTHON", "") not in ("", "0")

#: Which vehicle kernel :func:`rk4_hold` runs in this process: ``"compiled"`` or ``"python"``.
KERNEL: str = "python" if _compiled_rk4_hold is None or _FORCE_PYTHON else "compiled"


def rk4_hold(x: list[float], Phi_in: float, delta_e_in: float, c: Coefficients, t: float,
             h: float, substeps: int,
             apply: Callable[[Coefficients, float], None] | None = None) -> list[float]:
    """:func:`rk4_hold_python`, compiled when :data:`KERNEL` is ``"compiled"``.

    Same arguments, result (bit for bit) and exceptions as :func:`rk4_hold_python`.
    """
    if _compiled_rk4_hold is not None and not _FORCE_PYTHON:
        return _compiled_rk4_hold(x, Phi_in, delta_e_in, c, t, h, substeps, apply,
                                  _scaled_terms)
    return rk4_hold_python(x, Phi_in, delta_e_in, c, t, h, substeps, apply)


def compiled_processes(processes: Any, nominal: VehicleParameters) -> Any:
    """The compiled twin of ``processes.apply`` (:class:`hsvl1._rk4_kernel.Processes`) for
    :func:`rk4_hold_processes`, or ``None`` when the reference runs (:data:`KERNEL` is
    ``"python"``) or the processes are constant (docs/benchmarks.md).

    Parameters
    ----------
    processes : hsvl1.scenario_processes.ScenarioProcesses
    nominal : VehicleParameters
        The nominal coefficients the processes scale (``Coefficients.nominal``).
    """
    if KERNEL != "compiled" or _compiled_rk4_hold_processes is None or \
            not processes.time_varying:
        return None
    return _kernel_module.Processes(processes, nominal)


def rk4_hold_processes(x: list[float], Phi_in: float, delta_e_in: float, c: Coefficients,
                       t: float, h: float, substeps: int, kernel_processes: Any) -> list[float]:
    """:func:`rk4_hold` with ``apply = processes.apply``, the stage coefficients computed in the
    compiled kernel by ``kernel_processes`` (from :func:`compiled_processes`): the same result bit
    for bit (``tests/core/test_rk4_kernel.py``), without eight Python calls per step. ``c`` is
    read (its constant coefficients), not rescaled.

    Raises
    ------
    ArithmeticError, ValueError
        As :func:`rk4_hold_python`.
    """
    return _compiled_rk4_hold_processes(x, Phi_in, delta_e_in, c, t, h, substeps,
                                        kernel_processes, _scaled_terms)
