"""Communication steps that divide the sample period (``hsvl1.sampling``), without FMI.

A sampled unit accepts ``h = T_s / n`` and samples at ``t_start + j T_s`` only; every other step is
refused with one message naming ``T_s`` and ``h``. The vehicle's input disturbance keeps its own
grid of ``T_s``, so a finer step flies the same realization.
"""

from __future__ import annotations

import math

import pytest

from hsvl1.design import T_S
from hsvl1.sampling import STEP_TOL, SampleClock, sample_index, step_refusal
from hsvl1.vehicle import DISTURBANCE_PERIOD, Vehicle


@pytest.mark.parametrize("h", [0.01, 0.005, 0.0025, 0.002, 0.001, 0.0001, 0.01 / 3])
def test_divisors_of_the_sample_period_are_accepted(h):
    assert step_refusal("U", T_S, h) is None


@pytest.mark.parametrize("h", [0.003, 0.004, 0.0075, 0.02, 0.05, 0.011, 0.0, -0.01, math.nan,
                               math.inf])
def test_other_steps_are_refused_naming_the_period_and_the_step(h):
    why = step_refusal("L1Pitch", T_S, h)
    assert why is not None
    assert why.startswith(f"L1Pitch: communication step h={h!r} s does not divide the sample "
                          f"period T_s={T_S!r} s")
    assert "T_s/n" in why and f"{STEP_TOL:g}" in why


def test_the_tolerance_is_relative_to_the_period():
    """A step off by less than STEP_TOL T_s is the divisor; by ten times that, refused."""
    assert step_refusal("U", T_S, 0.001 * (1 + 0.1 * STEP_TOL)) is None
    assert step_refusal("U", T_S, 0.001 * (1 + 10 * STEP_TOL)) is not None


@pytest.mark.parametrize("n", [1, 2, 4, 10])
def test_clock_samples_every_nth_step(n):
    clock = SampleClock(T_S)
    h = T_S / n
    pattern = []
    for _ in range(3 * n):
        assert clock.refusal("U", h) is None
        pattern.append(clock.due())
        clock.advance(h)
    assert pattern == ([True] + [False] * (n - 1)) * 3


def test_clock_with_a_variable_step_stays_on_the_sample_instants():
    """Steps may change as long as each divides T_s and none carries past a sample instant."""
    clock = SampleClock(T_S)
    seen = []
    for h in (0.005, 0.0025, 0.0025, 0.01, 0.001):
        assert clock.refusal("U", h) is None, h
        seen.append(clock.due())
        clock.advance(h)
    assert seen == [True, False, False, True, True]
    assert clock.refusal("U", 0.005) is None              # 0.001 done: 0.006
    clock.advance(0.005)
    why = clock.refusal("U", 0.005)                       # 0.004 left before the next instant
    assert why is not None and "carry past the next sample instant" in why


def test_clock_state_round_trips():
    a = SampleClock(T_S)
    for _ in range(3):
        a.advance(0.002)
    b = SampleClock(T_S)
    b.set_state(a.get_state())
    assert [b.due()] == [a.due()] == [False]
    b.advance(0.002)
    b.advance(0.002)
    assert b.due()


def test_sample_index_is_the_step_number_on_the_grid_and_the_period_between():
    for k in range(0, 30001, 997):
        assert sample_index(k * 0.01, T_S) == k
    for m in range(0, 3000):
        assert sample_index(m * 0.001, T_S) == m // 10, m
    assert sample_index(0.015, T_S) == 1


def _disturbances(h: float, t_end: float) -> list[tuple[float, float, float]]:
    """``(t, d_Phi, d_delta_e)`` the vehicle reports after each step of ``h`` with trim commands
    (input disturbance on, seed 3)."""
    v = Vehicle({"input_disturbance": True, "seed": 3})
    v.initialize([])
    assert v.trim is not None
    cmd = [v.trim.Phi, v.trim.delta_e]
    out = []
    n = round(t_end / h)
    names = Vehicle.output_names()
    i_p, i_e = names.index("d_Phi"), names.index("d_delta_e")
    for k in range(n):
        v.do_step(k * h, h, cmd)
        y = v.outputs()
        out.append(((k + 1) * h, y[i_p], y[i_e]))
    return out


def test_vehicle_disturbance_keeps_its_grid_at_a_finer_step():
    """Scenario III's disturbance is drawn per T_s, not per step: h = 0.001 reports the same
    sample as h = 0.01 at every sample instant and holds it over the period."""
    assert DISTURBANCE_PERIOD == T_S
    coarse = _disturbances(0.01, 0.2)
    fine = _disturbances(0.001, 0.2)
    assert len({d for _, d, _ in coarse}) > 10           # a new sample every T_s
    for j, (t, d_p, d_e) in enumerate(coarse):            # coarse[j]: after the step ending t_j+1
        assert fine[10 * j + 9][0] == pytest.approx(t)
        assert fine[10 * j + 9][1:] == (d_p, d_e), t
    for j in range(1, len(coarse)):                      # sample j held over [j T_s, (j+1) T_s)
        held = {row[1:] for row in fine[10 * j - 1: 10 * j + 9]}
        assert held == {coarse[j - 1][1:]}, j


def test_a_hosts_accumulated_time_is_still_the_divisor():
    """OMSimulator's last step of a 20-s run at 0.001 s (its time accumulated step by step, the
    step shortened onto the stop time), measured: accepted as T_s/10."""
    assert step_refusal("U", T_S, 0.0009999999985410568) is None
