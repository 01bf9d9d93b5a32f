"""The HypersonicVehicle core block: parameters, refusals, scenario switches, state."""

from __future__ import annotations

import json
import math

import pytest

from hsvl1.block import BlockInputError, BlockParameterError
from hsvl1.vehicle import Vehicle

H = 0.01


def _run(block: Vehicle, n: int, u=None) -> list[list[float]]:
    u = u or [block.trim.Phi, block.trim.delta_e]
    out = []
    for k in range(n):
        block.do_step(k * H, H, u)
        out.append(list(block.outputs()))
    return out


def _fresh(**params) -> Vehicle:
    v = Vehicle(params)
    v.initialize([])
    return v


@pytest.mark.parametrize("name,value", [
    ("m", -1.0), ("Iyy", 0.0), ("S", -2.0), ("cbar", 0.0), ("tau_e", 0.0), ("omega_e", -1.0),
    ("substeps", 0), ("Phi_effectiveness", 0.0), ("delta_e_effectiveness", 1.01),
    ("CL_a", math.nan), ("V_init", 0.0), ("aero_corr_time", -1.0)])
def test_bad_parameters_refused_naming_them(name, value):
    with pytest.raises(BlockParameterError, match=name):
        Vehicle({name: value})


def test_unknown_parameter_refused():
    with pytest.raises(BlockParameterError, match="no_such"):
        Vehicle({"no_such": 1.0})


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
@pytest.mark.parametrize("index,name", [(0, "Phi_c"), (1, "delta_e_c")])
def test_nonfinite_input_refused_and_state_kept(bad, index, name):
    v = _fresh()
    _run(v, 3)
    before = json.dumps(v.get_state())
    u = [v.trim.Phi, v.trim.delta_e]
    u[index] = bad
    with pytest.raises(BlockInputError, match=name):
        v.do_step(0.03, H, u)
    assert json.dumps(v.get_state()) == before


def test_calculated_trim():
    v = _fresh()
    alpha, Phi, de, e1, e2 = v.calculated()
    assert math.degrees(alpha) == pytest.approx(1.644, abs=1e-3)
    assert Phi == pytest.approx(0.26807, abs=1e-5)


def _changed(a: list[float], b: list[float]) -> set[str]:
    names = Vehicle.output_names()
    return {n for n, x, y in zip(names, a, b, strict=True) if x != y}


DIAG_BY_SWITCH = {
    "aero_uncertainty": {"eps_CL_a", "eps_CL_de", "eps_CD_a", "eps_CM_a", "eps_ce"},
    "input_disturbance": {"d_Phi", "d_delta_e"},
    "parametric_variation": {"eps_S", "eps_cbar", "eps_zT", "m_t", "Iyy_t"},
    "reduced_control": set(),
}
DIAGNOSTICS = set().union(*DIAG_BY_SWITCH.values())


@pytest.mark.parametrize("switch", sorted(DIAG_BY_SWITCH))
def test_each_switch_changes_its_diagnostics_only(switch):
    nominal = _fresh(seed=7)
    switched = _fresh(seed=7, **{switch: True},
                      Phi_fault_time=0.5, delta_e_fault_time=0.5)
    u = [nominal.trim.Phi, nominal.trim.delta_e]
    a = _run(nominal, 100, u)
    b = _run(switched, 100, u)
    changed = set().union(*(_changed(x, y) for x, y in zip(a, b, strict=True)))
    assert changed & DIAGNOSTICS == DIAG_BY_SWITCH[switch]
    assert "V" in changed or "q" in changed            # and the motion responds


def test_reduced_control_cuts_actuator_input():
    v = _fresh(reduced_control=True, Phi_fault_time=0.0, delta_e_fault_time=0.0, substeps=4)
    u = [v.trim.Phi, v.trim.delta_e]
    _run(v, 300, u)                                     # 3 s >> tau_e and engine time constant
    Phi, de = v.outputs()[10], v.outputs()[11]
    # docs/spec.md, section 4, scenario V: from the fault times the engine gets Phi_effectiveness
    # (0.8) and the
    # elevator delta_e_effectiveness (0.5) times the commanded, saturated input
    assert Phi == pytest.approx(0.8 * u[0], rel=1e-3)
    assert de == pytest.approx(0.5 * u[1], rel=1e-3)


def test_reduced_control_acts_only_after_its_fault_times():
    v = _fresh(reduced_control=True, Phi_fault_time=2.0, delta_e_fault_time=4.0, substeps=4)
    u = [v.trim.Phi, v.trim.delta_e]
    seen = {}
    for k in range(600):
        v.do_step(k * H, H, u)
        seen[k + 1] = (v.outputs()[10], v.outputs()[11])   # state at t = (k+1) H
    assert seen[190] == pytest.approx((u[0], u[1]), rel=1e-6)       # 1.9 s: both healthy
    assert seen[390][0] == pytest.approx(0.8 * u[0], rel=1e-3)      # 3.9 s: engine degraded,
    assert seen[390][1] == pytest.approx(u[1], rel=1e-6)            # elevator still healthy
    assert seen[600] == pytest.approx((0.8 * u[0], 0.5 * u[1]), rel=1e-3)


def test_saturation_before_actuator():
    v = _fresh()
    _run(v, 200, [5.0, 1.0])
    assert v.outputs()[10] <= v.nominal.Phi_max * 1.25    # engine is 2nd order: small overshoot
    assert abs(v.outputs()[11]) <= v.nominal.de_max + 1e-12


def test_state_round_trip_bit_identical():
    v = _fresh(**{s: True for s in DIAG_BY_SWITCH}, seed=3)
    _run(v, 10)
    saved = json.loads(json.dumps(v.get_state()))
    first = _run(v, 50)
    v.set_state(saved)
    assert _run(v, 50) == first


def test_divergence_is_refused_naming_time_and_state_kept():
    """An RK4 that overflows (absurd altitude -> density overflow): refused, state kept at t."""
    from hsvl1.vehicle import VehicleStateError

    v = _fresh()
    v.state[4] = -1e7
    before = (list(v.state), v.time, list(v.outputs()))
    with pytest.raises(VehicleStateError, match=r"from t=0\.0 s to t=0\.01 s .*failed: "
                                                r"OverflowError.*h=-1e\+07") as info:
        v.do_step(0.0, H, [0.2, 0.2])
    assert isinstance(info.value, BlockInputError)      # the adapter's Discard path
    assert (list(v.state), v.time, list(v.outputs())) == before
