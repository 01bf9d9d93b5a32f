"""Every sampled FMU at a communication step ``T_s / n``: samples at the sample instants only.

Twin instances of one unit: ``a`` stepped by ``T_s`` = 0.01 s, ``b`` by ``T_s / 4``. ``b`` gets the
same inputs as ``a`` at the sample instants and other (perturbed) inputs at the sub-steps, which a
sample-and-hold unit must not read: after every one of its four sub-steps ``b``'s outputs are
``a``'s after the step of that period, bit for bit. An FMU state taken between two sample instants
resumes there (the phase within the period is part of the state). Steps that do not divide
``T_s`` are refused with the message naming both.
"""

from __future__ import annotations

import math

import pytest
from fmpy.fmi1 import FMICallException
from fmu_harness import MODELS, base_inputs, input_sequence

import build_fmus

FMI_DISCARD, FMI_ERROR = 2, 3
T_S = 0.01
N_SUB = 4
SAMPLED = [m for m in MODELS if build_fmus.UNIT_BY_NAME[m].timing == "sampled"]


def _pair(make_instance, extracted, trim_point, model):
    base = base_inputs(model, extracted[model][1], trim_point)
    a, b = make_instance(model, "a"), make_instance(model, "b")
    a.initialize(None, base)
    b.initialize(None, base)
    return a, b, base


def _sub_step(inst, t: float, h: float, inputs: list[float]) -> list[float]:
    if inst._in_vr:
        inst.fmu.setReal(inst._in_vr, inputs)
    inst.fmu.doStep(t, h)
    return inst.output_values()


@pytest.mark.parametrize("model", SAMPLED)
def test_a_quarter_step_holds_the_outputs_of_the_sample_instants(make_instance, extracted,
                                                                 trim_point, model):
    a, b, base = _pair(make_instance, extracted, trim_point, model)
    n = 30
    seq = input_sequence(base, a.inputs, n, variant=1)
    other = input_sequence(base, a.inputs, n * N_SUB, variant=-3)
    h = T_S / N_SUB
    for k in range(n):
        want = a.step(k, seq[k])
        for j in range(N_SUB):
            inputs = seq[k] if j == 0 else other[k * N_SUB + j]
            got = _sub_step(b, (k * N_SUB + j) * h, h, list(inputs))
            assert got == want, (model, k, j)
    assert not [m for m in a.messages + b.messages if m[0] >= FMI_ERROR]


@pytest.mark.parametrize("model", SAMPLED)
def test_an_fmu_state_between_sample_instants_resumes_there(make_instance, extracted,
                                                            trim_point, model):
    a, b, base = _pair(make_instance, extracted, trim_point, model)
    seq = input_sequence(base, a.inputs, 12, variant=1)
    h = T_S / N_SUB
    m = 0
    for k in range(6):
        for _ in range(N_SUB):
            _sub_step(b, m * h, h, list(seq[k]))
            m += 1
    _sub_step(b, m * h, h, list(seq[6]))           # the sample at t_6, then one sub-step more
    _sub_step(b, (m + 1) * h, h, list(seq[6]))
    state = b.fmu.getFMUstate()
    first = [_sub_step(b, (m + 2 + i) * h, h, list(seq[6 + (i + 2) // N_SUB])) for i in range(6)]
    b.fmu.setFMUstate(state)
    again = [_sub_step(b, (m + 2 + i) * h, h, list(seq[6 + (i + 2) // N_SUB])) for i in range(6)]
    b.fmu.freeFMUstate(state)
    assert again == first
    if model != "ReferenceGenerator":              # (at rest before its first step at 70 s)
        assert first[1] != first[2]                # the sample at t_7 (i = 2), not before


@pytest.mark.parametrize("model", SAMPLED)
@pytest.mark.parametrize("h", [0.003, 0.02, 0.0075])
def test_steps_that_do_not_divide_the_sample_period_are_refused(make_instance, extracted,
                                                                trim_point, model, h):
    a, _, base = _pair(make_instance, extracted, trim_point, model)
    before = a.output_values()
    with pytest.raises(FMICallException) as info:
        a.fmu.doStep(0.0, h)
    assert info.value.status == FMI_DISCARD
    assert a.output_values() == before
    errors = [msg for status, _, msg in a.messages if status == FMI_ERROR]
    assert len(errors) == 1
    assert errors[0].startswith(f"{model}: communication step h={h!r} s does not divide the "
                                "sample period T_s=0.01 s")


@pytest.mark.parametrize("model", [m for m in SAMPLED if m != "ReferenceGenerator"])
def test_a_non_finite_input_between_sample_instants_is_still_refused(make_instance, extracted,
                                                                     trim_point, model):
    a, _, base = _pair(make_instance, extracted, trim_point, model)
    h = T_S / 2
    _sub_step(a, 0.0, h, [base[n] for n in a.inputs])
    bad = [base[n] for n in a.inputs]
    bad[0] = math.nan
    with pytest.raises(FMICallException) as info:
        _sub_step(a, h, h, bad)
    assert info.value.status == FMI_DISCARD
    errors = [msg for status, _, msg in a.messages if status == FMI_ERROR]
    assert errors and f"input {a.inputs[0]} is not finite" in errors[-1]
