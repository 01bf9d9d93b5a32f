"""FMI behaviour of every unit: validation, stepping, independence, reset, refusals, FMU state."""

from __future__ import annotations

import math

import pytest
from fmpy.fmi1 import FMICallException
from fmpy.validation import validate_fmu
from fmu_harness import BAD_PARAMETERS, MODELS, WITH_INPUTS, base_inputs, input_sequence

import build_fmus

FMI_DISCARD, FMI_ERROR = 2, 3


def _run(inst, seq, k0=0):
    return [inst.step(k0 + i, row) for i, row in enumerate(seq)]


def _setup(make_instance, extracted, trim_point, model, name="inst", parameters=None):
    inst = make_instance(model, name)
    base = base_inputs(model, extracted[model][1], trim_point)
    inst.initialize(parameters, base)
    return inst, base


@pytest.mark.parametrize("model", MODELS)
def test_validates_without_problems(built_fmus, model):
    fmu = built_fmus[model]
    assert validate_fmu(str(fmu)) == []
    unit = build_fmus.UNIT_BY_NAME[model]
    assert build_fmus.check_model_description(
        unit, build_fmus.read_model_description_xml(fmu)) == []


@pytest.mark.parametrize("model", MODELS)
def test_steps_and_outputs_finite(make_instance, extracted, trim_point, model):
    inst, base = _setup(make_instance, extracted, trim_point, model)
    out0 = inst.output_values()
    assert all(math.isfinite(x) for x in out0)
    rows = _run(inst, input_sequence(base, inst.inputs, 10))
    assert all(math.isfinite(x) for row in rows for x in row)
    assert not [m for m in inst.messages if m[0] >= FMI_ERROR]


@pytest.mark.parametrize("model", MODELS)
def test_outputs_available_during_initialization(make_instance, extracted, trim_point, model):
    """initial="calculated" outputs read in initialization mode equal those after it."""
    inst = make_instance(model)
    base = base_inputs(model, extracted[model][1], trim_point)
    inst.fmu.setupExperiment(startTime=0.0)
    inst.fmu.enterInitializationMode()
    inst.set(base)
    during = inst.output_values()
    inst.fmu.exitInitializationMode()
    assert inst.output_values() == during


@pytest.mark.parametrize("model", MODELS)
def test_two_instances_are_independent(make_instance, extracted, trim_point, model):
    n = 30
    a, base = _setup(make_instance, extracted, trim_point, model, "a")
    b, _ = _setup(make_instance, extracted, trim_point, model, "b")
    seq_a = input_sequence(base, a.inputs, n, variant=1)
    seq_b = input_sequence(base, b.inputs, n, variant=-2)
    inter_a, inter_b = [], []
    for k in range(n):
        inter_a.append(a.step(k, seq_a[k]))
        inter_b.append(b.step(k, seq_b[k]))
    alone_a, _ = _setup(make_instance, extracted, trim_point, model, "alone_a")
    alone_b, _ = _setup(make_instance, extracted, trim_point, model, "alone_b")
    assert _run(alone_a, seq_a) == inter_a
    assert _run(alone_b, seq_b) == inter_b
    if a.inputs:
        assert inter_a != inter_b


@pytest.mark.parametrize("model", MODELS)
def test_inputs_and_outputs_in_any_order_match_the_whole_range_calls(make_instance, extracted,
                                                                     trim_point, model):
    """The adapter serves "all inputs / all outputs, in order" by a fast path; reversed and
    one-by-one requests (the checked path) must give the same run, bit for bit."""
    n = 20
    whole, base = _setup(make_instance, extracted, trim_point, model, "whole")
    piecewise, _ = _setup(make_instance, extracted, trim_point, model, "piecewise")
    seq = input_sequence(base, whole.inputs, n, variant=3)
    in_vr = [piecewise.vars[name].valueReference for name in piecewise.inputs]
    out_vr = [piecewise.vars[name].valueReference for name in piecewise.outputs]
    for k in range(n):
        expected = whole.step(k, seq[k])
        if in_vr:
            piecewise.fmu.setReal(in_vr[::-1], list(seq[k])[::-1])
            piecewise.fmu.setReal(in_vr[:1], list(seq[k])[:1])
        piecewise.fmu.doStep(k * 0.01, 0.01)
        assert piecewise.fmu.getReal(out_vr[::-1])[::-1] == expected
        assert [piecewise.fmu.getReal([vr])[0] for vr in out_vr] == expected


@pytest.mark.parametrize("model", MODELS)
def test_reset_reproduces_the_run(make_instance, extracted, trim_point, model):
    inst, base = _setup(make_instance, extracted, trim_point, model)
    seq = input_sequence(base, inst.inputs, 25)
    first = _run(inst, seq)
    inst.fmu.reset()
    inst.initialize(None, base)
    assert _run(inst, seq) == first
    fresh, _ = _setup(make_instance, extracted, trim_point, model, "fresh")
    assert _run(fresh, seq) == first


@pytest.mark.parametrize("model", WITH_INPUTS)
def test_non_finite_input_is_discarded_and_state_kept(make_instance, extracted, trim_point,
                                                      model):
    inst, base = _setup(make_instance, extracted, trim_point, model)
    ref, _ = _setup(make_instance, extracted, trim_point, model, "ref")
    seq = input_sequence(base, inst.inputs, 12)
    assert _run(inst, seq[:5]) == _run(ref, seq[:5])
    before = inst.output_values()
    bad_name = inst.inputs[-1]
    bad = list(seq[5])
    bad[-1] = math.nan
    with pytest.raises(FMICallException) as info:
        inst.step(5, bad)
    assert info.value.status == FMI_DISCARD
    assert inst.output_values() == before
    errors = [m for m in inst.messages if m[0] == FMI_ERROR]
    assert errors and bad_name in errors[-1][2] and errors[-1][1] == "logStatusError"
    # the refused step left no trace: continuing equals a run that never saw it
    assert _run(inst, seq[5:], 5) == _run(ref, seq[5:], 5)


def test_every_unit_has_parameters_it_must_refuse():
    """A new unit is not exempt from the refusal test below: it needs a BAD_PARAMETERS entry."""
    assert sorted(BAD_PARAMETERS) == sorted(MODELS), "add the unit to fmu_harness.BAD_PARAMETERS"


@pytest.mark.parametrize("model, name, value",
                         [(m, n, v) for m in MODELS for n, v in BAD_PARAMETERS.get(m, ())])
def test_bad_parameter_fails_initialization_and_process_survives(
        make_instance, extracted, trim_point, model, name, value):
    inst = make_instance(model, "bad")
    inst.fmu.setupExperiment(startTime=0.0)
    inst.fmu.enterInitializationMode()
    inst.set({name: value})
    with pytest.raises(FMICallException) as info:
        inst.fmu.exitInitializationMode()
    assert info.value.status >= FMI_ERROR
    assert any(m[0] == FMI_ERROR and name in m[2] for m in inst.messages), inst.messages
    inst.fmu.freeInstance()
    inst.alive = False
    # the process and other instances go on
    ok, base = _setup(make_instance, extracted, trim_point, model, "after")
    assert all(math.isfinite(x) for x in _run(ok, input_sequence(base, ok.inputs, 3))[-1])


@pytest.mark.parametrize("model", MODELS)
def test_fmu_state_save_restore_is_bit_identical(make_instance, extracted, trim_point, model):
    inst, base = _setup(make_instance, extracted, trim_point, model)
    seq = input_sequence(base, inst.inputs, 220)
    _run(inst, seq[:20])
    state = inst.fmu.getFMUstate()
    first = _run(inst, seq[20:120], 20)
    inst.fmu.setFMUstate(state)
    second = _run(inst, seq[20:120], 20)
    assert second == first
    # serialized into a second instance
    blob = inst.fmu.serializeFMUstate(state)
    inst.fmu.freeFMUstate(state)
    other, _ = _setup(make_instance, extracted, trim_point, model, "other")
    _run(other, seq[:3])  # somewhere else entirely
    restored = other.fmu.deSerializeFMUstate(blob)
    other.fmu.setFMUstate(restored)
    other.fmu.freeFMUstate(restored)
    assert _run(other, seq[20:120], 20) == first


def test_reset_after_failed_initialization(make_instance, extracted, trim_point):
    model = "HypersonicVehicle"
    inst = make_instance(model, "bad_then_reset")
    inst.fmu.setupExperiment(startTime=0.0)
    inst.fmu.enterInitializationMode()
    inst.set({"m": -1.0})
    with pytest.raises(FMICallException):
        inst.fmu.exitInitializationMode()
    inst.fmu.reset()
    base = base_inputs(model, extracted[model][1], trim_point)
    inst.initialize(None, base)
    ref, _ = _setup(make_instance, extracted, trim_point, model, "ref")
    seq = input_sequence(base, inst.inputs, 5)
    assert _run(inst, seq) == _run(ref, seq)


def test_setting_a_parameter_after_initialization_is_refused(make_instance, extracted,
                                                            trim_point):
    inst, _ = _setup(make_instance, extracted, trim_point, "L1Pitch")
    with pytest.raises(FMICallException) as info:
        inst.set({"k": 3.0})
    assert info.value.status >= FMI_ERROR
    assert any("k cannot be set after initialization" in m[2] for m in inst.messages)


def test_many_instantiations_keep_the_interpreter_sound(extracted):
    """PythonFMU 0.7.0 releases a borrowed reference to the slave module's globals on every
    instantiation; the slave scripts compensate (``pin_script_globals``)."""
    import gc

    from fmu_harness import Instance

    for i in range(40):
        for model in MODELS:
            unzip, md = extracted[model]
            inst = Instance(unzip, md, f"churn{i}")
            inst.free()
        gc.collect()
    import hsvl1.fmi_adapter  # the modules are still intact
    assert hsvl1.fmi_adapter.BlockSlave.__name__ == "BlockSlave"
