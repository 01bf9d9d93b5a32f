"""The three L1 augmenters ``L1Velocity``, ``L1FlightPath``, ``L1Pitch`` (seed section 3.2;
docs/spec.md, section 3).

Each wraps one :class:`hsvl1.l1_law.ScalarL1Loop` and differs only in its state, reference, control
and input gain ``b(t)`` (recomputed every sample with the *nominal* parameters at the measured
state, seed 3.2.2 and Appendix):

=================  ==========  ==============  =================  ===============================
block              state x     reference r     control u          b(t)
=================  ==========  ==============  =================  ===============================
``L1Velocity``     ``V``       ``V_ref``       ``Phi_a``          ``R_Phi`` (> 0)
``L1FlightPath``   ``gamma``   ``gamma_ref``   ``theta_c``        ``-N_alpha`` (> 0)
``L1Pitch``        ``q``       ``q_c``         ``delta_e_a``      ``M_delta_e`` (< 0)
=================  ==========  ==============  =================  ===============================

Filters ``D(s)`` of eq. 20: ``1/s`` for ``L1Velocity``; ``omega_f/(s (s + omega_f))`` for
``L1FlightPath`` (so that ``q_c`` is a filter state) and for ``L1Pitch`` (roll-off before the first
bending mode). Design numbers in :mod:`hsvl1.design`.

Deviation coordinates (design decision). At the first :meth:`do_step` each block latches the
measured state ``y0`` (and the flight-path block also ``theta0 = gamma0 + alpha0``); the loop then
works on ``x = y - y0`` and ``r = r_ref - y0``, with predictor, accumulator, estimate and filter
starting at zero, so that a trimmed vehicle with ``r_ref(t_0) = y0`` sees no start-up transient.
Outputs are reported in absolute terms where that is meaningful: ``V_hat = V0 + x^``, ``gamma_hat =
gamma0 + x^``, ``q_hat = q0 + x^``, ``theta_c = theta0 + u``; ``Phi_a``, ``delta_e_a`` are
increments (added by the baseline to trim and baseline commands), ``q_c = d theta_c/dt`` is taken
from the second filter state (``D_gamma`` is second order), not by differencing.

How ``theta_c`` is consumed: only through ``q_c``, which :class:`L1Pitch` tracks with ``delta_e_a``
(seed 3.2.3, Figure 3). The baseline does not read ``theta_c``; its pitch error stays
``theta - (gamma_ref + alpha_trim)`` (docs/spec.md, section 3). ``theta_c`` is an output for
plotting and diagnosis.

Sampled timing (see :mod:`hsvl1.block`): ``do_step(t_k, h, inputs(t_k))`` computes ``x~_k``,
``sigma^_k`` from the inputs at ``t_k`` and holds over ``[t_k, t_{k+1})`` the outputs
``u_k = C z_k`` (filter output at ``t_k``), ``x^_k`` (the prediction for ``t_k``) and ``sigma^_k``,
then advances predictor and filter to ``t_{k+1}``. The control output therefore depends on the
inputs of earlier samples only (the filter is strictly proper); ``sigma_hat`` depends on the current
inputs; the absolute ``*_hat``/``theta_c`` outputs depend on the current state input through the
latch at the first step; with ``saturation_aware`` the deficit inputs (``Phi_c``, ``delta_e_c``,
``q_h``) correct the predictor at ``t_k`` (design.md S2), so ``*_hat`` and ``sigma_hat`` also depend
on them. ``depends_on`` declares exactly that (the union over both laws: a model description cannot
depend on a parameter). ``initialize`` resets the loop and sets provisional outputs (zero controls,
hats equal to the inputs given); the latch happens at the first ``do_step``, so inputs not yet valid
during FMI initialization cannot corrupt it.

Refusals: a step ``h`` different from ``T_s`` (relative tolerance 1e-9; the FMU adapter steps the
block at ``T_s`` only and holds in between, so that a master may use any ``T_s / n``:
:mod:`hsvl1.sampling`), a non-finite input or an
input gain that is zero or non-finite raise :class:`~hsvl1.block.BlockInputError` with the state
unchanged; invalid parameters raise :class:`~hsvl1.block.BlockParameterError` in ``__init__``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any, ClassVar

from . import design, kernels
from .block import POSITIVE, Block, BlockInputError, BlockParameterError, Variable
from .l1_hedge import SaturationHedge, clip_deficit
from .l1_law import FilterRealization, ScalarL1Loop, integrator_filter, second_order_filter
from .model import density, dynamic_pressure
from .parameters import PARAMETER_ENTRIES, VehicleParameters

_NOM = VehicleParameters.nominal()
_STEP_TOL = 1e-9
#: The compiled twin of :meth:`_L1Block.do_step` (None: not built; :mod:`hsvl1.kernels`).
_KERNEL = kernels.load("_l1_kernel")


# -- input gains from the Appendix, nominal parameters, plain floats -------------------------------
def b_velocity(alpha: float, c: VehicleParameters = _NOM) -> float:
    """``b_V = R_Phi = (dT/dPhi) cos(alpha) / m`` (Appendix), ``dT/dPhi`` from eqs. 2-3."""
    a2 = alpha * alpha
    T_Phi = c.beta1 * a2 * alpha + c.beta3 * a2 + c.beta5 * alpha + c.beta7
    return T_Phi * math.cos(alpha) / c.m


def b_flight_path(V: float, alpha: float, h: float, Phi: float,
                  c: VehicleParameters = _NOM) -> float:
    """``b_gamma = -N_alpha = (T_alpha sin(alpha) + T cos(alpha) + qbar S CL_a) / (m V)``
    (Appendix)."""
    a2 = alpha * alpha
    C3 = c.beta1 * Phi + c.beta2
    C2 = c.beta3 * Phi + c.beta4
    C1 = c.beta5 * Phi + c.beta6
    C0 = c.beta7 * Phi + c.beta8
    T = C3 * a2 * alpha + C2 * a2 + C1 * alpha + C0                      # eq. 2
    T_a = 3.0 * C3 * a2 + 2.0 * C2 * alpha + C1
    qbar = dynamic_pressure(V, h, c)                                     # eq. 4
    return (T_a * math.sin(alpha) + T * math.cos(alpha) + qbar * c.S * c.CL_a) / (c.m * V)


def b_pitch(V: float, h: float, c: VehicleParameters = _NOM) -> float:
    """``b_q = M_delta_e = qbar S cbar c_e / Iyy`` (Appendix)."""
    return dynamic_pressure(V, h, c) * c.S * c.cbar * c.ce / c.Iyy       # eq. 4


_isfinite = math.isfinite


# -- shared machinery ------------------------------------------------------------------------------
def _common_parameters(loop: Mapping[str, float], unit_k: str, unit_b: str) -> tuple[Variable, ...]:
    return (
        Variable("A_m", "1/s", "desired pole of the state predictor (eq. 17), < 0", loop["A_m"],
                 max=-POSITIVE),
        Variable("k", unit_k, "feedback gain of the control law (eq. 20), > 0", loop["k"],
                 min=POSITIVE),
        Variable("omega_0", "-", f"nominal input gain (eq. 17), > 0; b(t) in {unit_b}",
                 loop["omega_0"], min=POSITIVE),
        Variable("T_s", "s", "adaptation sample period (seed 3.2.2); the communication step "
                 "must divide it",
                 design.T_S, min=POSITIVE),
        Variable("accumulator", "-", "modified piecewise-constant law with accumulator h "
                 "(eq. 18); false holds h at 0 (standard law)", 1.0, "boolean"),
        Variable("saturation_aware", "-", "beyond the paper: predictor driven by the applied "
                 "control u + Delta (design.md S1-S2); false: the paper's law (inputs of the "
                 "deficit unused)", 0.0, "boolean"),
        Variable("hedge_reference", "-", "with saturation_aware: pseudo-control hedge of the "
                 "reference r + x_h (design.md S3-S4)", 1.0, "boolean"),
    )


class _L1Block(Block):
    """Common logic of the three augmenters; subclasses define the signal mapping."""

    #: Index in INPUTS of the measured state and of the reference.
    _X: ClassVar[int] = 0
    _R: ClassVar[int] = 1
    #: Which augmenter, for the compiled kernel: 0 velocity, 1 flight path, 2 pitch.
    _CHANNEL: ClassVar[int] = -1
    KERNELS = ("_l1_kernel",)

    def __init__(self, parameters: Mapping[str, float] | None = None) -> None:
        super().__init__(parameters)
        p = self.parameters
        if not p["A_m"] < 0.0:
            raise BlockParameterError(
                f"{self.MODEL_NAME}: parameter A_m must be < 0 (Hurwitz), got {p['A_m']!r}")
        self.require_positive("k", "omega_0", "T_s", *self._filter_parameter_names())
        try:
            self.loop = ScalarL1Loop(p["A_m"], p["k"], p["omega_0"], p["T_s"], self._filter(),
                                     use_accumulator=p["accumulator"])
        except ValueError as exc:
            raise BlockParameterError(f"{self.MODEL_NAME}: {exc}") from None
        self.T_s = p["T_s"]
        self.sample_period = self.T_s
        self._iv = self.input_names().index("V")   # every augmenter measures the airspeed
        #: Beyond the paper (docs/design-log.md): deficit-driven predictor and hedge, None = the
        #: paper's law.
        self.hedge: SaturationHedge | None = (
            SaturationHedge(self.loop, p["hedge_reference"]) if p["saturation_aware"] else None)
        self._h_tol = _STEP_TOL * self.T_s
        self.y0: float | None = None
        self.k_next = 0
        self._out = [v.start for v in self.OUTPUTS]
        module = kernels.active(_KERNEL)
        #: The compiled twin of :meth:`do_step` (its state stays in the attributes here).
        self._kernel = (module.L1Kernel(self, self._CHANNEL, _NOM)
                        if module is not None and self.loop.n in (1, 2) else None)

    # hooks
    def _filter(self) -> FilterRealization:
        return integrator_filter()

    def _filter_parameter_names(self) -> tuple[str, ...]:
        return ()

    def _b(self, inputs: Sequence[float]) -> float:
        raise NotImplementedError

    def _latch(self, inputs: Sequence[float]) -> float:
        """Latch the measured state ``y0`` (and what else the block needs); returns ``y0``."""
        y0 = self.y0 = inputs[self._X]
        return y0

    def _provisional(self, inputs: Sequence[float]) -> list[float]:
        raise NotImplementedError

    def _make_outputs(self, y0: float, u: float, x_hat: float, sigma_hat: float) -> list[float]:
        raise NotImplementedError

    def _deficit(self, inputs: Sequence[float]) -> float:
        """Deficit ``Delta_{k-1}`` of the control over ``[t_{k-1}, t_k)`` (design.md S1), read from
        ``inputs`` at ``t_k``; used only with ``saturation_aware``."""
        raise NotImplementedError

    def unphysical_start(self, inputs: Sequence[float]) -> bool:
        """Whether the measured airspeed is finite but not physical (``V <= 0``).

        That is what a master that has not propagated the vehicle's initial outputs delivers (its
        connectors still at 0.0); :meth:`do_step` refuses it like any out-of-envelope airspeed. A
        non-finite ``V`` is not "not yet physical": it is refused as a non-finite input.
        """
        V = inputs[self._iv]
        return _isfinite(V) and V <= 0.0

    # -- Block interface -------------------------------------------------------------------------
    def initialize(self, inputs: Sequence[float]) -> None:
        """Reset the loop; provisional outputs (zero control, hats = inputs); latch at first
        step."""
        self.check_inputs(inputs)
        self.loop.reset()
        if self.hedge is not None:
            self.hedge.reset()
        self.y0 = None
        self.k_next = 0
        self._out = self._provisional(inputs)

    def do_step(self, t: float, h: float, inputs: Sequence[float]) -> None:
        """One adaptation sample at ``t_k`` (eqs. 17-20); see the module docstring for timing.

        Raises
        ------
        BlockInputError
            If ``h`` differs from ``T_s``, an input is not finite, or ``b(t)`` is zero/non-finite.
        """
        kernel = self._kernel
        if kernel is not None and kernel.step(h, inputs):  # the compiled twin (hsvl1.kernels)
            return
        if not (_isfinite(h) and abs(h - self.T_s) <= self._h_tol):
            raise BlockInputError(
                f"{self.MODEL_NAME}: communication step h={h!r} s differs from T_s={self.T_s!r} s; "
                "the L1 law is discretized for T_s only, step refused")
        self.check_inputs(inputs)                  # names the first non-finite input
        if not inputs[self._iv] > 0.0:             # airspeed outside the model's envelope
            raise BlockInputError(
                f"{self.MODEL_NAME}: input V={inputs[self._iv]!r} ft/s is outside the model "
                "envelope (V must be > 0); step refused")
        try:
            b = self._b(inputs)
        except ArithmeticError:                    # e.g. an overflowing density
            b = math.nan
        if not (_isfinite(b) and b != 0.0):
            # not strict: the row may lack the deficit inputs (see Block.check_inputs)
            values = ", ".join(f"{v.name}={x!r}" for v, x in zip(self.INPUTS, inputs, strict=False))
            raise BlockInputError(
                f"{self.MODEL_NAME}: input gain b(t)={b!r} (Appendix) is not usable for the "
                f"inputs {values}; step refused")
        y0 = self.y0
        if y0 is None:
            y0 = self._latch(inputs)
        loop = self.loop
        hedge = self.hedge
        if hedge is not None:                      # beyond the paper: design.md S1-S4
            hedge.before_step(self._deficit(inputs))
            x_hat_k = loop.x_hat
            u = loop.step(inputs[self._X] - y0, hedge.hedged_reference(inputs[self._R] - y0), b)
            hedge.after_step(b)
            self._out = self._make_outputs(y0, u, x_hat_k, loop.sigma_hat)
            self.k_next += 1
            return
        x_hat_k = loop.x_hat
        # deviation coordinates x = y - y0, r = y_ref - y0; eqs. 17-20
        u = loop.step(inputs[self._X] - y0, inputs[self._R] - y0, b)
        self._out = self._make_outputs(y0, u, x_hat_k, loop.sigma_hat)
        self.k_next += 1

    def outputs(self) -> list[float]:
        """Held outputs in :attr:`OUTPUTS` order."""
        return self._out

    def get_state(self) -> dict[str, Any]:
        """Loop state, latched offsets, step counter and held outputs (JSON-serializable)."""
        state = {"loop": self.loop.get_state(), "latch": self._latch_state(),
                 "k_next": self.k_next, "outputs": list(self._out)}
        if self.hedge is not None:
            state["hedge"] = self.hedge.get_state()
        return state

    def set_state(self, state: Mapping[str, Any]) -> None:
        """Restore :meth:`get_state`."""
        self.loop.set_state(state["loop"])
        if self.hedge is not None:
            self.hedge.set_state(state["hedge"])
        self._set_latch_state(state["latch"])
        self.k_next = int(state["k_next"])
        self._out = [float(v) for v in state["outputs"]]

    def _latch_state(self) -> list[float] | None:
        return None if self.y0 is None else [self.y0]

    def _set_latch_state(self, latch: list[float] | None) -> None:
        self.y0 = None if latch is None else float(latch[0])


class L1Velocity(_L1Block):
    """Outer-loop L1 augmenter, velocity channel: ``Phi_a`` so that ``V`` tracks ``V_ref``."""

    MODEL_NAME = "L1Velocity"
    _CHANNEL = 0
    DESCRIPTION = "L1 adaptive augmentation of the velocity channel (seed 3.2.2), output Phi_a"
    INPUTS = (
        Variable("V", "ft/s", "measured airspeed", PARAMETER_ENTRIES["V_init"].value),
        Variable("V_ref", "ft/s", "velocity reference", PARAMETER_ENTRIES["V_init"].value),
        Variable("alpha", "rad", "measured angle of attack (for b_V = R_Phi)", 0.0),
        Variable("h", "ft", "measured altitude (not used by R_Phi; kept for the interface)",
                 PARAMETER_ENTRIES["h_init"].value),
        Variable("Phi", "-", "actual fuel-to-air ratio (not used by R_Phi; interface)", 0.0),
        Variable("Phi_c", "-", "total fuel-to-air ratio command of the baseline, held over the "
                 "previous step (saturation_aware only: deficit S1)", 0.0),
        Variable("delta_e_c", "rad", "total elevator command of the baseline, held over the "
                 "previous step (saturation_aware only: pitch-moment allocation S6)", 0.0),
    )
    OUTPUTS = (
        Variable("Phi_a", "-", "fuel-to-air ratio augmentation (eq. 20; with saturation_aware "
                 "plus the allocation S6-S7)", 0.0, depends_on=("alpha", "V", "h", "delta_e_c")),
        Variable("V_hat", "ft/s", "state predictor V0 + V^ (eq. 17)",
                 PARAMETER_ENTRIES["V_init"].value, depends_on=("V", "Phi_c")),
        Variable("sigma_hat", "-", "adaptive estimate (eq. 18), in Phi units", 0.0,
                 depends_on=("V", "alpha", "Phi_c")),
    )
    PARAMETERS = _common_parameters(design.VELOCITY, "1/s", "ft/s^2") + (
        Variable("Phi_min", "-", "lower limit of the fuel-to-air ratio command (docs/spec.md, "
                 "section 2), for the deficit S1", PARAMETER_ENTRIES["Phi_min"].value),
        Variable("Phi_max", "-", "upper limit of the fuel-to-air ratio command (docs/spec.md, "
                 "section 2), for the deficit S1", PARAMETER_ENTRIES["Phi_max"].value),
        Variable("delta_e_max", "rad", "elevator command limit +-delta_e_max (docs/spec.md, "
                 "section 2), for the allocation S6-S7", PARAMETER_ENTRIES["de_max"].value,
                 min=POSITIVE),
        Variable("allocation_gain", "-", "with saturation_aware: fraction of the pitch moment "
                 "the elevator could not give that the thrust moment is asked for (S6); 0: off",
                 1.0, min=0.0),
        Variable("allocation_onset", "-", "with saturation_aware and preemptive_gain > 0: "
                 "fraction of delta_e_max above which the pre-emptive allocation S7 starts, "
                 "in (0, 1]", 1.0, min=POSITIVE, max=1.0),
        Variable("preemptive_gain", "-", "with saturation_aware: fraction of the pitch moment "
                 "of the elevator command between allocation_onset delta_e_max and delta_e_max "
                 "that the thrust moment is asked for before the limit (S7); 0: off", 0.0,
                 min=0.0),
    )

    def _b(self, inputs: Sequence[float]) -> float:
        return b_velocity(inputs[2])                                     # b_V = R_Phi, nominal

    def _provisional(self, inputs: Sequence[float]) -> list[float]:
        return [0.0, inputs[0], 0.0]

    def _make_outputs(self, y0: float, u: float, x_hat: float, sigma_hat: float) -> list[float]:
        if self.hedge is not None:
            return [u + self.allocation, y0 + x_hat, sigma_hat]                    # S6
        return [u, y0 + x_hat, sigma_hat]

    def __init__(self, parameters: Mapping[str, float] | None = None) -> None:
        super().__init__(parameters)
        p = self.parameters
        if not p["Phi_min"] < p["Phi_max"]:
            raise BlockParameterError(
                f"{self.MODEL_NAME}: parameter Phi_min={p['Phi_min']!r} must be < "
                f"Phi_max={p['Phi_max']!r}")
        for name in ("allocation_gain", "preemptive_gain"):
            if not p[name] >= 0.0:
                raise BlockParameterError(
                    f"{self.MODEL_NAME}: parameter {name} must be >= 0, got {p[name]!r}")
        if not 0.0 < p["allocation_onset"] <= 1.0:
            raise BlockParameterError(
                f"{self.MODEL_NAME}: parameter allocation_onset must be in (0, 1], got "
                f"{p['allocation_onset']!r}")
        names = self.input_names()
        self._i_cmd = names.index("Phi_c")
        self._i_de = names.index("delta_e_c")
        #: Thrust increment of S6 held over the current sample (part of ``Phi_a``).
        self.allocation = 0.0

    def initialize(self, inputs: Sequence[float]) -> None:
        super().initialize(inputs)
        self.allocation = 0.0

    def _deficit(self, inputs: Sequence[float]) -> float:
        p = self.parameters
        # applied - own control over [t_{k-1}, t_k): the allocation then held plus the clip (S1)
        deficit = self.allocation + clip_deficit(inputs[self._i_cmd], p["Phi_min"], p["Phi_max"])
        self.allocation = self._allocation(inputs)
        return deficit

    def _allocation(self, inputs: Sequence[float]) -> float:
        """Thrust increment for the pitch moment the elevator cannot give (S6) or is about to run
        out of (S7).

        S6: ``Phi_alloc = g (M_delta_e / M_Phi) (delta_e_c - sat(delta_e_c))``, nominal moment
        derivatives at the measured state (eq. 2: ``M_Phi = zT T_Phi / Iyy``, Appendix
        ``M_delta_e = qbar S cbar ce / Iyy``); 0 while the elevator command is within its limits.
        S7 (pre-emptive, ``preemptive_gain`` ``g_p > 0``): plus
        ``g_p (M_delta_e / M_Phi) (sat(delta_e_c) - sat_on(delta_e_c))`` (``sat_on`` clips to
        ``+-delta_e_on``, ``delta_e_on = allocation_onset delta_e_max``): the moment of the part
        of the command between the onset and the limit; 0 while ``|delta_e_c| <= delta_e_on``.
        S6 and S7 together are continuous in ``delta_e_c``.
        """
        p = self.parameters
        gain = p["allocation_gain"]
        de_max = p["delta_e_max"]
        de_c = inputs[self._i_de]
        excess = -clip_deficit(de_c, -de_max, de_max)                               # S6
        g_pre = p["preemptive_gain"]
        band = 0.0
        if g_pre != 0.0:                                                            # S7
            de_on = de_max * p["allocation_onset"]
            band = -clip_deficit(de_c, -de_on, de_on) - excess
        if (excess == 0.0 or gain == 0.0) and band == 0.0:
            return 0.0
        c = _NOM
        alpha = inputs[2]
        # Horner form and V ** 2 as in the committed results (b_velocity's order differs in the
        # last bit)
        T_Phi = ((c.beta1 * alpha + c.beta3) * alpha + c.beta5) * alpha + c.beta7     # eq. 2
        qbar = 0.5 * density(inputs[3], c) * inputs[0] ** 2                      # eq. 4
        M_de = qbar * c.S * c.cbar * c.ce                                            # Appendix
        M_Phi = c.zT * T_Phi
        if not (math.isfinite(M_Phi) and M_Phi != 0.0):
            return 0.0
        alloc = gain * (M_de / M_Phi) * excess                                       # S6
        if band != 0.0:
            alloc += g_pre * (M_de / M_Phi) * band                                   # S7
        return alloc

    def get_state(self) -> dict[str, Any]:
        state = super().get_state()
        if self.hedge is not None:
            state["allocation"] = self.allocation
        return state

    def set_state(self, state: Mapping[str, Any]) -> None:
        super().set_state(state)
        if self.hedge is not None:
            self.allocation = float(state["allocation"])


class L1FlightPath(_L1Block):
    """Outer-loop L1 augmenter, flight-path channel: virtual command ``theta_c`` and ``q_c``."""

    MODEL_NAME = "L1FlightPath"
    _CHANNEL = 1
    DESCRIPTION = ("L1 adaptive augmentation of the flight-path channel (seed 3.2.2), outputs the "
                   "virtual pitch command theta_c and its rate q_c")
    INPUTS = (
        Variable("gamma", "rad", "measured flight-path angle", 0.0),
        Variable("gamma_ref", "rad", "flight-path reference", 0.0),
        Variable("V", "ft/s", "measured airspeed", PARAMETER_ENTRIES["V_init"].value),
        Variable("alpha", "rad", "measured angle of attack", 0.0),
        Variable("h", "ft", "measured altitude", PARAMETER_ENTRIES["h_init"].value),
        Variable("Phi", "-", "actual fuel-to-air ratio", 0.0),
        Variable("q_h", "rad/s", "pitch-rate hedge x_h of L1Pitch (saturation_aware only: "
                 "integrated to the pitch shortfall theta_h, design.md S5)", 0.0),
    )
    OUTPUTS = (
        Variable("theta_c", "rad", "virtual pitch command theta0 + u (eq. 20), absolute", 0.0,
                 depends_on=("gamma", "alpha")),
        Variable("q_c", "rad/s", "d theta_c/dt from the filter state", 0.0, depends_on=()),
        Variable("gamma_hat", "rad", "state predictor gamma0 + gamma^ (eq. 17)", 0.0,
                 depends_on=("gamma", "q_h")),
        Variable("sigma_hat", "rad", "adaptive estimate (eq. 18), in theta units", 0.0,
                 depends_on=("gamma", "V", "alpha", "h", "Phi", "q_h")),
    )
    PARAMETERS = _common_parameters(design.FLIGHT_PATH, "1/s", "1/s") + (
        Variable("omega_f", "rad/s", "pole of D(s) = omega_f/(s (s + omega_f)) (eq. 20)",
                 design.FLIGHT_PATH["omega_f"], min=POSITIVE),
    )

    def __init__(self, parameters: Mapping[str, float] | None = None) -> None:
        self.theta0: float | None = None
        super().__init__(parameters)
        self._i_qh = self.input_names().index("q_h")
        self.theta_h = 0.0

    def _deficit(self, inputs: Sequence[float]) -> float:
        # S5: pitch shortfall theta_h' = A_m theta_h + q_h (exact with q_h held), the virtual
        # control's deficit; forgotten with the flight-path predictor pole A_m.
        loop = self.loop
        q_h = inputs[self._i_qh]
        if q_h != 0.0 or self.theta_h != 0.0:
            self.theta_h = loop.e_AT * self.theta_h + loop.gamma_T * q_h
        return self.theta_h

    def _filter(self) -> FilterRealization:
        return second_order_filter(self.parameters["omega_f"])

    def _filter_parameter_names(self) -> tuple[str, ...]:
        return ("omega_f",)

    def _b(self, inputs: Sequence[float]) -> float:
        return b_flight_path(inputs[2], inputs[3], inputs[4], inputs[5])  # -N_alpha, nominal

    def _latch(self, inputs: Sequence[float]) -> float:
        y0 = self.y0 = inputs[0]
        self.theta0 = inputs[0] + inputs[3]                                # theta = gamma + alpha
        return y0

    def initialize(self, inputs: Sequence[float]) -> None:
        super().initialize(inputs)
        self.theta0 = None
        self.theta_h = 0.0

    def _provisional(self, inputs: Sequence[float]) -> list[float]:
        return [inputs[0] + inputs[3], 0.0, inputs[0], 0.0]

    def _make_outputs(self, y0: float, u: float, x_hat: float, sigma_hat: float) -> list[float]:
        theta0 = self.theta0
        assert theta0 is not None                  # latched together with y0
        return [theta0 + u, self.loop.u_rate, y0 + x_hat, sigma_hat]

    def get_state(self) -> dict[str, Any]:
        state = super().get_state()
        if self.hedge is not None:
            state["theta_h"] = self.theta_h
        return state

    def set_state(self, state: Mapping[str, Any]) -> None:
        super().set_state(state)
        if self.hedge is not None:
            self.theta_h = float(state["theta_h"])

    def _latch_state(self) -> list[float] | None:
        if self.y0 is None or self.theta0 is None:             # latched together
            return None
        return [self.y0, self.theta0]

    def _set_latch_state(self, latch: list[float] | None) -> None:
        if latch is None:
            self.y0 = self.theta0 = None
        else:
            self.y0, self.theta0 = float(latch[0]), float(latch[1])


class L1Pitch(_L1Block):
    """Inner-loop L1 augmenter, pitch-rate channel: ``delta_e_a`` so that ``q`` tracks ``q_c``.

    ``D_q(s) = omega_f/(s (s + omega_f))`` (eq. 20, :func:`~hsvl1.l1_law.second_order_filter`): the
    roll-off above ``omega_f`` attenuates the proportional path at the first bending mode
    (about 21 rad/s), which allows a larger ``k`` than ``D_q = 1/s`` (see ``results/design.md``).
    """

    MODEL_NAME = "L1Pitch"
    _CHANNEL = 2
    DESCRIPTION = ("L1 adaptive augmentation of the pitch-rate channel (seed 3.2.3), "
                   "output delta_e_a")
    INPUTS = (
        Variable("q", "rad/s", "measured pitch rate", 0.0),
        Variable("q_c", "rad/s", "pitch-rate command from L1FlightPath", 0.0),
        Variable("V", "ft/s", "measured airspeed", PARAMETER_ENTRIES["V_init"].value),
        Variable("h", "ft", "measured altitude", PARAMETER_ENTRIES["h_init"].value),
        Variable("delta_e_c", "rad", "total elevator command of the baseline, held over the "
                 "previous step (saturation_aware only: deficit S1)", 0.0),
    )
    OUTPUTS = (
        Variable("delta_e_a", "rad", "elevator augmentation (eq. 20)", 0.0, depends_on=()),
        Variable("q_hat", "rad/s", "state predictor q0 + q^ (eq. 17)", 0.0,
                 depends_on=("q", "delta_e_c")),
        Variable("sigma_hat", "rad", "adaptive estimate (eq. 18), in elevator units", 0.0,
                 depends_on=("q", "V", "h", "delta_e_c")),
        Variable("q_h", "rad/s", "pitch-rate hedge x_h: predicted response to the elevator "
                 "deficit (design.md S3); 0 unless saturation_aware", 0.0,
                 depends_on=("delta_e_c",)),
    )
    PARAMETERS = _common_parameters(design.PITCH, "1/s", "1/s^2") + (
        Variable("omega_f", "rad/s", "roll-off pole of D(s) = omega_f/(s (s + omega_f)) (eq. 20); "
                 "attenuates the loop gain at the first bending mode", design.PITCH["omega_f"],
                 min=POSITIVE),
        Variable("delta_e_max", "rad", "elevator command limit +-delta_e_max (docs/spec.md, "
                 "section 2), for the deficit S1", PARAMETER_ENTRIES["de_max"].value, min=POSITIVE),
    )

    def __init__(self, parameters: Mapping[str, float] | None = None) -> None:
        super().__init__(parameters)
        self._i_cmd = self.input_names().index("delta_e_c")

    def _deficit(self, inputs: Sequence[float]) -> float:
        de_max = self.parameters["delta_e_max"]
        return clip_deficit(inputs[self._i_cmd], -de_max, de_max)                # S1

    def _filter(self) -> FilterRealization:
        return second_order_filter(self.parameters["omega_f"])

    def _filter_parameter_names(self) -> tuple[str, ...]:
        return ("omega_f",)

    def _b(self, inputs: Sequence[float]) -> float:
        return b_pitch(inputs[2], inputs[3])                             # b_q = M_delta_e, nominal

    def _provisional(self, inputs: Sequence[float]) -> list[float]:
        return [0.0, inputs[0], 0.0, 0.0]

    def _make_outputs(self, y0: float, u: float, x_hat: float, sigma_hat: float) -> list[float]:
        return [u, y0 + x_hat, sigma_hat, 0.0 if self.hedge is None else self.hedge.x_h]
