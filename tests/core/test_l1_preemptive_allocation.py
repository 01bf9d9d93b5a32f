"""Pre-emptive pitch-moment allocation S7 of ``L1Velocity`` (beyond the paper;
``results/design.md`` section 6).

Off by default (``preemptive_gain = 0``) and inactive while the elevator command stays inside
``allocation_onset * delta_e_max``: bit-identical to S6 alone there. Inside the band it asks the
thrust for ``g_p`` times the pitch moment of the part of the command beyond the onset; beyond the
limit S6 adds on top, so the allocation is continuous in the command.
"""

import math
import random

import pytest

from hsvl1.block import BlockParameterError
from hsvl1.l1_blocks import L1Velocity
from hsvl1.parameters import VehicleParameters

T = 0.01
NOM = VehicleParameters.nominal()
V0, H0, A0, PHI0 = 7702.0808, 85000.0, 0.0287, 0.268
DE_MAX = NOM.de_max
S7 = {"saturation_aware": True, "allocation_onset": 0.8, "preemptive_gain": 0.3}


def _kappa(V: float = V0, h: float = H0, alpha: float = A0) -> float:
    """``M_delta_e / M_Phi`` of S6 at the nominal parameters (eq. 2, eq. 4, Appendix)."""
    c = NOM
    T_Phi = ((c.beta1 * alpha + c.beta3) * alpha + c.beta5) * alpha + c.beta7
    qbar = 0.5 * c.rho0 * math.exp(-(h - c.h0) / c.hs) * V ** 2
    return qbar * c.S * c.cbar * c.ce / (c.zT * T_Phi)


def _allocation(params: dict, de_c: float) -> float:
    blk = L1Velocity(params)
    blk.initialize([V0, V0, A0, H0, PHI0, PHI0, 0.0])
    blk.do_step(0.0, T, [V0, V0, A0, H0, PHI0, PHI0, de_c])
    return blk.allocation


def test_inside_the_onset_s7_is_bit_identical_to_s6_alone():
    rng = random.Random(7)
    s6, s7 = L1Velocity({"saturation_aware": True}), L1Velocity(S7)
    for blk in (s6, s7):
        blk.initialize([V0, V0, A0, H0, PHI0, PHI0, 0.2])
    for k in range(400):
        vin = [V0 + rng.uniform(-20, 20), V0 + 5.0, A0 + rng.uniform(-0.01, 0.01), H0, PHI0,
               rng.uniform(0.01, 1.19), rng.uniform(-0.8, 0.8) * DE_MAX]      # |de_c| <= onset
        for blk in (s6, s7):
            blk.do_step(k * T, T, vin)
        assert s7.outputs() == s6.outputs()
    assert s7.allocation == 0.0


def test_default_parameters_leave_s7_off():
    assert L1Velocity().parameters["preemptive_gain"] == 0.0
    de_c = 0.95 * DE_MAX                                       # in the band, inside the limit
    assert _allocation({"saturation_aware": True}, de_c) == 0.0
    assert _allocation({"saturation_aware": True, "allocation_onset": 0.8}, de_c) == 0.0


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_in_the_band_thrust_takes_the_pitch_moment_beyond_the_onset(sign):
    de_c = sign * 0.9 * DE_MAX
    got = _allocation(S7, de_c)
    want = 0.3 * _kappa() * (de_c - sign * 0.8 * DE_MAX)
    assert got == pytest.approx(want, rel=1e-12)
    # ce < 0, zT > 0: a positive (nose-down) command near its limit asks for less thrust
    assert math.copysign(1.0, got) == -sign


def test_beyond_the_limit_s6_adds_on_top_and_the_allocation_is_continuous():
    k = _kappa()
    below = _allocation(S7, DE_MAX * (1.0 - 1e-9))
    at = _allocation(S7, DE_MAX)
    above = _allocation(S7, 1.2 * DE_MAX)
    assert at == pytest.approx(0.3 * k * 0.2 * DE_MAX, rel=1e-12)
    assert below == pytest.approx(at, rel=1e-6)
    assert above == pytest.approx(at + k * 0.2 * DE_MAX, rel=1e-12)
    # S6 alone beyond the limit gives only the second part
    s6 = _allocation({"saturation_aware": True}, 1.2 * DE_MAX)
    assert above - at == pytest.approx(s6, rel=1e-12)


def test_s7_needs_saturation_aware():
    """The paper's law (saturation_aware false) ignores the allocation parameters."""
    paper = L1Velocity()
    with_s7 = L1Velocity({"allocation_onset": 0.8, "preemptive_gain": 0.3})
    for blk in (paper, with_s7):
        blk.initialize([V0, V0, A0, H0, PHI0, PHI0, 0.0])
        blk.do_step(0.0, T, [V0, V0 + 3.0, A0, H0, PHI0, PHI0, 0.95 * DE_MAX])
    assert with_s7.outputs() == paper.outputs()


@pytest.mark.parametrize("params, msg", [
    ({"allocation_onset": 0.0}, "allocation_onset must be in (0, 1], got 0.0"),
    ({"allocation_onset": 1.5}, "allocation_onset must be in (0, 1], got 1.5"),
    ({"preemptive_gain": -0.1}, "preemptive_gain must be >= 0, got -0.1"),
    ({"allocation_gain": -1.0}, "allocation_gain must be >= 0, got -1.0"),
])
def test_bad_allocation_parameters_are_refused_in_one_line(params, msg):
    with pytest.raises(BlockParameterError) as err:
        L1Velocity({"saturation_aware": True, **params})
    text = str(err.value)
    assert msg in text and "\n" not in text and text.startswith("L1Velocity: ")
