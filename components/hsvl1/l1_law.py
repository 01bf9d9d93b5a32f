"""One scalar L1 adaptive loop (seed section 3.2, eqs. 16-21), shared by the three augmenters.

The loop is written for a scalar state ``x`` (deviation coordinates, see :mod:`hsvl1.l1_blocks`)
whose dynamics are modelled as (eq. 16)::

    x' = A_m x + b(t) (omega u + sigma(t))

with a Hurwitz ``A_m < 0``, a measured input gain ``b(t)`` that is held constant over each sample
(seed 3.2.2, last paragraph) and an unknown input gain ``omega`` with nominal value ``omega_0``.
Every sample period ``T_s`` the loop

1. forms the prediction error ``x~_k = x^_k - x_k`` (eq. 18, ``x~ = x^ - x``);
2. updates the accumulator ``h_k = -x~_k + h_{k-1}`` and the estimate
   ``sigma^_k = -Phi_k^-1 e^{A_m T_s} x~_k + Phi_k^-1 h_k`` with
   ``Phi_k = A_m^-1 (e^{A_m T_s} - 1) b_k`` (eqs. 18-19, modified piecewise-constant law of Li et
   al.); holding the accumulator at zero gives the standard piecewise-constant law;
3. outputs ``u_k = C_f z_k``, the output of the low-pass filter of the control law at ``t_k``
   (eq. 20; the filter is strictly proper, so ``u_k`` depends on the filter state only);
4. propagates the state predictor exactly over ``[t_k, t_{k+1}]`` with the inputs held
   (eq. 17): ``x^_{k+1} = e^{A_m T_s} x^_k + Phi_k (omega_0 u_k + sigma^_k)``;
5. propagates the filter state exactly (zero-order hold on its input) over the same interval.

Control law (eq. 20) ``u = -k D(s) [omega_0 u + sigma^ - k_g r]``, ``k_g = -1/(c A_m^-1 b)``, ``c =
1``. With ``w = sigma^ - k_g r`` the loop closes inside the filter: for a strictly proper ``D(s) =
C_D (sI - A_D)^-1 B_D`` the map ``w -> u`` is ``u = -(C(s)/omega_0) w`` with ``C(s) = omega_0 k D(s)
/ (1 + omega_0 k D(s))`` (eq. 21), realized as::

    z' = (A_D - k omega_0 B_D C_D) z - k B_D w,     u = C_D z

which is discretized exactly once at construction. ``C(0) = 1`` requires ``D(s)`` to have a pole at
``s = 0``; this is checked. For a filter of relative degree >= 2 the output rate is
``u' = C_D A_f z`` (no feedthrough of ``w``), which the flight-path loop uses for ``q_c``.

Everything on the per-step path is plain-float arithmetic without allocation of arrays.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from .solver_cache import expm  # scipy.linalg.expm, its results stored (docs/benchmarks.md)


@dataclass(frozen=True)
class FilterRealization:
    """State-space realization ``D(s) = C (sI - A)^-1 B`` of the strictly proper filter of eq. 20.

    Attributes
    ----------
    A : tuple of tuple of float
        ``n x n`` system matrix.
    B : tuple of float
        Input vector (length ``n``).
    C : tuple of float
        Output vector (length ``n``).
    description : str
        Human-readable transfer function, for the design report.
    """

    A: tuple[tuple[float, ...], ...]
    B: tuple[float, ...]
    C: tuple[float, ...]
    description: str

    @property
    def order(self) -> int:
        """Number of filter states."""
        return len(self.B)


def integrator_filter() -> FilterRealization:
    """``D(s) = 1/s``: gives the first-order ``C(s) = omega_0 k / (s + omega_0 k)`` (eq. 21)."""
    return FilterRealization(A=((0.0,),), B=(1.0,), C=(1.0,), description="D(s) = 1/s")


def second_order_filter(omega_f: float) -> FilterRealization:
    """``D(s) = omega_f / (s (s + omega_f))`` realized with states ``[u, u']``.

    Gives ``C(s) = omega_0 k omega_f / (s^2 + omega_f s + omega_0 k omega_f)`` (eq. 21): natural
    frequency ``sqrt(omega_0 k omega_f)``, damping ``omega_f / (2 sqrt(omega_0 k omega_f))``, unit
    DC gain, relative degree 2, so that the output rate is the second filter state.

    Raises
    ------
    ValueError
        If ``omega_f`` is not a positive finite number.
    """
    if not (math.isfinite(omega_f) and omega_f > 0.0):
        raise ValueError(f"omega_f must be > 0, got {omega_f!r}")
    return FilterRealization(A=((0.0, 1.0), (0.0, -omega_f)), B=(0.0, omega_f), C=(1.0, 0.0),
                             description=f"D(s) = {omega_f:g} / (s (s + {omega_f:g}))")


def _zoh(A: np.ndarray, B: np.ndarray, T: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact zero-order-hold discretization via the matrix exponential of ``[[A, B], [0, 0]] T``."""
    n = A.shape[0]
    M = np.zeros((n + 1, n + 1))
    M[:n, :n] = A
    M[:n, n] = B
    E = expm(M * T)
    return E[:n, :n], E[:n, n]


class ScalarL1Loop:
    """Scalar L1 adaptive loop with the modified piecewise-constant adaptation law (eqs. 17-21).

    Parameters
    ----------
    A_m : float
        Desired closed-loop pole of the state predictor (eq. 17) [1/s], must be < 0.
    k : float
        Feedback gain of the control law (eq. 20), > 0 [unit of ``D`` input per unit of ``u``].
    omega_0 : float
        Nominal input gain (eq. 17), > 0.
    T_s : float
        Adaptation sample period [s], > 0.
    filt : FilterRealization
        Strictly proper ``D(s)`` with a pole at 0 (so that ``C(0) = 1``).
    use_accumulator : bool
        ``True``: modified law with accumulator ``h`` (eqs. 18-19); ``False``: ``h`` held at zero,
        which is the standard piecewise-constant law ``sigma^ = -Phi^-1 e^{A_m T_s} x~``.

    Raises
    ------
    ValueError
        Naming the offending argument (``A_m``, ``k``, ``omega_0``, ``T_s``, filter).
    """

    def __init__(self, A_m: float, k: float, omega_0: float, T_s: float,
                 filt: FilterRealization, use_accumulator: bool = True) -> None:
        for name, value in (("A_m", A_m), ("k", k), ("omega_0", omega_0), ("T_s", T_s)):
            if not math.isfinite(value):
                raise ValueError(f"{name} must be finite, got {value!r}")
        if not A_m < 0.0:
            raise ValueError(f"A_m must be < 0 (Hurwitz predictor), got {A_m!r}")
        if not k > 0.0:
            raise ValueError(f"k must be > 0, got {k!r}")
        if not omega_0 > 0.0:
            raise ValueError(f"omega_0 must be > 0, got {omega_0!r}")
        if not T_s > 0.0:
            raise ValueError(f"T_s must be > 0, got {T_s!r}")
        self.A_m = float(A_m)
        self.k = float(k)
        self.omega_0 = float(omega_0)
        self.T_s = float(T_s)
        self.filt = filt
        self.use_accumulator = bool(use_accumulator)

        # Predictor over one sample, exact for a scalar A_m (eqs. 17, 19).
        self.e_AT = float(expm(np.array([[A_m * T_s]]))[0, 0])              # e^{A_m T_s}
        self.gamma_T = (self.e_AT - 1.0) / A_m                    # A_m^-1 (e^{A_m T_s} - 1)

        # Closed filter of the control law (eqs. 20-21): z' = A_f z + B_f w, u = C z.
        A_D = np.asarray(filt.A, dtype=float)
        B_D = np.asarray(filt.B, dtype=float)
        C_D = np.asarray(filt.C, dtype=float)
        n = B_D.size
        if A_D.shape != (n, n) or C_D.size != n or n == 0:
            raise ValueError("filter realization has inconsistent dimensions")
        A_f = A_D - k * omega_0 * np.outer(B_D, C_D)
        B_f = -k * B_D
        eig = np.linalg.eigvals(A_f)
        if not np.all(eig.real < 0.0):
            raise ValueError(f"filter C(s) is not stable for k={k!r}, omega_0={omega_0!r}")
        # DC gain of w -> u is -C(0)/omega_0 (eq. 20 with eq. 21); check C(0) = 1.
        dc_u_per_w = float(C_D @ np.linalg.solve(-A_f, B_f))
        self.C0 = -omega_0 * dc_u_per_w
        if abs(self.C0 - 1.0) > 1e-9:
            raise ValueError(f"C(0) = {self.C0!r} != 1: D(s) must have a pole at s = 0 (eq. 21)")
        self.A_f = A_f
        self.B_f = B_f
        self.C_D = C_D
        Ad, Bd = _zoh(A_f, B_f, T_s)
        self.n = n
        self._Ad = tuple(tuple(float(v) for v in row) for row in Ad)
        self._Bd = tuple(float(v) for v in Bd)
        self._C = tuple(float(v) for v in C_D)
        CA = C_D @ A_f
        self._CA = tuple(float(v) for v in CA)
        self.output_rate_exact = abs(float(C_D @ B_f)) == 0.0   # relative degree >= 2
        # Per-step constants as one flat tuple of plain floats, unpacked at once by :meth:`step`
        # (same values, same operations): e^{A_m T_s}, A_m^-1 (e^{A_m T_s} - 1), -e^{A_m T_s},
        # -A_m (k_g = -A_m / b, eq. 20), omega_0, then C, C A_f, Ad row by row and Bd for n <= 2.
        self._neg_e = -self.e_AT
        self._neg_A_m = -self.A_m
        self._fast: tuple[float, ...] = (self.e_AT, self.gamma_T, self._neg_e, self._neg_A_m,
                                         self.omega_0)
        if n <= 2:
            self._fast += self._C + self._CA + tuple(v for row in self._Ad for v in row) + self._Bd
        self.reset()

    # -- state -----------------------------------------------------------------------------------
    def reset(self) -> None:
        """Predictor, accumulator, estimate and filter at zero (deviation coordinates)."""
        self.x_hat = 0.0          # x^(kT_s), eq. 17
        self.h_acc = 0.0          # h(kT_s), eq. 18
        self.sigma_hat = 0.0      # sigma^(kT_s), eq. 18
        self.x_tilde = 0.0        # x~(kT_s), eq. 18
        self.z = [0.0] * self.n   # filter state of eq. 20
        self.u = 0.0              # u(kT_s) held over the sample
        self.u_rate = 0.0         # du/dt at kT_s from the filter state

    def get_state(self) -> dict[str, Any]:
        """All internal state as JSON-serializable plain values."""
        return {"x_hat": self.x_hat, "h_acc": self.h_acc, "sigma_hat": self.sigma_hat,
                "x_tilde": self.x_tilde, "z": list(self.z), "u": self.u, "u_rate": self.u_rate}

    def set_state(self, state: Mapping[str, Any]) -> None:
        """Restore what :meth:`get_state` returned."""
        self.x_hat = float(state["x_hat"])
        self.h_acc = float(state["h_acc"])
        self.sigma_hat = float(state["sigma_hat"])
        self.x_tilde = float(state["x_tilde"])
        z = [float(v) for v in state["z"]]
        if len(z) != self.n:
            raise ValueError(f"filter state has {len(z)} entries, expected {self.n}")
        self.z = z
        self.u = float(state["u"])
        self.u_rate = float(state["u_rate"])

    # -- one sample ------------------------------------------------------------------------------
    def k_g(self, b: float) -> float:
        """Feedforward gain ``k_g = -1/(c A_m^-1 b)`` with ``c = 1`` (eq. 20)."""
        return -self.A_m / b

    def step(self, x: float, r: float, b: float) -> float:
        """Process the sample at ``t_k`` and advance to ``t_{k+1}``.

        Parameters
        ----------
        x : float
            Measured state (deviation) at ``t_k``.
        r : float
            Reference (deviation) at ``t_k``.
        b : float
            Input gain at ``t_k`` (held over the sample), non-zero.

        Returns
        -------
        float
            Control ``u_k`` to hold over ``[t_k, t_{k+1})``. After the call :attr:`x_hat` is the
            prediction for ``t_{k+1}``; :attr:`sigma_hat`, :attr:`x_tilde`, :attr:`u` and
            :attr:`u_rate` are the values of ``t_k``.
        """
        n = self.n
        if n == 2:
            e, gamma_T, neg_e, neg_A_m, omega_0, C0, C1, CA0, CA1, A00, A01, A10, A11, B0, B1 = \
                self._fast
        else:
            e, gamma_T, neg_e, neg_A_m, omega_0 = self._fast[:5]
        Phi = gamma_T * b                                                   # eq. 19
        x_hat = self.x_hat
        x_tilde = x_hat - x                                                 # eq. 18, x~ = x^ - x
        if self.use_accumulator:
            h_acc = -x_tilde + self.h_acc                                   # eq. 18
        else:
            h_acc = 0.0
        sigma_hat = (neg_e * x_tilde + h_acc) / Phi                         # eq. 18, -e x~ + h
        z = self.z
        w_r = (neg_A_m / b) * r                                             # k_g(b) r, eq. 20
        if n == 2:
            z0, z1 = z
            # The sums start from 0.0 like the general loop below (bit-identical, incl. -0.0).
            u = 0.0 + C0 * z0 + C1 * z1                                     # eq. 20, u = C z
            u_rate = 0.0 + CA0 * z0 + CA1 * z1                              # du/dt (rel. degree 2)
            x_hat_next = e * x_hat + Phi * (omega_0 * u + sigma_hat)        # eq. 17, exact
            w = sigma_hat - w_r                                             # eq. 20 filter input
            z[0] = 0.0 + A00 * z0 + A01 * z1 + B0 * w
            z[1] = 0.0 + A10 * z0 + A11 * z1 + B1 * w
        elif n == 1:
            C0, CA0, A00, B0 = self._fast[5:]
            z0 = z[0]
            u = 0.0 + C0 * z0                                               # eq. 20, u = C z
            u_rate = 0.0 + CA0 * z0                                         # du/dt
            x_hat_next = e * x_hat + Phi * (omega_0 * u + sigma_hat)        # eq. 17, exact
            w = sigma_hat - w_r                                             # eq. 20 filter input
            z[0] = A00 * z0 + B0 * w
        else:
            C = self._C
            CA = self._CA
            u = 0.0
            u_rate = 0.0
            for i in range(n):
                u += C[i] * z[i]                                            # eq. 20, u = C z
                u_rate += CA[i] * z[i]                                      # du/dt (rel. degree 2)
            x_hat_next = e * x_hat + Phi * (omega_0 * u + sigma_hat)        # eq. 17, exact
            w = sigma_hat - w_r                                             # eq. 20 filter input
            Ad = self._Ad
            Bd = self._Bd
            new = [sum(Ad[i][j] * z[j] for j in range(n)) + Bd[i] * w for i in range(n)]
            z[:] = new
        self.x_tilde = x_tilde
        self.h_acc = h_acc
        self.sigma_hat = sigma_hat
        self.x_hat = x_hat_next
        self.u = u
        self.u_rate = u_rate
        return u

    # -- analysis helpers ------------------------------------------------------------------------
    def C_of_s(self, s: complex | Sequence[complex], omega: float | None = None) -> np.ndarray:
        """Frequency response of ``C(s) = omega k D(s) / (1 + omega k D(s))`` (eq. 21).

        ``omega`` defaults to ``omega_0``.
        """
        om = self.omega_0 if omega is None else omega
        A_D = np.asarray(self.filt.A, dtype=float)
        B_D = np.asarray(self.filt.B, dtype=float)
        C_D = np.asarray(self.filt.C, dtype=float)
        s_arr = np.atleast_1d(np.asarray(s, dtype=complex))
        out = np.empty(s_arr.shape, dtype=complex)
        eye = np.eye(self.n)
        for i, si in enumerate(s_arr):
            D = C_D @ np.linalg.solve(si * eye - A_D, B_D)
            out[i] = om * self.k * D / (1.0 + om * self.k * D)
        return out

    def C_state_space(self, omega: float | None = None) -> tuple[np.ndarray, np.ndarray,
                                                                  np.ndarray]:
        """``(A, B, C)`` of ``C(s)`` for an input gain ``omega`` (default ``omega_0``)."""
        om = self.omega_0 if omega is None else omega
        A_D = np.asarray(self.filt.A, dtype=float)
        B_D = np.asarray(self.filt.B, dtype=float)
        C_D = np.asarray(self.filt.C, dtype=float)
        A = A_D - self.k * om * np.outer(B_D, C_D)
        B = om * self.k * B_D
        return A, B, C_D.copy()
