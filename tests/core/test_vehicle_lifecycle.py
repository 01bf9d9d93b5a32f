"""The vehicle block before, at and after initialization, and the timing of its diagnostic outputs.

Module docstring of :mod:`hsvl1.vehicle`: at :meth:`~hsvl1.vehicle.Vehicle.initialize` the vehicle
trims itself with the coefficients in force at ``t = 0``; outputs after a step are valid at
``t_{k+1}``, and the diagnostic outputs describe what the vehicle experiences from that instant
(factors, mass and inertia at ``t_{k+1}``, the disturbance of step ``k + 1``).
"""

from __future__ import annotations

import math

import pytest

from hsvl1 import model
from hsvl1.block import BlockInputError, BlockParameterError
from hsvl1.model import Coefficients
from hsvl1.parameters import VehicleParameters
from hsvl1.trim import solve_trim
from hsvl1.vehicle import Vehicle

H = 0.01
NAMES = Vehicle.output_names()
ALL_ON = dict(aero_uncertainty=True, parametric_variation=True, input_disturbance=True,
              reduced_control=True, seed=6)


def _out(v: Vehicle) -> dict[str, float]:
    return dict(zip(NAMES, v.outputs(), strict=True))


def test_a_vehicle_not_yet_initialized():
    """Before initialize: the declared start values as outputs and trim values, no state."""
    v = Vehicle()
    assert v.outputs() == [o.start for o in Vehicle.OUTPUTS]
    assert v.calculated() == [c.start for c in Vehicle.CALCULATED]
    state = v.get_state()
    assert len(state["state"]) == 12 and all(math.isnan(x) for x in state["state"])
    assert (state["time"], state["next_k"], state["trim"]) == (0.0, 0, None)


def test_the_trim_uses_the_coefficients_in_force_at_t0():
    """With time-varying aerodynamic factors and mass, the trim is the one of the coefficients
    at t = 0 (not those of a later instant)."""
    v = Vehicle(ALL_ON)
    v.initialize([])
    c = Coefficients(VehicleParameters.nominal())
    v.processes.apply(c, 0.0)
    p = v.parameters
    expected = solve_trim(p["V_init"], p["h_init"], p["gamma_init"], c)
    assert v.trim.state == expected.state
    later = Coefficients(VehicleParameters.nominal())
    v.processes.apply(later, 1.0)
    assert v.processes.aero_factors(1.0) != v.processes.aero_factors(0.0)
    assert solve_trim(p["V_init"], p["h_init"], p["gamma_init"], later).state != v.trim.state


def test_diagnostic_outputs_at_initialization_are_those_of_t0():
    v = Vehicle(ALL_ON)
    v.initialize([])
    y = _out(v)
    proc = v.processes
    assert [y[n] for n in ("eps_CL_a", "eps_CL_de", "eps_CD_a", "eps_CM_a", "eps_ce")] == \
        list(proc.aero_factors(0.0))
    assert [y[n] for n in ("eps_S", "eps_cbar", "eps_zT")] == list(proc.geometry_factors)
    assert (y["m_t"], y["Iyy_t"]) == (v.nominal.m, v.nominal.Iyy)
    assert (y["d_Phi"], y["d_delta_e"]) == proc.disturbances(0)
    assert v.get_state()["next_k"] == 0 and v.time == 0.0


@pytest.mark.parametrize("k", [0, 1, 7, 250])
def test_diagnostic_outputs_after_a_step_are_those_of_the_next_instant(k):
    """After the step from t_k: factors, mass and inertia at t_{k+1}, disturbance of step k+1,
    the state's outputs at t_{k+1} (alpha = theta - gamma)."""
    v = Vehicle(ALL_ON)
    v.initialize([])
    u = [v.trim.Phi, v.trim.delta_e]
    for j in range(k + 1):
        v.do_step(j * H, H, u)
    t1 = k * H + H                  # the vehicle's time after the step (t_k + h)
    y = _out(v)
    proc = v.processes
    kp = v._kernel_processes
    factors = kp.aero_factors(t1) if kp is not None else proc.aero_factors(t1)
    assert [y[n] for n in ("eps_CL_a", "eps_CL_de", "eps_CD_a", "eps_CM_a", "eps_ce")] == \
        list(factors)
    mi = proc.mass_inertia_factor(t1)
    assert mi < 1.0
    assert (y["m_t"], y["Iyy_t"]) == (mi * v.nominal.m, mi * v.nominal.Iyy)
    assert (y["d_Phi"], y["d_delta_e"]) == proc.disturbances(k + 1)
    assert (v.time, v.get_state()["next_k"]) == (k * H + H, k + 1)
    x = v.state
    assert [y[n] for n in ("V", "gamma", "theta", "q", "h")] == [x[0], x[1], x[2], x[3], x[4]]
    assert y["alpha"] == x[2] - x[1]
    assert [y[n] for n in ("eta1", "eta1_dot", "eta2", "eta2_dot", "Phi", "delta_e")] == \
        [x[5], x[6], x[7], x[8], x[9], x[11]]


def test_time_varying_processes_run_in_the_compiled_kernel():
    """Scenarios II and IV evaluate their factors in the compiled kernel where it is built (the
    Python callback path is the reference, ~3x slower), unless HSVL1_PURE_PYTHON=1."""
    compiled = model.KERNEL == "compiled"
    assert (Vehicle({"aero_uncertainty": True})._kernel_processes is not None) == compiled
    assert (Vehicle({"parametric_variation": True})._kernel_processes is not None) == compiled
    assert Vehicle({"reduced_control": True, "input_disturbance": True})._kernel_processes is None


@pytest.mark.parametrize("h", [0.0, -0.01, math.inf, -math.inf, math.nan])
def test_a_step_that_is_not_positive_and_finite_is_refused_and_the_state_kept(h):
    v = Vehicle()
    v.initialize([])
    before = (list(v.state), v.time, list(v.outputs()))
    with pytest.raises(BlockInputError, match="communication step"):
        v.do_step(0.0, h, [v.trim.Phi, v.trim.delta_e])
    assert (list(v.state), v.time, list(v.outputs())) == before


def test_smallest_valid_parameters_are_accepted():
    """One RK4 substep and a small positive initial speed pass the parameter checks."""
    v = Vehicle({"substeps": 1})
    assert v.substeps == 1
    v.initialize([])
    v.do_step(0.0, H, [v.trim.Phi, v.trim.delta_e])
    Vehicle({"V_init": 0.5})                                  # > 0: no parameter error
    for name, value in (("substeps", 0), ("V_init", 0.0), ("V_init", -1.0)):
        with pytest.raises(BlockParameterError, match=name):
            Vehicle({name: value})


@pytest.mark.parametrize("substeps", [1, 3])
def test_substeps_are_the_rk4_substeps(substeps):
    """The step is ``substeps`` RK4 steps of h/substeps (hsvl1.model.rk4_hold)."""
    v = Vehicle({"substeps": substeps, "aero_uncertainty": False})
    v.initialize([])
    u = [v.trim.Phi + 0.05, v.trim.delta_e - 0.01]
    x0 = list(v.state)
    v.do_step(0.0, H, u)
    expected = model.rk4_hold(x0, u[0], u[1], Coefficients(v.nominal), 0.0, H, substeps)
    assert v.state == expected


def test_state_restored_into_a_fresh_vehicle():
    """get_state of a stepped vehicle into a new instance (an FMU restored in another process):
    trim, outputs, time and counter come back, and the runs continue identically."""
    import json

    a = Vehicle(ALL_ON)
    a.initialize([])
    u = [a.trim.Phi, a.trim.delta_e]
    for k in range(30):
        a.do_step(k * H, H, u)
    b = Vehicle(ALL_ON)
    b.set_state(json.loads(json.dumps(a.get_state())))
    assert b.trim == a.trim and b.calculated() == a.calculated()
    assert b.outputs() == a.outputs() and b.time == a.time
    assert b.get_state() == a.get_state()
    for k in range(30, 60):
        a.do_step(k * H, H, u)
        b.do_step(k * H, H, u)
    assert b.outputs() == a.outputs()
    fresh = Vehicle()
    untrimmed = Vehicle()
    untrimmed.set_state(json.loads(json.dumps(fresh.get_state())))
    assert untrimmed.trim is None and untrimmed.calculated() == fresh.calculated()
