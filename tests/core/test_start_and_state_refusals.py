"""Start-up of the controllers in hosts that propagate nothing, the vehicle's refusal of a
non-finite state, and the reference generator's sample period (points 2, 4 and 6).

The FMU-level counterparts are in ``tests/fmu/test_fmu_host_start.py``; the hosts themselves in
``tests/interop/test_hosts_pypi.py``.
"""

from __future__ import annotations

import math

import pytest

from hsvl1.baseline import BaselineController
from hsvl1.block import BlockInputError
from hsvl1.l1_blocks import L1FlightPath, L1Pitch, L1Velocity
from hsvl1.reference import ReferenceGenerator
from hsvl1.vehicle import Vehicle, VehicleStateError

H = 0.01
L1_BLOCKS = (L1Velocity, L1FlightPath, L1Pitch)


def _trimmed_baseline_inputs(blk: BaselineController) -> list[float]:
    """Baseline inputs at the trim it was designed for (start values of its inputs)."""
    return [v.start for v in blk.INPUTS]


# -- baseline: non-physical measurements -----------------------------------------------------------
def test_baseline_initialized_from_zero_measurements_gives_the_trim_commands():
    """A host that initializes the baseline before the vehicle (all connectors 0.0): trim
    commands with zero increment, not the law at V = 0 (which commands Phi_c ~ 1088)."""
    blk = BaselineController()
    p = blk.parameters
    blk.initialize([0.0] * 8)
    assert blk.outputs() == [p["Phi_trim"], p["delta_e_trim"], 0.0, 0.0]
    blk.initialize([0.0] * 6 + [0.01, -0.002])          # augmentation still passes through
    assert blk.outputs() == [p["Phi_trim"] + 0.01, p["delta_e_trim"] - 0.002, 0.0, 0.0]
    trim = _trimmed_baseline_inputs(blk)
    blk.initialize(trim)                                 # physical: the law (eq. 11) as before
    assert blk.outputs() == blk._compute(trim)


@pytest.mark.parametrize("V", [0.0, -1.0, -0.0])
def test_baseline_refuses_a_step_at_non_positive_airspeed(V):
    blk = BaselineController()
    trim = _trimmed_baseline_inputs(blk)
    blk.initialize(trim)
    held = list(blk.outputs())
    with pytest.raises(BlockInputError, match=rf"V={V!r} ft/s is outside the model envelope"):
        blk.do_step(0.0, H, [V] + trim[1:])
    assert blk.outputs() == held
    assert blk.unphysical_start([V] + trim[1:])


def test_unphysical_start_is_only_a_finite_non_positive_airspeed():
    blk = BaselineController()
    trim = _trimmed_baseline_inputs(blk)
    assert not blk.unphysical_start(trim)
    assert not blk.unphysical_start([math.nan] + trim[1:])    # non-finite: refused, not held
    assert not blk.unphysical_start([-math.inf] + trim[1:])
    for cls in L1_BLOCKS:
        b = cls()
        zeros = [0.0] * len(b.INPUTS)
        starts = [v.start for v in b.INPUTS]
        assert b.unphysical_start(zeros), cls.__name__
        assert not b.unphysical_start(starts), cls.__name__
        nan_v = list(zeros)
        nan_v[b.input_names().index("V")] = math.nan
        assert not b.unphysical_start(nan_v), cls.__name__


@pytest.mark.parametrize("cls", L1_BLOCKS, ids=lambda c: c.__name__)
def test_l1_refuses_zero_airspeed_with_a_physical_reference(cls):
    """cofmupy's first step: V = 0 but the reference already propagated (not all-zero)."""
    b = cls()
    starts = [v.start for v in b.INPUTS]
    b.initialize([0.0] * len(starts))
    inputs = list(starts)
    inputs[b.input_names().index("V")] = 0.0
    assert any(inputs)
    with pytest.raises(BlockInputError, match="V=0.0"):
        b.do_step(0.0, H, inputs)
    assert b.y0 is None and b.k_next == 0                # nothing latched, state unchanged
    assert b.unphysical_start(inputs)


# -- vehicle: non-finite state ---------------------------------------------------------------------
def test_open_loop_vehicle_is_refused_when_it_leaves_the_floating_point_range():
    """Open loop with zero commands (non-finite at t = 6.07 s): the step from 6.06 s is
    refused naming the time; the vehicle then stays at its last finite state."""
    v = Vehicle()
    v.initialize([])
    k = 0
    with pytest.raises(VehicleStateError) as info:
        for k in range(1000):
            v.do_step(k * H, H, [0.0, 0.0])
    assert k == 606
    msg = str(info.value)
    assert msg.startswith("HypersonicVehicle: state left the floating-point range in the step "
                          "from t=6.06")
    assert "to t=6.07 s" in msg and "V=" in msg and "eta1_dot=" in msg
    assert v.time == pytest.approx(6.06) and all(map(math.isfinite, v.outputs()))
    with pytest.raises(VehicleStateError):               # and keeps refusing, never NaN
        v.do_step(k * H, H, [0.0, 0.0])


def test_non_finite_new_state_names_the_variables_that_left():
    v = Vehicle()
    v.initialize([])
    v.state[6] = math.inf                                # eta1_dot -> inf - inf = NaN in RK4
    before = list(v.outputs())
    with pytest.raises(VehicleStateError, match=r"from t=0\.0 s to t=0\.01 s: V=nan, "
                                                r"gamma=nan.*eta1_dot=nan"):
        v.do_step(0.0, H, [0.2, 0.2])
    assert v.outputs() == before and v.time == 0.0


def test_envelope_is_left_long_before_the_state_is_refused():
    """The master's envelope (docs/spec.md, section 6: |alpha| > 20 deg, |V - V_ref| > 2000 ft/s)
    stops a diverging
    run as *unstable* long before the vehicle refuses a step: open loop, alpha passes 20 deg at
    1.25 s, the refusal comes at 6.06 s."""
    from cosim.study.scenarios import load_scenarios

    # docs/spec.md, section 6 limits, data in cosim/study/scenarios.toml
    env = load_scenarios().envelope
    alpha_max_deg, dV_max = env.limit("HypersonicVehicle.alpha"), env.limit("HypersonicVehicle.V")
    v = Vehicle()
    v.initialize([])
    V0 = v.outputs()[0]
    left = None
    for k in range(1000):
        V, alpha = v.outputs()[0], v.outputs()[5]
        if left is None and (abs(math.degrees(alpha)) > alpha_max_deg
                             or abs(V - V0) > dV_max):
            left = k * H
        try:
            v.do_step(k * H, H, [0.0, 0.0])
        except VehicleStateError:
            break
    assert left is not None and left < 2.0 < v.time


# -- reference generator: sample period ------------------------------------------------------------
@pytest.mark.parametrize("h", [0.02, 0.05, 0.005, 0.01 * (1 + 1e-6), math.inf, math.nan, 0.0])
def test_reference_refuses_steps_other_than_T_s(h):
    blk = ReferenceGenerator()
    blk.initialize([])
    state = blk.get_state()
    with pytest.raises(BlockInputError, match="differs from the sample period T_s=0.01 s"):
        blk.do_step(0.0, h, [])
    assert blk.get_state() == state


def test_reference_accepts_T_s_within_round_off():
    """libcosim hands ``h`` converted from integer nanoseconds (equal to 0.01 up to round-off)."""
    a, b = ReferenceGenerator({"V_step_time": 0.0}), ReferenceGenerator({"V_step_time": 0.0})
    a.initialize([])
    b.initialize([])
    for k in range(100):
        a.do_step(k * H, H, [])
        b.do_step(k * H, 0.01 * (1 + 1e-12), [])
    assert a.outputs()[0] == pytest.approx(b.outputs()[0], rel=1e-12)
    assert a.outputs()[0] > 7702.0808


def test_finite_state_whose_sum_overflows_is_accepted(monkeypatch):
    """The fast check sums the state; a sum that overflows with every component finite is no
    refusal (the per-variable check decides)."""
    from types import SimpleNamespace

    import hsvl1.vehicle as vehicle_module

    big = [1e308] * 12
    monkeypatch.setattr(vehicle_module, "rk4_hold", lambda *args: list(big))
    # and for the compiled step (hsvl1/kernels.py), the compiled RK4 it calls
    monkeypatch.setattr(vehicle_module, "_RK4", SimpleNamespace(
        Integrator=lambda *args: SimpleNamespace(step=lambda *args: list(big))))
    v = Vehicle()
    v.initialize([])
    v.do_step(0.0, H, [0.2, 0.2])
    assert v.state == big and v.time == H
