"""The ``ReferenceGenerator`` block: step schedule and command filters (seed eqs. 22-25;
docs/spec.md, section 5).

``V_ref = V0 + F_V(s) u_V``, ``gamma_ref = gamma0 + F_gamma(s) u_gamma`` where ``u_V, u_gamma`` are
the step schedules (deviations from the trimmed cruise) and::

    F_V(s)     = w_c1/(s + w_c1) * w_c2^2/(s^2 + 2 eps_c1 w_c2 s + w_c2^2)      (eq. 22)
    F_gamma(s) = w_c3/(s + w_c3) * w_c4^2/(s^2 + 2 eps_c2 w_c4 s + w_c4^2)      (eq. 23)

both with unit DC gain. Each filter is realized in cascade form (first-order lag feeding the
second-order section) and discretized exactly with a zero-order hold on the schedule, which is exact
because the schedule is piecewise constant and its steps fall on the communication grid.

Sampled timing (see :mod:`hsvl1.block`): after :meth:`ReferenceGenerator.initialize` the outputs are
``r(t_0)``; ``do_step(t_k, h)`` outputs ``r(t_k)`` (the filter output, which, the filters being
strictly proper, depends on the state only) and then advances the filter state to ``t_{k+1}`` with
the schedule value at ``t_k`` held.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from . import kernels
from .block import POSITIVE, Block, BlockInputError, BlockParameterError, Variable
from .design import T_S
from .parameters import PARAMETER_ENTRIES
from .solver_cache import expm  # scipy.linalg.expm, its results stored (docs/benchmarks.md)

_DEG = math.pi / 180.0
#: Relative tolerance on step times: a step at ``t_s`` is active from the grid point ``t_k >= t_s``.
_TIME_TOL = 1e-9
#: Relative tolerance on the communication step against :data:`~hsvl1.design.T_S`.
_STEP_TOL = 1e-9
#: The compiled twin of :meth:`ReferenceGenerator.do_step` (None: not built; :mod:`hsvl1.kernels`).
_KERNEL = kernels.load("_reference_kernel")


def filter_state_space(w1: float, w2: float, eps: float) -> tuple[np.ndarray, np.ndarray,
                                                                    np.ndarray]:
    """Continuous ``(A, B, C)`` of ``w1/(s+w1) * w2^2/(s^2 + 2 eps w2 s + w2^2)`` (eqs. 22-23).

    States: ``[lag output, y, y']``; output ``y``.
    """
    A = np.array([[-w1, 0.0, 0.0],
                  [0.0, 0.0, 1.0],
                  [w2 * w2, -w2 * w2, -2.0 * eps * w2]])
    B = np.array([w1, 0.0, 0.0])
    C = np.array([0.0, 1.0, 0.0])
    return A, B, C


def filter_transfer_function(w1: float, w2: float, eps: float) -> tuple[list[float], list[float]]:
    """Numerator and denominator of eq. 22/23 (descending powers of ``s``), for tests."""
    num = [w1 * w2 * w2]
    den = list(np.polymul([1.0, w1], [1.0, 2.0 * eps * w2, w2 * w2]))
    return num, den


def zoh_discretize(A: np.ndarray, B: np.ndarray, h: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact zero-order-hold discretization ``(Ad, Bd)`` of ``x' = A x + B u`` over ``h``.

    The block-matrix exponential ``expm(h [[A, B], [0, 0]]) = [[Ad, Bd], [0, I]]`` (Van Loan
    1978), the construction ``scipy.signal.cont2discrete(..., method="zoh")`` uses, computed
    with :func:`scipy.linalg.expm` directly (through :mod:`hsvl1.solver_cache`) so that a run
    need not import :mod:`scipy.signal` (about 0.4 s of start-up, docs/benchmarks.md);
    ``tests/core/test_reference.py`` checks that the two agree bit for bit.

    Parameters
    ----------
    A : ndarray, shape (n, n)
    B : ndarray, shape (n, m)
    h : float
        Sample period [s].
    """
    n, m = A.shape[0], B.shape[1]
    M = np.zeros((n + m, n + m))
    M[:n, :n] = A
    M[:n, n:] = B
    E = expm(h * M)
    return E[:n, :n], E[:n, n:]


class _DiscreteFilter:
    """Exact ZOH discretization of one 3-state command filter, plain floats on the hot path."""

    def __init__(self, w1: float, w2: float, eps: float, h: float) -> None:
        A, B, _ = filter_state_space(w1, w2, eps)
        Ad, Bd = zoh_discretize(A, B.reshape(3, 1), h)
        self.Ad = tuple(tuple(float(v) for v in row) for row in Ad)
        self.Bd = tuple(float(v) for v in Bd[:, 0])



class ReferenceGenerator(Block):
    """Filtered step references ``V_ref``, ``gamma_ref`` (seed eqs. 22-25; docs/spec.md, section 5).

    A sampled unit at the system's sample period ``T_s`` = :data:`T_S` (docs/spec.md, section 4):
    after the
    step from ``t_k`` it holds ``r(t_k)`` over ``[t_k, t_k + T_s)``. With a longer step ``H`` it
    would hold ``r(t_k)`` over ``[t_k, t_k + H)``, a different signal at the common times (the
    filter states agree, the held outputs lag by ``H`` instead of ``T_s``), so every step other
    than ``T_s`` is refused like the L1 augmenters do.
    """

    MODEL_NAME = "ReferenceGenerator"
    sample_period = T_S
    KERNELS = ("_reference_kernel",)
    DESCRIPTION = "Step schedule and command filters F_V, F_gamma (seed eqs. 22-25)"
    INPUTS = ()
    OUTPUTS = (
        Variable("V_ref", "ft/s", "filtered velocity reference", PARAMETER_ENTRIES["V_init"].value,
                 depends_on=()),
        Variable("gamma_ref", "rad", "filtered flight-path angle reference", 0.0, depends_on=()),
    )
    PARAMETERS = (
        Variable("V0", "ft/s", "velocity reference before the first step (trimmed cruise)",
                 PARAMETER_ENTRIES["V_init"].value),
        Variable("gamma0", "rad", "flight-path reference before the first step",
                 PARAMETER_ENTRIES["gamma_init"].value),
        Variable("V_step_time", "s", "time of the velocity step", 70.0, min=0.0),
        Variable("V_step", "ft/s", "size of the velocity step", 800.0),
        Variable("gamma_step1_time", "s", "time of the first flight-path step", 70.0, min=0.0),
        Variable("gamma_step1", "rad", "size of the first flight-path step (+0.35 deg)",
                 0.35 * _DEG),
        Variable("gamma_step2_time", "s", "time of the second flight-path step (seed: '70 s', "
                 "read as 110 s, docs/spec.md, section 5)", 110.0, min=0.0),
        Variable("gamma_step2", "rad", "size of the second flight-path step (-0.65 deg)",
                 -0.65 * _DEG),
        Variable("gamma_step3_time", "s", "time of the third flight-path step", 160.0, min=0.0),
        Variable("gamma_step3", "rad", "size of the third flight-path step (+0.3 deg)",
                 0.3 * _DEG),
        Variable("omega_c1", "rad/s", "F_V first-order corner (eq. 24)", 1.0, min=POSITIVE),
        Variable("omega_c2", "rad/s", "F_V second-order natural frequency (eq. 24)", 0.04,
                 min=POSITIVE),
        Variable("eps_c1", "-", "F_V damping ratio (eq. 24)", 0.8, min=POSITIVE),
        Variable("omega_c3", "rad/s", "F_gamma first-order corner (eq. 25)", 2.0, min=POSITIVE),
        Variable("omega_c4", "rad/s", "F_gamma second-order natural frequency (eq. 25)", 0.12,
                 min=POSITIVE),
        Variable("eps_c2", "-", "F_gamma damping ratio (eq. 25)", 0.9, min=POSITIVE),
    )

    def __init__(self, parameters: Mapping[str, float] | None = None) -> None:
        super().__init__(parameters)
        self.require_positive("omega_c1", "omega_c2", "eps_c1", "omega_c3", "omega_c4", "eps_c2")
        for name in ("V_step_time", "gamma_step1_time", "gamma_step2_time", "gamma_step3_time"):
            if self.parameters[name] < 0.0:
                raise BlockParameterError(
                    f"{self.MODEL_NAME}: parameter {name} must be >= 0, got "
                    f"{self.parameters[name]!r}")
        p = self.parameters
        self._V_steps = ((p["V_step_time"], p["V_step"]),)
        self._g_steps = ((p["gamma_step1_time"], p["gamma_step1"]),
                         (p["gamma_step2_time"], p["gamma_step2"]),
                         (p["gamma_step3_time"], p["gamma_step3"]))
        self._filters: dict[float, tuple[_DiscreteFilter, _DiscreteFilter]] = {}
        # Hot-path constants (plain floats): (activation threshold, size) of every step, the
        # threshold being exactly the expression of :meth:`_schedule`; the flattened filter
        # coefficients of the last step size (:meth:`_coefficients`).
        self._thresholds = tuple(v for t_s, size in self._V_steps + self._g_steps
                                 for v in (t_s - _TIME_TOL * max(1.0, abs(t_s)), size))
        self._V0 = p["V0"]
        self._gamma0 = p["gamma0"]
        self._h_coef: float | None = None
        self._coef: tuple[float, ...] = ()
        self.xV = [0.0, 0.0, 0.0]
        self.xg = [0.0, 0.0, 0.0]
        self._out = [p["V0"], p["gamma0"]]
        module = kernels.active(_KERNEL)
        #: The compiled twin of :meth:`do_step` (the filter states stay in ``xV``, ``xg``).
        self._kernel = None if module is None else module.ReferenceKernel(self, T_S, _STEP_TOL)

    # -- schedule ----------------------------------------------------------------------------------
    @staticmethod
    def _schedule(steps: tuple[tuple[float, float], ...], t: float) -> float:
        value = 0.0
        for t_step, size in steps:
            if t >= t_step - _TIME_TOL * max(1.0, abs(t_step)):
                value += size
        return value

    def schedule(self, t: float) -> tuple[float, float]:
        """Unfiltered step schedules ``(u_V, u_gamma)`` (deviations) at time ``t``
        (docs/spec.md, section 5)."""
        return self._schedule(self._V_steps, t), self._schedule(self._g_steps, t)

    def _discrete(self, h: float) -> tuple[_DiscreteFilter, _DiscreteFilter]:
        # a step accepted as T_s (a host's round-off, e.g. fmpy's 0.03 - 0.02) is sampled at T_s,
        # whose discretization the solver cache holds: no scipy at run time (docs/hosts.md)
        h = T_S if abs(h - T_S) <= _STEP_TOL * T_S else h
        f = self._filters.get(h)
        if f is None:
            p = self.parameters
            f = (_DiscreteFilter(p["omega_c1"], p["omega_c2"], p["eps_c1"], h),
                 _DiscreteFilter(p["omega_c3"], p["omega_c4"], p["eps_c2"], h))
            self._filters[h] = f
        return f

    def _coefficients(self, h: float) -> tuple[float, ...]:
        """``Ad``, ``Bd`` of both filters for step ``h``, flattened row by row (last ``h``
        cached)."""
        fV, fg = self._discrete(h)
        coef = tuple(v for f in (fV, fg)
                     for row, b in zip(f.Ad, f.Bd, strict=True) for v in row + (b,))
        self._h_coef = h
        self._coef = coef
        return coef

    # -- Block interface -------------------------------------------------------------------------
    def initialize(self, inputs: Sequence[float] = ()) -> None:
        """Filters at rest: outputs ``r(t_0) = (V0, gamma0)``."""
        self.xV = [0.0, 0.0, 0.0]
        self.xg = [0.0, 0.0, 0.0]
        self._out = [self._V0, self._gamma0]

    def do_step(self, t: float, h: float, inputs: Sequence[float] = ()) -> None:
        """Output ``r(t_k)``, then advance the filters over ``[t_k, t_k + h]`` (eqs. 22-23).

        Raises
        ------
        BlockInputError
            If ``h`` is not the sample period :data:`T_S` (see the class docstring) or ``t`` is
            not finite; the state is then unchanged.
        """
        kernel = self._kernel
        if kernel is not None and kernel.step(t, h):   # the compiled twin (hsvl1.kernels)
            return
        if not (math.isfinite(h) and abs(h - T_S) <= _STEP_TOL * T_S):
            raise BlockInputError(
                f"{self.MODEL_NAME}: communication step h={h!r} s differs from the sample period "
                f"T_s={T_S!r} s (SPEC 4); the output is r(t_k) held over each step, so another "
                "step would change the signal, step refused")
        if not math.isfinite(t):
            raise BlockInputError(f"{self.MODEL_NAME}: time {t!r} is not finite")
        # x <- Ad x + Bd u per filter and schedule(t), unrolled on plain floats.
        coef = self._coef if h == self._h_coef else self._coefficients(h)
        (a00, a01, a02, b0, a10, a11, a12, b1, a20, a21, a22, b2,
         c00, c01, c02, d0, c10, c11, c12, d1, c20, c21, c22, d2) = coef
        xV = self.xV
        xg = self.xg
        x0, x1, x2 = xV
        g0, g1, g2 = xg
        self._out = [self._V0 + x1, self._gamma0 + g1]                   # y = C x (eqs. 22-23)
        thV, sV, th1, s1, th2, s2, th3, s3 = self._thresholds              # docs/spec.md, section 5
        uV = 0.0
        if t >= thV:
            uV += sV
        ug = 0.0
        if t >= th1:
            ug += s1
        if t >= th2:
            ug += s2
        if t >= th3:
            ug += s3
        xV[0] = a00 * x0 + a01 * x1 + a02 * x2 + b0 * uV                  # eq. 22, exact ZOH
        xV[1] = a10 * x0 + a11 * x1 + a12 * x2 + b1 * uV
        xV[2] = a20 * x0 + a21 * x1 + a22 * x2 + b2 * uV
        xg[0] = c00 * g0 + c01 * g1 + c02 * g2 + d0 * ug                  # eq. 23, exact ZOH
        xg[1] = c10 * g0 + c11 * g1 + c12 * g2 + d1 * ug
        xg[2] = c20 * g0 + c21 * g1 + c22 * g2 + d2 * ug

    def outputs(self) -> list[float]:
        """``[V_ref, gamma_ref]``."""
        return self._out

    def get_state(self) -> dict[str, Any]:
        """Filter states and held outputs."""
        return {"xV": list(self.xV), "xg": list(self.xg), "outputs": list(self._out)}

    def set_state(self, state: Mapping[str, Any]) -> None:
        """Restore :meth:`get_state`."""
        self.xV = [float(v) for v in state["xV"]]
        self.xg = [float(v) for v in state["xg"]]
        self._out = [float(v) for v in state["outputs"]]
