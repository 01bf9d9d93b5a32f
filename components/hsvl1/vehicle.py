"""The ``HypersonicVehicle`` block: flexible curve-fitted vehicle with actuators and scenario
processes.

Signal path of each command (docs/spec.md, sections 2 and 4)::

    Phi_c     -> + d_Phi     -> clip [Phi_min, Phi_max] -> x Phi effectiveness     -> engine (eq. 5)
    delta_e_c -> + d_delta_e -> clip [-de_max, de_max]  -> x delta_e effectiveness -> elevator lag

The commands are held over the communication step ``[t_k, t_k + h]`` (so are the disturbance in
force at ``t_k`` and the effectiveness at ``t_k``); the aerodynamic factors, mass and inertia are
evaluated at every Runge-Kutta stage time. The input disturbance (scenario III) draws one sample
per :data:`DISTURBANCE_PERIOD` = ``T_s`` = 0.01 s on the grid ``j T_s``
(:func:`hsvl1.sampling.sample_index`), not per communication step, so a master stepping by
``T_s / n`` flies the same disturbance as one stepping by ``T_s``: the same seed gives the same
realization at any step that divides ``T_s``. At :meth:`Vehicle.initialize` the vehicle trims
itself (``V' = gamma' = q' = 0``, modes at rest) at ``V_init, h_init, gamma_init`` with the
coefficients in force at ``t = 0``.

Outputs after a step are valid at ``t_{k+1}``; the diagnostic outputs describe what the vehicle
experiences from that instant (factors, mass and inertia at ``t_{k+1}``, the disturbance in force
at ``t_{k+1}``).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import fields
from typing import Any, overload

from . import kernels, model
from .block import (
    BELOW_ONE,
    INT32_MAX,
    POSITIVE,
    Block,
    BlockDivergedError,
    BlockInputError,
    BlockParameterError,
    Variable,
)
from .design import T_S
from .model import (
    IDE,
    IETA1,
    IETA1D,
    IETA2,
    IETA2D,
    IGAMMA,
    IH,
    IPHI,
    IQ,
    ITHETA,
    IV,
    STATE_NAMES,
    Coefficients,
    compiled_processes,
    rk4_hold,
    rk4_hold_processes,
)
from .parameters import (
    PARAMETER_ENTRIES,
    VEHICLE_PARAMETER_NAMES,
    CruiseCondition,
    VehicleParameters,
)
from .sampling import STEP_TOL, sample_index
from .scenario_processes import ScenarioProcesses, ScenarioSettings
from .trim import TrimError, TrimPoint, solve_trim

#: The compiled twin of :meth:`Vehicle.do_step` around its RK4 (None: not built;
#: :mod:`hsvl1.kernels`), and the compiled RK4 it calls (loaded by :mod:`hsvl1.model`).
_KERNEL = kernels.load("_processes_kernel")
_RK4 = kernels.load("_rk4_kernel")

#: Sample period of the input disturbance [s] (docs/spec.md, section 4, III: one sample per
#: ``T_s``, held over it): the system's sample period, whatever the communication step.
DISTURBANCE_PERIOD = T_S

#: Default RK4 substeps per communication step (converged: see tests/core/test_integrator.py).
DEFAULT_SUBSTEPS = 2

#: Longest RK4 substep of a communication step longer than ``T_s`` [s]: the default's
#: ``T_s / DEFAULT_SUBSTEPS``. A host that steps the vehicle alone by more than ``T_s`` (``fmpy
#: simulate`` over 300 s without ``--output-interval`` steps by 0.32 s) gets ``ceil(h / 0.005)``
#: substeps instead of ``substeps`` (two RK4 substeps of 0.16 s are unstable at the flexible
#: modes); a step up to ``T_s`` keeps ``substeps`` exactly.
LONG_STEP_SUBSTEP = T_S / DEFAULT_SUBSTEPS


def substeps_for(h: float, substeps: int) -> int:
    """RK4 substeps of a communication step ``h``: ``substeps`` up to ``T_s`` (within
    :data:`hsvl1.sampling.STEP_TOL`), at least ``ceil(h / LONG_STEP_SUBSTEP)`` above it."""
    if h <= T_S * (1.0 + STEP_TOL):
        return substeps
    return max(substeps, math.ceil(h / LONG_STEP_SUBSTEP - STEP_TOL))


#: Parameters that must be > 0 (VehicleParameters.validate, Vehicle.__init__): declared min.
_POSITIVE_PARAMETERS = frozenset(("m", "Iyy", "S", "cbar", "g", "rho0", "hs", "zeta1", "zeta2",
                                  "omega1", "omega2", "zeta_e", "omega_e", "tau_e", "de_max",
                                  "V_init"))


def _entry_variable(name: str) -> Variable:
    e = PARAMETER_ENTRIES[name]
    note = f"; {e.note}" if e.note else ""
    lo = POSITIVE if name in _POSITIVE_PARAMETERS else None
    return Variable(name, e.unit, f"{e.group} parameter ({e.source}){note}", e.value, min=lo)


_SCENARIO_DEFAULTS = ScenarioSettings()

_SCENARIO_VARIABLES: tuple[Variable, ...] = (
    Variable("aero_uncertainty", "-", "scenario II: time-varying aerodynamic factors on", 0.0,
             "boolean"),
    Variable("aero_sigma", "-", "standard deviation of the aerodynamic factors",
             _SCENARIO_DEFAULTS.aero_sigma, min=0.0),
    Variable("aero_corr_time", "s", "interval between aerodynamic factor samples (linear "
             "interpolation between)", _SCENARIO_DEFAULTS.aero_corr_time, min=POSITIVE),
    Variable("input_disturbance", "-", "scenario III: noise added to both commands", 0.0,
             "boolean"),
    Variable("Phi_dist_3sigma", "-", "3-sigma of the fuel-to-air ratio disturbance",
             _SCENARIO_DEFAULTS.Phi_dist_3sigma, min=0.0),
    Variable("delta_e_dist_3sigma", "rad", "3-sigma of the elevator disturbance",
             _SCENARIO_DEFAULTS.delta_e_dist_3sigma, min=0.0),
    Variable("parametric_variation", "-",
             "scenario IV: mass/inertia decrease, geometry off-nominal", 0.0, "boolean"),
    Variable("mass_loss_fraction", "-", "fraction of m and Iyy lost linearly over T_sim",
             _SCENARIO_DEFAULTS.mass_loss_fraction, min=0.0, max=BELOW_ONE),
    Variable("T_sim", "s", "duration over which the mass loss accrues", _SCENARIO_DEFAULTS.T_sim,
             min=POSITIVE),
    Variable("geometry_3sigma", "-", "3-sigma of the S, cbar, zT factors",
             _SCENARIO_DEFAULTS.geometry_3sigma, min=0.0),
    Variable("reduced_control", "-", "scenario V: actuator effectiveness loss", 0.0, "boolean"),
    Variable("Phi_effectiveness", "-", "engine effectiveness after Phi_fault_time",
             _SCENARIO_DEFAULTS.Phi_effectiveness, min=POSITIVE, max=1.0),
    Variable("Phi_fault_time", "s", "time of the engine effectiveness loss",
             _SCENARIO_DEFAULTS.Phi_fault_time),
    Variable("delta_e_effectiveness", "-", "elevator effectiveness after delta_e_fault_time",
             _SCENARIO_DEFAULTS.delta_e_effectiveness, min=POSITIVE, max=1.0),
    Variable("delta_e_fault_time", "s", "time of the elevator effectiveness loss",
             _SCENARIO_DEFAULTS.delta_e_fault_time),
    Variable("seed", "-", "seed of every random scenario process", 0.0, "integer",
             min=0, max=INT32_MAX),
)

_isfinite = math.isfinite


def _nominal_trim() -> TrimPoint:
    """The trim at the default initial condition with the nominal parameters (docs/spec.md,
    section 2): the commands that are the inputs' start values, so that a unit run alone (``fmpy
    simulate HypersonicVehicle.fmu``) starts at its equilibrium (docs/hosts.md)."""
    cc = CruiseCondition()
    return solve_trim(cc.V_init, cc.h_init, cc.gamma_init, VehicleParameters.nominal())


#: :func:`_nominal_trim` (read from the solver cache, like the baseline's design trim).
NOMINAL_TRIM = _nominal_trim()


class VehicleStateError(BlockDivergedError):
    """A step would leave the vehicle's state non-finite (diverging vehicle); it is refused.

    Like every :class:`~hsvl1.block.BlockInputError`, the block's state is left as it was before
    the call, and the FMU adapter turns it into ``fmi2Discard`` with the message logged as error.
    """


class Vehicle(Block):
    """Curve-fitted flexible hypersonic vehicle (seed eqs. 1-5), actuators and scenario
    processes."""

    MODEL_NAME = "HypersonicVehicle"
    #: ``(period, relative tolerance)`` of the input disturbance's sample grid
    #: (:data:`DISTURBANCE_PERIOD`, :func:`hsvl1.sampling.sample_index`; read by the compiled step)
    disturbance_grid = (DISTURBANCE_PERIOD, STEP_TOL)
    #: The longest step the compiled kernel takes with :attr:`substeps` (:func:`substeps_for`)
    long_step = T_S * (1.0 + STEP_TOL)
    KERNELS = ("_rk4_kernel", "_processes_kernel")
    DESCRIPTION = ("Flexible curve-fitted air-breathing hypersonic vehicle (Parker et al.), "
                   "longitudinal, with engine and elevator actuators and scenario uncertainties")
    INPUTS = (
        Variable("Phi_c", "-", "commanded fuel-to-air ratio (start: the nominal trim)",
                 NOMINAL_TRIM.Phi),
        Variable("delta_e_c", "rad", "commanded elevator deflection (start: the nominal trim)",
                 NOMINAL_TRIM.delta_e),
    )
    OUTPUTS = tuple(Variable(n, u, d, s, depends_on=()) for n, u, d, s in (
        ("V", "ft/s", "airspeed", PARAMETER_ENTRIES["V_init"].value),
        ("gamma", "rad", "flight-path angle", 0.0),
        ("theta", "rad", "pitch angle", 0.0),
        ("q", "rad/s", "pitch rate", 0.0),
        ("h", "ft", "altitude", PARAMETER_ENTRIES["h_init"].value),
        ("alpha", "rad", "angle of attack theta - gamma", 0.0),
        ("eta1", "-", "first flexible mode", 0.0),
        ("eta1_dot", "1/s", "rate of the first flexible mode", 0.0),
        ("eta2", "-", "second flexible mode", 0.0),
        ("eta2_dot", "1/s", "rate of the second flexible mode", 0.0),
        ("Phi", "-", "actual fuel-to-air ratio (engine model output)", 0.0),
        ("delta_e", "rad", "actual elevator deflection", 0.0),
        ("eps_CL_a", "-", "factor on CL_a in force", 1.0),
        ("eps_CL_de", "-", "factor on CL_de in force", 1.0),
        ("eps_CD_a", "-", "factor on CD_a in force", 1.0),
        ("eps_CM_a", "-", "factor on CM_a in force", 1.0),
        ("eps_ce", "-", "factor on ce in force", 1.0),
        ("eps_S", "-", "factor on S in force", 1.0),
        ("eps_cbar", "-", "factor on cbar in force", 1.0),
        ("eps_zT", "-", "factor on zT in force", 1.0),
        ("m_t", "slug/ft", "current mass", PARAMETER_ENTRIES["m"].value),
        ("Iyy_t", "slug ft^2/ft", "current pitch inertia", PARAMETER_ENTRIES["Iyy"].value),
        ("d_Phi", "-", "disturbance added to Phi_c over the coming step", 0.0),
        ("d_delta_e", "rad", "disturbance added to delta_e_c over the coming step", 0.0),
    ))
    PARAMETERS = (
        tuple(_entry_variable(n) for n in VEHICLE_PARAMETER_NAMES)
        + tuple(_entry_variable(n) for n in ("V_init", "h_init", "gamma_init"))
        + (Variable("substeps", "-", "RK4 substeps per communication step", DEFAULT_SUBSTEPS,
                    "integer", min=1, max=INT32_MAX),)
        + _SCENARIO_VARIABLES
    )
    CALCULATED = (
        Variable("alpha_trim", "rad", "trim angle of attack (solved at initialization)", 0.0),
        Variable("Phi_trim", "-", "trim fuel-to-air ratio (solved at initialization)", 0.0),
        Variable("delta_e_trim", "rad", "trim elevator deflection (solved at initialization)", 0.0),
        Variable("eta1_trim", "-", "static first-mode deflection at trim", 0.0),
        Variable("eta2_trim", "-", "static second-mode deflection at trim", 0.0),
    )

    def __init__(self, parameters: Mapping[str, float] | None = None) -> None:
        super().__init__(parameters)
        p = self.parameters
        self.nominal = VehicleParameters(**{n: p[n] for n in VEHICLE_PARAMETER_NAMES})
        try:
            self.nominal.validate()
            self.settings = ScenarioSettings(**{f.name: p[f.name]
                                                for f in fields(ScenarioSettings)})
            self.settings.validate()
        except ValueError as exc:
            raise BlockParameterError(f"{self.MODEL_NAME}: {exc}") from None
        if p["substeps"] < 1:
            raise BlockParameterError(
                f"{self.MODEL_NAME}: parameter substeps must be >= 1, got {p['substeps']!r}")
        if not p["V_init"] > 0.0:
            raise BlockParameterError(
                f"{self.MODEL_NAME}: parameter V_init must be > 0, got {p['V_init']!r}")
        self.substeps: int = p["substeps"]
        self.processes = ScenarioProcesses(self.settings)
        #: compiled twin of processes.apply (None: constant processes or the Python kernel)
        self._kernel_processes = compiled_processes(self.processes, self.nominal)
        self.coefficients = Coefficients(self.nominal)
        self.state: list[float] = [math.nan] * 12
        self.trim: TrimPoint | None = None
        self.time = 0.0
        self._next_k = 0
        self._outputs: list[float] = [v.start for v in self.OUTPUTS]
        module = kernels.active(_KERNEL)
        #: The compiled twin of :meth:`do_step` (None: the reference; also when the RK4 runs its
        #: Python reference, :data:`hsvl1.model.KERNEL`).
        self._kernel = None
        if (module is not None and _RK4 is not None and model.KERNEL == "compiled"
                and (self._kernel_processes is not None or not self.processes.time_varying)):
            try:
                integrator = _RK4.Integrator(self.coefficients, model._scaled_terms,
                                             self._kernel_processes)
            except (ArithmeticError, ValueError):   # e.g. omega1 ** 2 overflows: the reference
                integrator = None                   # raises it at every step
            if integrator is not None:
                self._kernel = module.VehicleStep(self, integrator)

    # -- Block interface -------------------------------------------------------------------------
    def initialize(self, inputs: Sequence[float] = ()) -> None:
        """Trim at ``V_init, h_init, gamma_init`` with the coefficients in force at ``t = 0``.

        Raises
        ------
        BlockParameterError
            If no trim exists for the parameters (message names the initial condition).
        """
        p = self.parameters
        self.processes.apply(self.coefficients, 0.0)
        try:
            self.trim = solve_trim(p["V_init"], p["h_init"], p["gamma_init"], self.coefficients)
        except (TrimError, ArithmeticError, ValueError) as exc:
            raise BlockParameterError(
                f"{self.MODEL_NAME}: no trim exists for the parameters as set (initial "
                f"condition V_init={p['V_init']!r}, h_init={p['h_init']!r}, "
                f"gamma_init={p['gamma_init']!r} with the aerodynamic, propulsion and mass "
                f"parameters given): {exc}") from None
        self.state = list(self.trim.state)
        self.time = 0.0
        self._next_k = 0
        self._update_outputs(0.0, 0)

    def do_step(self, t: float, h: float, inputs: Sequence[float]) -> None:
        """Integrate ``[t, t + h]`` with the commands held (RK4, :attr:`substeps` substeps).

        Raises
        ------
        BlockInputError
            On a non-finite command or a step ``h <= 0``.
        VehicleStateError
            If the step would leave the floating-point range (a diverging vehicle: the RK4 of
            eqs. 1-5 fails on an overflow, or a state variable becomes NaN or infinite). The
            message names the step's time and the state variables that left (when the RK4 failed
            before a new state was formed: the arithmetic error and the state at ``t``). State,
            time and outputs stay at ``t``: the outputs are those of the last successful time,
            as FMI expects after ``fmi2Discard``.
        """
        kernel = self._kernel
        if kernel is not None and kernel.step(t, h, inputs):   # the compiled twin (hsvl1.kernels)
            return
        Phi_c, de_c = inputs[0], inputs[1]
        if not (_isfinite(Phi_c) and _isfinite(de_c)):
            self.check_inputs(inputs)  # raises, naming the input
        if not (h > 0.0 and _isfinite(h)):
            raise BlockInputError(f"{self.MODEL_NAME}: communication step {h!r} must be > 0")
        k = sample_index(t, DISTURBANCE_PERIOD)   # the disturbance sample in force at t
        c = self.coefficients
        n = self.nominal
        proc = self.processes
        d_Phi, d_de = proc.disturbances(k)
        eff_Phi, eff_de = proc.effectiveness(t)
        Phi_in = eff_Phi * min(max(Phi_c + d_Phi, n.Phi_min), n.Phi_max)  # docs/spec.md, 2 and 4
        de_in = eff_de * min(max(de_c + d_de, -n.de_max), n.de_max)        # docs/spec.md, 2 and 4
        # RK4 on model.derivatives, written out (bit-identical to integrator.rk4_step)
        try:
            m = substeps_for(h, self.substeps)
            if self._kernel_processes is not None:  # time-varying, evaluated in the kernel
                x = rk4_hold_processes(self.state, Phi_in, de_in, c, t, h, m,
                                       self._kernel_processes)
            else:
                x = rk4_hold(self.state, Phi_in, de_in, c, t, h, m,
                             proc.apply if proc.time_varying else None)
        except (ArithmeticError, ValueError) as exc:
            raise self._refused(t, h, None, exc) from None
        if not _isfinite(sum(x)):                  # a NaN or an infinity propagates to the sum
            err = self._refused(t, h, x, None)
            if err is not None:                    # (None: only the sum overflowed)
                raise err
        self.state = x
        self.time = t + h
        self._next_k = sample_index(self.time, DISTURBANCE_PERIOD)
        self._update_outputs(self.time, self._next_k)

    def outputs(self) -> list[float]:
        """Current outputs in :attr:`OUTPUTS` order."""
        return self._outputs

    def calculated(self) -> list[float]:
        """Trim values (valid after :meth:`initialize`)."""
        if self.trim is None:
            return [v.start for v in self.CALCULATED]
        tp = self.trim
        return [tp.alpha, tp.Phi, tp.delta_e, tp.eta1, tp.eta2]

    def get_state(self) -> dict[str, Any]:
        """Integrator state, time, step counter and random-process state (JSON-serializable)."""
        return {"state": list(self.state), "time": self.time, "next_k": self._next_k,
                "processes": self.processes.get_state(),
                "trim": None if self.trim is None else list(self.calculated()) + [
                    list(self.trim.state), self.trim.residual],
                "outputs": list(self._outputs)}

    def set_state(self, state: Mapping[str, Any]) -> None:
        """Restore :meth:`get_state`."""
        self.state = [float(v) for v in state["state"]]
        self.time = float(state["time"])
        self._next_k = int(state["next_k"])
        self.processes.set_state(state["processes"])
        tr = state["trim"]
        if tr is not None:
            self.trim = TrimPoint(alpha=tr[0], Phi=tr[1], delta_e=tr[2], eta1=tr[3], eta2=tr[4],
                                  state=tuple(tr[5]), residual=tr[6])
        self._outputs = [float(v) for v in state["outputs"]]
        self.processes.apply(self.coefficients, self.time)

    # -- internals -------------------------------------------------------------------------------
    @overload
    def _refused(self, t: float, h: float, x: None, exc: BaseException) -> VehicleStateError: ...

    @overload
    def _refused(self, t: float, h: float, x: list[float],
                 exc: None) -> VehicleStateError | None: ...

    def _refused(self, t: float, h: float, x: list[float] | None,
                 exc: BaseException | None) -> VehicleStateError | None:
        """The refusal of a step from ``t`` whose new state ``x`` (``None``: the RK4 raised
        ``exc``) is not finite; ``None`` if every component of ``x`` is finite after all.

        (The coefficients the RK4 rescaled at its stage times need no restoring: every step
        rescales them at its own start; the compiled processes do not touch them at all.)
        """
        span = f"in the step from t={t!r} s to t={t + h!r} s"
        if x is not None:
            bad = [f"{n}={v!r}" for n, v in zip(STATE_NAMES, x, strict=True)
                   if not math.isfinite(v)]
            if not bad:
                return None
            return VehicleStateError(
                f"{self.MODEL_NAME}: state left the floating-point range {span}: "
                f"{', '.join(bad)}; step refused, state kept at t={t!r} s")
        now = ", ".join(f"{n}={v:.6g}" for n, v in zip(STATE_NAMES, self.state, strict=True))
        return VehicleStateError(
            f"{self.MODEL_NAME}: state left the floating-point range {span} (the RK4 of eqs. 1-5 "
            f"failed: {type(exc).__name__}: {exc}); state at t={t!r} s: {now}; step "
            "refused, state kept")

    def _update_outputs(self, t: float, k: int) -> None:
        x = self.state
        proc = self.processes
        kp = self._kernel_processes
        a = kp.aero_factors(t) if kp is not None else proc.aero_factors(t)
        g = proc.geometry_factors
        mi = proc.mass_inertia_factor(t)
        d = proc.disturbances(k)
        n = self.nominal
        self._outputs = [
            x[IV], x[IGAMMA], x[ITHETA], x[IQ], x[IH], x[ITHETA] - x[IGAMMA],
            x[IETA1], x[IETA1D], x[IETA2], x[IETA2D], x[IPHI], x[IDE],
            a[0], a[1], a[2], a[3], a[4], g[0], g[1], g[2],
            mi * n.m, mi * n.Iyy, d[0], d[1],
        ]
