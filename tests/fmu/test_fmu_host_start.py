"""FMU level: start-up hold of the controllers, the vehicle's non-finite refusal, the reference
generator's step (points 2, 4 and 6). Core-level tests:
``tests/core/test_start_and_state_refusals.py``.

Every controller unit is started as a host that propagates nothing does it (cofmupy, an
fmucontainer that initializes a controller before the vehicle): all inputs 0.0 at initialization,
then a first step whose measured airspeed is still 0.0.
"""

from __future__ import annotations

import math

import pytest
from fmpy.fmi1 import FMICallException
from fmu_harness import H

FMI_WARNING, FMI_DISCARD, FMI_ERROR = 1, 2, 3
CONTROLLERS = ("BaselineController", "L1Velocity", "L1FlightPath", "L1Pitch")


def _zero_start(make_instance, extracted, model):
    inst = make_instance(model, "zero")
    md = extracted[model][1]
    inst.initialize(None, {n: 0.0 for n in inst.inputs})
    return inst, md


def _first_inputs(inst, trim_point, V):
    """Inputs of a first step in cofmupy: the reference has propagated, the vehicle not (V)."""
    values = {"V_ref": trim_point["V"], "gamma_ref": 0.0}
    return [V if n == "V" else values.get(n, 0.0) for n in inst.inputs]


@pytest.mark.parametrize("model", CONTROLLERS)
def test_first_step_with_zero_airspeed_holds_initial_outputs(make_instance, extracted, trim_point,
                                                             model):
    inst, _ = _zero_start(make_instance, extracted, model)
    initial = inst.output_values()
    out = inst.step(0, _first_inputs(inst, trim_point, 0.0))        # fmi2OK, no exception
    assert out == initial
    warnings = [m for m in inst.messages if m[0] == FMI_WARNING]
    assert warnings and "first step at t=0.0" in warnings[-1][2]
    assert "not physical yet" in warnings[-1][2] and "V=0.0" in warnings[-1][2]
    # only the first step: the same measurements one step later are refused
    with pytest.raises(FMICallException) as info:
        inst.step(1, _first_inputs(inst, trim_point, 0.0))
    assert info.value.status == FMI_DISCARD
    assert inst.output_values() == initial
    errors = [m for m in inst.messages if m[0] == FMI_ERROR]
    assert errors and "V=0.0" in errors[-1][2] and "outside the model envelope" in errors[-1][2]


def test_baseline_started_from_zero_inputs_commands_the_trim(make_instance, extracted):
    """Initialized with every input 0.0 (fmucontainer cutting the loop before the vehicle): the
    baseline commands its trim (parameters Phi_trim, delta_e_trim), not Phi_c = 1088."""
    inst, _ = _zero_start(make_instance, extracted, "BaselineController")
    Phi_trim, de_trim = inst.get(["Phi_trim", "delta_e_trim"])
    assert 0.2 < Phi_trim < 0.4 and 0.1 < de_trim < 0.3
    assert inst.get(["Phi_c", "delta_e_c", "Phi_b", "delta_e_b"]) == [Phi_trim, de_trim, 0.0, 0.0]


@pytest.mark.parametrize("model", CONTROLLERS)
def test_first_step_hold_still_refuses_non_finite_and_wrong_steps(make_instance, extracted,
                                                                  trim_point, model):
    inst, _ = _zero_start(make_instance, extracted, model)
    bad = _first_inputs(inst, trim_point, 0.0)
    bad[-1] = math.nan
    with pytest.raises(FMICallException) as info:
        inst.step(0, bad)
    assert info.value.status == FMI_DISCARD
    inst2, _ = _zero_start(make_instance, extracted, model)
    inst2.fmu.setReal(inst2._in_vr, _first_inputs(inst2, trim_point, 0.0))
    with pytest.raises(FMICallException) as info:
        inst2.fmu.doStep(0.0, -H if model == "BaselineController" else 2 * H)
    assert info.value.status == FMI_DISCARD


@pytest.mark.parametrize("model", CONTROLLERS)
def test_physical_first_step_is_not_held(make_instance, extracted, trim_point, model):
    """With propagated (trimmed) measurements nothing is held and nothing is logged."""
    from fmu_harness import base_inputs

    inst = make_instance(model, "trim")
    base = base_inputs(model, extracted[model][1], trim_point)
    inst.initialize(None, base)
    inst.step(0, [base[n] for n in inst.inputs])
    assert not [m for m in inst.messages if m[0] >= FMI_WARNING]


def test_open_loop_vehicle_discards_the_step_that_leaves_the_floating_point_range(
        make_instance, extracted):
    """Zero commands, open loop: fmi2OK up to t = 6.06 s, then fmi2Discard naming the time and the
    state; the outputs stay those of the last successful time (finite)."""
    inst = make_instance("HypersonicVehicle", "openloop")
    inst.initialize(None, {"Phi_c": 0.0, "delta_e_c": 0.0})
    k = 0
    with pytest.raises(FMICallException) as info:
        for k in range(1000):
            inst.step(k, [0.0, 0.0])
    assert info.value.status == FMI_DISCARD and k == 606
    assert all(map(math.isfinite, inst.output_values()))
    errors = [m for m in inst.messages if m[0] == FMI_ERROR]
    assert len(errors) == 1
    assert "state left the floating-point range in the step from t=6.06" in errors[0][2]
    assert "V=" in errors[0][2] and "eta2_dot=" in errors[0][2]
    with pytest.raises(FMICallException) as info:
        inst.step(k, [0.0, 0.0])
    assert info.value.status == FMI_DISCARD


@pytest.mark.parametrize("h", [0.02, 0.05, 0.003])
def test_reference_generator_refuses_other_steps(make_instance, extracted, built_fmus, h):
    from fmpy import read_model_description

    md = read_model_description(str(built_fmus["ReferenceGenerator"]))
    assert md.coSimulation.canHandleVariableCommunicationStepSize is False
    inst = make_instance("ReferenceGenerator", "step")
    inst.initialize()
    before = inst.output_values()
    with pytest.raises(FMICallException) as info:
        inst.fmu.doStep(0.0, h)
    assert info.value.status == FMI_DISCARD
    assert inst.output_values() == before
    errors = [m for m in inst.messages if m[0] == FMI_ERROR]
    assert errors and (f"h={h!r} s does not divide the sample period T_s=0.01 s"
                       in errors[-1][2])
    inst.step(0)                                          # the right step still works
