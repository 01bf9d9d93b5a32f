"""Core block TransportDelay (hsvl1.delay): exact n-sample delay, parameter checks, state."""

from __future__ import annotations

import json
import math

import pytest

from hsvl1.block import BlockInputError, BlockParameterError
from hsvl1.delay import MAX_DELAY, TransportDelay, delay_steps

H = 0.01


def _run(block: TransportDelay, u: list[tuple[float, float]]) -> list[list[float]]:
    block.initialize(list(u[0]))
    out = []
    for k, x in enumerate(u):
        block.do_step(k * H, H, list(x))
        out.append(block.outputs())
    return out


def _ramp(n: int) -> list[tuple[float, float]]:
    return [(0.1 + 0.001 * k, -0.02 * math.sin(0.3 * k)) for k in range(n)]


@pytest.mark.parametrize("n", [0, 1, 5, 37])
def test_outputs_are_the_inputs_n_samples_earlier(n):
    u = _ramp(80)
    y = _run(TransportDelay({"delay": n * H}), u)
    for k in range(len(u)):
        assert y[k] == list(u[k - n] if k >= n else u[0])   # before t = delay: the inputs at t_0


def test_zero_delay_passes_through_and_initializes_to_the_inputs():
    b = TransportDelay()
    assert b.parameters["delay"] == 0.0 and b.n == 0
    b.initialize([0.3, -0.01])
    assert b.outputs() == [0.3, -0.01]
    b.do_step(0.0, H, [0.25, 0.02])
    assert b.outputs() == [0.25, 0.02]


@pytest.mark.parametrize("delay, msg", [
    (-0.01, "must be >= 0"), (0.015, "not a multiple of the sample period"),
    (math.inf, "must be finite"), (math.nan, "must be finite"),
    (MAX_DELAY + H, f"must be <= {MAX_DELAY}")])
def test_bad_delay_is_refused_with_a_message_naming_it(delay, msg):
    with pytest.raises(BlockParameterError, match=f"TransportDelay: parameter delay.*{msg}"):
        TransportDelay({"delay": delay})


def test_delay_multiple_of_T_s_within_rounding():
    assert delay_steps(0.07) == 7 and delay_steps(0.3) == 30 and delay_steps(0.0) == 0
    assert delay_steps(MAX_DELAY) == round(MAX_DELAY / H)


@pytest.mark.parametrize("h", [0.02, 0.005, math.nan])
def test_other_steps_and_non_finite_inputs_are_refused_state_unchanged(h):
    b = TransportDelay({"delay": 0.03})
    b.initialize([0.1, 0.0])
    b.do_step(0.0, H, [0.2, 0.01])
    before = b.get_state()
    with pytest.raises(BlockInputError, match="differs from the sample period"):
        b.do_step(H, h, [0.3, 0.0])
    with pytest.raises(BlockInputError, match="input delta_e_c is not finite"):
        b.do_step(H, H, [0.3, math.nan])
    assert b.get_state() == before


def test_state_save_restore_resumes_bit_identically():
    u = _ramp(60)
    ref = _run(TransportDelay({"delay": 0.08}), u)
    b = TransportDelay({"delay": 0.08})
    b.initialize(list(u[0]))
    for k in range(25):
        b.do_step(k * H, H, list(u[k]))
    saved = json.loads(json.dumps(b.get_state()))            # as the FMU serializes it
    fresh = TransportDelay({"delay": 0.08})
    fresh.set_state(saved)
    out = []
    for k in range(25, 60):
        fresh.do_step(k * H, H, list(u[k]))
        out.append(fresh.outputs())
    assert out == ref[25:]
    with pytest.raises(BlockInputError, match="state holds 8 samples, the delay needs 3"):
        TransportDelay({"delay": 0.03}).set_state(saved)
