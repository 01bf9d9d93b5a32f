"""Saturation-aware L1 law (beyond the paper; design.md "Saturation-aware augmentation").

Unsaturated, the saturation-aware blocks are bit-identical to the paper's law and their hedges are
exactly zero; saturated, the estimate ``sigma_hat`` stays at the true uncertainty instead of winding
up; the thrust allocation S6 points the thrust moment the way the missing elevator moment points.
"""

import math
import random

import pytest

from hsvl1.block import BlockParameterError
from hsvl1.l1_blocks import L1FlightPath, L1Pitch, L1Velocity, b_pitch
from hsvl1.l1_hedge import SaturationHedge, clip_deficit
from hsvl1.l1_law import ScalarL1Loop, integrator_filter
from hsvl1.parameters import VehicleParameters

T = 0.01
NOM = VehicleParameters.nominal()
V0, H0, A0, PHI0 = 7702.0808, 85000.0, 0.0287, 0.268
SAT = {"saturation_aware": True}


def test_clip_deficit():
    assert clip_deficit(0.3, -0.5, 0.5) == 0.0
    assert clip_deficit(0.5, -0.5, 0.5) == 0.0
    assert clip_deficit(0.7, -0.5, 0.5) == pytest.approx(-0.2)
    assert clip_deficit(-0.9, -0.5, 0.5) == pytest.approx(0.4)


def _pitch_inputs(rng, de_c):
    return [rng.uniform(-0.02, 0.02), rng.uniform(-0.02, 0.02), V0 + rng.uniform(-50, 50),
            H0 + rng.uniform(-500, 500), de_c]


@pytest.mark.parametrize("hedge_reference", [True, False])
def test_pitch_unsaturated_is_bit_identical_to_paper_law(hedge_reference):
    paper = L1Pitch()
    sat = L1Pitch({**SAT, "hedge_reference": hedge_reference})
    rng = random.Random(3)
    first = _pitch_inputs(rng, 0.2)
    paper.initialize(first)
    sat.initialize(first)
    for k in range(500):
        inputs = _pitch_inputs(rng, rng.uniform(-0.52, 0.52))       # inside +-de_max = 0.5236
        paper.do_step(k * T, T, inputs)
        sat.do_step(k * T, T, inputs)
        assert sat.outputs()[:3] == paper.outputs()[:3]             # exact, not approximate
        assert sat.outputs()[3] == 0.0                              # PCH hedge q_h
    assert paper.outputs()[3] == 0.0


def test_velocity_and_flight_path_unsaturated_are_bit_identical():
    rng = random.Random(5)
    pv, sv = L1Velocity(), L1Velocity(SAT)
    pf, sf = L1FlightPath(), L1FlightPath(SAT)
    for blk in (pv, sv):
        blk.initialize([V0, V0, A0, H0, PHI0, PHI0, 0.2])
    for blk in (pf, sf):
        blk.initialize([0.0, 0.0, V0, A0, H0, PHI0, 0.0])
    for k in range(500):
        V = V0 + rng.uniform(-20, 20)
        vin = [V, V0 + 5.0, A0 + rng.uniform(-0.01, 0.01), H0, PHI0,
               rng.uniform(0.01, 1.19), rng.uniform(-0.5, 0.5)]          # within both limits
        fin = [rng.uniform(-0.01, 0.01), 0.001, V, A0, H0, PHI0, 0.0]     # no pitch hedge
        for blk in (pv, sv):
            blk.do_step(k * T, T, vin)
        for blk in (pf, sf):
            blk.do_step(k * T, T, fin)
        assert sv.outputs() == pv.outputs()
        assert sf.outputs() == pf.outputs()
    assert sv.allocation == 0.0 and sf.theta_h == 0.0


def _saturated_pitch_loop(block, sigma_true, n=1500):
    """Plant with the predictor's structure, ``q' = A_m q + b (sat(delta_e_a) + sigma)``; the
    baseline adds nothing, so ``delta_e_c = delta_e_a``. Returns the sigma_hat history."""
    b = b_pitch(V0, H0)
    A_m = block.parameters["A_m"]
    de_max = block.parameters["delta_e_max"]
    e = math.exp(A_m * T)
    q, de_c = 0.0, 0.0
    block.initialize([q, 0.0, V0, H0, de_c])
    hist = []
    for k in range(n):
        block.do_step(k * T, T, [q, 0.0, V0, H0, de_c])
        de_c = block.outputs()[0]
        applied = min(max(de_c, -de_max), de_max)
        q = e * q + (e - 1.0) / A_m * b * (applied + sigma_true)
        hist.append(block.outputs()[2])
    return hist


def test_saturated_sigma_hat_does_not_wind_up():
    # Tracking q_c = 0 needs delta_e_a = -sigma = 0.7 rad > de_max = 0.5236 rad: saturated.
    paper = _saturated_pitch_loop(L1Pitch(), -0.7)
    sat = _saturated_pitch_loop(L1Pitch({**SAT, "hedge_reference": False}), -0.7)
    pch = _saturated_pitch_loop(L1Pitch(SAT), -0.7)
    assert abs(paper[-1]) > 5.0 and abs(paper[-1]) > abs(paper[len(paper) // 2])  # winds up
    assert sat[-1] == pytest.approx(-0.7, abs=1e-6)                # the true uncertainty
    assert pch[-1] == pytest.approx(-0.7, abs=1e-6)
    assert max(abs(s) for s in sat[100:]) < 1.0 and max(abs(s) for s in pch[100:]) < 1.0


def test_pch_hedge_moves_the_reference_when_saturated():
    blk = L1Pitch(SAT)
    _saturated_pitch_loop(blk, -0.7, n=300)
    q_h = blk.outputs()[3]
    # the deficit is negative (too little positive deflection) and b_q < 0: x_h > 0
    assert q_h > 0.0
    assert blk.hedge.hedged_reference(0.0) == q_h


def test_hedge_decays_after_the_deficit_vanishes():
    loop = ScalarL1Loop(-2.0, 10.0, 1.0, T, integrator_filter())
    hedge = SaturationHedge(loop)
    hedge.after_step(1.0)
    assert hedge.before_step(0.3) > 0.0
    x1 = hedge.x_h
    hedge.after_step(1.0)
    assert hedge.before_step(0.0) == pytest.approx(math.exp(-2.0 * T) * x1, rel=1e-15)
    assert loop.x_hat == pytest.approx(x1, rel=1e-15)   # the predictor took the deficit once


def test_allocation_asks_thrust_for_the_missing_nose_down_moment():
    blk = L1Velocity(SAT)
    blk.initialize([V0, V0, A0, H0, PHI0, PHI0, 0.0])
    blk.do_step(0.0, T, [V0, V0, A0, H0, PHI0, PHI0, 0.7])      # elevator command beyond 0.5236
    # ce < 0 and zT > 0: the missing positive (nose-down) deflection is replaced by less thrust
    assert blk.allocation < 0.0
    off = L1Velocity({**SAT, "allocation_gain": 0.0})
    off.initialize([V0, V0, A0, H0, PHI0, PHI0, 0.0])
    off.do_step(0.0, T, [V0, V0, A0, H0, PHI0, PHI0, 0.7])
    assert off.allocation == 0.0
    assert blk.outputs()[0] == pytest.approx(off.outputs()[0] + blk.allocation, abs=0.0)


def test_saturation_state_round_trip():
    a = L1Pitch(SAT)
    _saturated_pitch_loop(a, -0.7, n=50)
    b = L1Pitch(SAT)
    b.set_state(a.get_state())
    inputs = [0.01, 0.0, V0, H0, 0.9]
    a.do_step(0.5, T, inputs)
    b.do_step(0.5, T, inputs)
    assert a.outputs() == b.outputs()


def test_bad_saturation_parameters_are_refused():
    with pytest.raises(BlockParameterError, match="Phi_min"):
        L1Velocity({**SAT, "Phi_min": 1.5, "Phi_max": 1.2})
