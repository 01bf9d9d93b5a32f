"""Tests of the reference generator (seed eqs. 22-25, docs/spec.md, section 5)."""

import math

import numpy as np
import pytest
from scipy.signal import lsim, step

from hsvl1.block import BlockInputError, BlockParameterError
from hsvl1.reference import ReferenceGenerator, filter_transfer_function

T = 0.01


def run(blk, n):
    blk.initialize([])
    out = [blk.outputs()]
    rows = []
    for k in range(n):
        blk.do_step(k * T, T, [])
        rows.append(list(blk.outputs()))
    return out[0], np.array(rows)


def test_initial_outputs_and_hold_before_steps():
    blk = ReferenceGenerator()
    first, rows = run(blk, 100)
    assert first == [7702.0808, 0.0]
    assert np.all(rows[:, 0] == 7702.0808) and np.all(rows[:, 1] == 0.0)


def test_unit_dc_gain_and_step_response_against_scipy():
    blk = ReferenceGenerator({"V_step_time": 0.0, "gamma_step1_time": 0.0,
                              "gamma_step2_time": 1e6, "gamma_step3_time": 1e6})
    n = 20000
    _, rows = run(blk, n)
    t = np.arange(n) * T
    num, den = filter_transfer_function(1.0, 0.04, 0.8)
    _, yV = step((num, den), T=t)
    num, den = filter_transfer_function(2.0, 0.12, 0.9)
    _, yg = step((num, den), T=t)
    assert np.max(np.abs(rows[:, 0] - 7702.0808 - 800.0 * yV)) < 1e-6 * 800
    assert np.max(np.abs(rows[:, 1] - math.radians(0.35) * yg)) < 1e-6 * math.radians(0.35)
    assert rows[-1, 1] == pytest.approx(math.radians(0.35), rel=1e-6)


def test_schedule_of_spec5_against_lsim():
    blk = ReferenceGenerator()
    n = 30000
    _, rows = run(blk, n)
    t = np.arange(n) * T
    u = np.where(t >= 70, math.radians(0.35), 0) + np.where(t >= 110, math.radians(-0.65), 0) \
        + np.where(t >= 160, math.radians(0.3), 0)
    num, den = filter_transfer_function(2.0, 0.12, 0.9)
    _, y, _ = lsim((num, den), u, t, interp=False)
    assert np.max(np.abs(rows[:, 1] - y)) < 1e-9
    uV = np.where(t >= 70, 800.0, 0.0)
    num, den = filter_transfer_function(1.0, 0.04, 0.8)
    _, yV, _ = lsim((num, den), uV, t, interp=False)
    assert np.max(np.abs(rows[:, 0] - 7702.0808 - yV)) < 1e-6
    assert rows[7000, 0] == 7702.0808                  # r(t_k) uses the state only
    assert 0.0 < rows[7001, 0] - 7702.0808 < 1e-3      # strictly proper: smooth start


def test_refusals():
    with pytest.raises(BlockParameterError, match="omega_c2"):
        ReferenceGenerator({"omega_c2": 0.0})
    blk = ReferenceGenerator()
    blk.initialize([])
    with pytest.raises(BlockInputError):
        blk.do_step(0.0, 0.0, [])


def test_state_roundtrip():
    a, b = ReferenceGenerator(), ReferenceGenerator()
    run(a, 7100)
    b.set_state(a.get_state())
    a.do_step(71.0, T, [])
    b.do_step(71.0, T, [])
    assert a.outputs() == b.outputs()


def test_zoh_discretize_is_cont2discrete_bit_for_bit():
    """The command filters' ZOH (scipy.linalg.expm directly, no scipy.signal import at run time,
    the solver cache) equals scipy.signal.cont2discrete(..., "zoh") bit for bit."""
    from scipy.signal import cont2discrete

    from hsvl1.reference import filter_state_space, zoh_discretize

    rng = np.random.default_rng(22)
    cases = [(0.1, 0.4, 0.9, 0.01), (0.5, 1.2, 0.7, 0.01)]
    cases += [tuple(float(v) for v in rng.uniform(0.01, 5.0, 3)) + (float(rng.choice(
        [0.001, 0.01, 0.02, 0.1])),) for _ in range(40)]
    for w1, w2, eps, h in cases:
        A, B, C = filter_state_space(w1, w2, eps)
        ref = cont2discrete((A, B.reshape(3, 1), C.reshape(1, 3), np.zeros((1, 1))), h,
                            method="zoh")
        Ad, Bd = zoh_discretize(A, B.reshape(3, 1), h)
        assert Ad.tobytes() == np.ascontiguousarray(ref[0]).tobytes(), (w1, w2, eps, h)
        assert Bd.tobytes() == np.ascontiguousarray(ref[1]).tobytes(), (w1, w2, eps, h)
    A2, B2 = rng.standard_normal((4, 4)), rng.standard_normal((4, 2))
    ref = cont2discrete((A2, B2, np.eye(4), np.zeros((4, 2))), 0.05, method="zoh")
    Ad, Bd = zoh_discretize(A2, B2, 0.05)
    assert Ad.tobytes() == np.ascontiguousarray(ref[0]).tobytes()
    assert Bd.tobytes() == np.ascontiguousarray(ref[1]).tobytes()
