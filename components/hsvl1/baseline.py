"""Baseline pole-placement controller (seed section 3.1, eqs. 6-11; docs/spec.md, section 3).

Design: the 4-state model ``chi = [d theta, q, d gamma, d V]``, ``u = [d Phi, d delta_e]`` of eqs.
6-8 from :func:`hsvl1.linearization.appendix_matrices` (default, sign-consistent gamma row) at the
nominal trim (:func:`hsvl1.trim.solve_trim` at :class:`~hsvl1.parameters.CruiseCondition`), poles
from :mod:`hsvl1.design`, gains from :func:`scipy.signal.place_poles` (eq. 10; its result kept by
:mod:`hsvl1.solver_cache`, so a run need not import :mod:`scipy.signal`). The closed-loop
eigenvalues of the full 12-state vehicle (actuators, flexible modes and altitude included) under ``u
= -K chi`` are computed from :func:`hsvl1.linearization.full_jacobian` for the design report.

Block law (docs/spec.md, section 3; eq. 11)::

    chi       = [theta - (gamma_ref + alpha_trim), q, gamma - gamma_ref, V - V_ref]
    du_b      = -K chi                                 = [Phi_b, delta_e_b]
    Phi_c     = Phi_trim     + Phi_b     + Phi_a
    delta_e_c = delta_e_trim + delta_e_b + delta_e_a

No saturation here (the vehicle saturates its commands). The augmentation inputs ``Phi_a`` and
``delta_e_a`` come from :class:`~hsvl1.l1_blocks.L1Velocity` and :class:`~hsvl1.l1_blocks.L1Pitch`;
the flight-path augmenter's virtual command ``theta_c`` is *not* an input of the baseline: it
reaches the vehicle only through ``q_c`` tracked by the pitch augmenter (seed 3.2.3, Figure 3).
"""

from __future__ import annotations

import functools
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from . import design, kernels, solver_cache
from .block import Block, BlockInputError, Variable
from .linearization import appendix_matrices, finite_difference_matrices, full_jacobian
from .model import IGAMMA, IQ, ITHETA, IV
from .parameters import CruiseCondition, VehicleParameters
from .trim import TrimPoint, solve_trim

#: Columns of the 12-state vector that form ``chi = [theta, q, gamma, V]`` (see hsvl1.model).
CHI_INDEX = (ITHETA, IQ, IGAMMA, IV)


@dataclass(frozen=True)
class BaselineDesign:
    """Result of the baseline pole placement.

    Attributes
    ----------
    poles : tuple of complex
        Requested closed-loop poles of the 4-state model.
    K : ndarray, shape (2, 4)
        Gain of eq. 10; rows ``[Phi, delta_e]``, columns ``chi = [theta, q, gamma, V]``.
    trim : TrimPoint
        Nominal trim the design is made at.
    A, B : ndarray
        Appendix ``A_hv`` (4x4), ``B_hv`` (4x2) used for the placement (eqs. 7-8).
    A_fd, B_fd : ndarray
        Finite-difference counterparts (flexible modes frozen), for comparison.
    placed : ndarray
        ``eig(A - B K)`` (equals ``poles``).
    full_open : ndarray
        Eigenvalues of the 12-state open loop (actuators, modes, altitude).
    full_closed : ndarray
        Eigenvalues of the 12-state loop closed with ``u = -K chi``.
    """

    poles: tuple[complex, ...]
    K: np.ndarray
    trim: TrimPoint
    A: np.ndarray
    B: np.ndarray
    A_fd: np.ndarray
    B_fd: np.ndarray
    placed: np.ndarray
    full_open: np.ndarray
    full_closed: np.ndarray


def full_loop_matrix(K: np.ndarray, x_trim: tuple[float, ...], u_trim: tuple[float, float],
                     c: VehicleParameters) -> tuple[np.ndarray, np.ndarray]:
    """Open and closed 12-state system matrices with ``[Phi_in, delta_e_in] = -K chi``."""
    A12, B12 = full_jacobian(x_trim, u_trim, c)
    K12 = np.zeros((2, 12))
    K12[:, list(CHI_INDEX)] = K
    return A12, A12 - B12 @ K12


def _nominal_problem() -> tuple[VehicleParameters, TrimPoint, np.ndarray, np.ndarray]:
    """Parameters, trim and appendix ``A_hv``, ``B_hv`` (eqs. 7-8) of the nominal design point."""
    c = VehicleParameters.nominal()
    cc = CruiseCondition()
    tp = solve_trim(cc.V_init, cc.h_init, cc.gamma_init, c)
    x = tp.state
    A, B = appendix_matrices(x[IV], x[IGAMMA], tp.alpha, x[4], tp.Phi, tp.delta_e, c)
    return c, tp, A, B


def design_problem(poles: tuple[complex, ...] = design.BASELINE_POLES
                   ) -> tuple[np.ndarray, np.ndarray, tuple[complex, ...]]:
    """``(A_hv, B_hv, poles)``: the pole-placement problem of eq. 10 at the nominal trim (what
    :mod:`hsvl1.solver_cache` keeps the solution of)."""
    _, _, A, B = _nominal_problem()
    return A, B, tuple(poles)


@functools.lru_cache(maxsize=8)
def design_baseline(poles: tuple[complex, ...] = design.BASELINE_POLES) -> BaselineDesign:
    """Pole placement of eq. 10 at the nominal trim (cached).

    Parameters
    ----------
    poles : tuple of complex
        Desired poles of ``A_hv - B_hv K``.
    """
    c, tp, A, B = _nominal_problem()
    x = tp.state
    A_fd, B_fd = finite_difference_matrices(x, c)
    K = solver_cache.place(A, B, poles)                                       # eq. 10
    placed = np.linalg.eigvals(A - B @ K)
    A12, A12cl = full_loop_matrix(K, x, (tp.Phi, tp.delta_e), c)
    return BaselineDesign(poles=tuple(poles), K=K, trim=tp, A=A, B=B, A_fd=A_fd, B_fd=B_fd,
                          placed=placed, full_open=np.linalg.eigvals(A12),
                          full_closed=np.linalg.eigvals(A12cl))


_DESIGN = design_baseline()
#: The compiled twin of :meth:`BaselineController.do_step` (None: not built; :mod:`hsvl1.kernels`).
_KERNEL = kernels.load("_baseline_kernel")
_K = _DESIGN.K
_isfinite = math.isfinite


class BaselineController(Block):
    """Pole-placement state feedback plus trim plus augmentation (eqs. 6-11; docs/spec.md,
    section 3)."""

    MODEL_NAME = "BaselineController"
    KERNELS = ("_baseline_kernel",)
    #: The digital controller's sample period (docs/spec.md, section 3): the law itself is
    #: static and :meth:`do_step` takes any ``h``, but as an FMU it samples every ``T_s`` and holds
    #: in between (:mod:`hsvl1.sampling`), so that a finer communication step does not make it a
    #: faster controller.
    sample_period = design.T_S
    DESCRIPTION = ("Pole-placement state feedback on chi = [theta - (gamma_ref + alpha_trim), q, "
                   "gamma - gamma_ref, V - V_ref]; sums trim, baseline and L1 augmentation")
    INPUTS = (
        Variable("V", "ft/s", "measured airspeed", _DESIGN.trim.state[IV]),
        Variable("gamma", "rad", "measured flight-path angle", 0.0),
        Variable("theta", "rad", "measured pitch angle", _DESIGN.trim.state[ITHETA]),
        Variable("q", "rad/s", "measured pitch rate", 0.0),
        Variable("V_ref", "ft/s", "velocity reference", _DESIGN.trim.state[IV]),
        Variable("gamma_ref", "rad", "flight-path reference", 0.0),
        Variable("Phi_a", "-", "L1 velocity augmentation (0 for baseline-only runs)", 0.0),
        Variable("delta_e_a", "rad", "L1 pitch augmentation (0 for baseline-only runs)", 0.0),
    )
    _ALL = tuple(v.name for v in INPUTS)
    _CHI = ("V", "gamma", "theta", "q", "V_ref", "gamma_ref")
    OUTPUTS = (
        Variable("Phi_c", "-", "fuel-to-air ratio command Phi_trim + Phi_b + Phi_a",
                 _DESIGN.trim.Phi, depends_on=_CHI + ("Phi_a",)),
        Variable("delta_e_c", "rad", "elevator command delta_e_trim + delta_e_b + delta_e_a",
                 _DESIGN.trim.delta_e, depends_on=_CHI + ("delta_e_a",)),
        Variable("Phi_b", "-", "baseline increment -K[1,:] chi", 0.0, depends_on=_CHI),
        Variable("delta_e_b", "rad", "baseline increment -K[2,:] chi", 0.0, depends_on=_CHI),
    )
    PARAMETERS = tuple(
        Variable(f"K[{i + 1},{j + 1}]", unit, f"baseline gain from {state} to {out} (eq. 10)",
                 float(_K[i, j]))
        for i, out in enumerate(("Phi", "delta_e"))
        for j, (state, unit) in enumerate((
            ("theta", "1/rad" if i == 0 else "rad/rad"),
            ("q", "s/rad" if i == 0 else "s"),
            ("gamma", "1/rad" if i == 0 else "rad/rad"),
            ("V", "s/ft" if i == 0 else "rad s/ft")))
    ) + (
        Variable("Phi_trim", "-", "trim fuel-to-air ratio of the design point", _DESIGN.trim.Phi),
        Variable("delta_e_trim", "rad", "trim elevator deflection of the design point",
                 _DESIGN.trim.delta_e),
        Variable("alpha_trim", "rad", "trim angle of attack of the design point",
                 _DESIGN.trim.alpha),
    )

    def __init__(self, parameters: Mapping[str, float] | None = None) -> None:
        super().__init__(parameters)
        p = self.parameters
        self.K = tuple(tuple(p[f"K[{i},{j}]"] for j in range(1, 5)) for i in (1, 2))
        # Hot-path constants as one flat tuple of plain floats: K row by row, then the trim values.
        self._law = self.K[0] + self.K[1] + (p["alpha_trim"], p["Phi_trim"], p["delta_e_trim"])
        self._out = [p["Phi_trim"], p["delta_e_trim"], 0.0, 0.0]
        module = kernels.active(_KERNEL)
        self._kernel = None if module is None else module.BaselineKernel(self._law, self)

    def _compute(self, inputs: Sequence[float]) -> list[float]:
        V, gamma, theta, q, V_ref, gamma_ref, Phi_a, de_a = inputs
        k10, k11, k12, k13, k20, k21, k22, k23, alpha_trim, Phi_trim, de_trim = self._law
        chi0 = theta - (gamma_ref + alpha_trim)                            # docs/spec.md, section 3
        chi2 = gamma - gamma_ref
        chi3 = V - V_ref
        Phi_b = -(k10 * chi0 + k11 * q + k12 * chi2 + k13 * chi3)          # eq. 11
        de_b = -(k20 * chi0 + k21 * q + k22 * chi2 + k23 * chi3)           # eq. 11
        return [Phi_trim + Phi_b + Phi_a, de_trim + de_b + de_a, Phi_b, de_b]

    def _trim_outputs(self, inputs: Sequence[float]) -> list[float]:
        """Commands with zero baseline increment (``chi = 0``, eq. 11): trim plus augmentation."""
        _, _, _, _, _, _, Phi_a, de_a = inputs
        _, _, _, _, _, _, _, _, _, Phi_trim, de_trim = self._law
        return [Phi_trim + Phi_a, de_trim + de_a, 0.0, 0.0]

    @staticmethod
    def unphysical_start(inputs: Sequence[float]) -> bool:
        """Whether the measured airspeed is finite but not physical (``V <= 0``).

        That is what a master that has not propagated the vehicle's initial outputs delivers (its
        connectors still at 0.0). A non-finite ``V`` is not "not yet physical": it is refused.
        """
        V = inputs[0]
        return _isfinite(V) and V <= 0.0

    # -- Block interface -------------------------------------------------------------------------
    def initialize(self, inputs: Sequence[float]) -> None:
        """Outputs from the inputs at ``t_0`` (a static law).

        If the measurements are not physical yet (:meth:`unphysical_start`: a master that
        initializes the baseline before the vehicle and propagates nothing), the outputs are the
        trim commands with zero baseline increment instead of a law evaluated at ``V = 0``.
        """
        self.check_inputs(inputs)
        if self.unphysical_start(inputs):
            self._out = self._trim_outputs(inputs)
        else:
            self._out = self._compute(inputs)

    def do_step(self, t: float, h: float, inputs: Sequence[float]) -> None:
        """Sample the inputs at ``t_k`` and hold the commands over ``[t_k, t_k + h)``.

        Raises
        ------
        BlockInputError
            On a non-finite input, a step ``h <= 0``, or an airspeed ``V <= 0`` (outside the
            model's envelope); the held commands are then unchanged.
        """
        if self._kernel is not None:               # the compiled twin (hsvl1.kernels)
            out = self._kernel.step(h, inputs)
            if out is not None:
                self._out = out
                return
        self.check_inputs(inputs)                  # names the first non-finite input
        if not (_isfinite(h) and h > 0.0):
            raise BlockInputError(f"{self.MODEL_NAME}: communication step {h!r} must be > 0")
        if not inputs[0] > 0.0:                    # airspeed outside the model's envelope
            raise BlockInputError(
                f"{self.MODEL_NAME}: input V={inputs[0]!r} ft/s is outside the model envelope "
                "(V must be > 0); step refused")
        self._out = self._compute(inputs)

    def outputs(self) -> list[float]:
        """``[Phi_c, delta_e_c, Phi_b, delta_e_b]``."""
        return self._out

    def get_state(self) -> dict[str, Any]:
        """Held outputs (the law itself is static)."""
        return {"outputs": list(self._out)}

    def set_state(self, state: Mapping[str, Any]) -> None:
        """Restore :meth:`get_state`."""
        self._out = [float(v) for v in state["outputs"]]
