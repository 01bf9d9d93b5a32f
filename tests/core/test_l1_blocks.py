"""Tests of the three L1 augmenter blocks (seed 3.2, docs/spec.md, section 3)."""

import json
import math

import pytest

from hsvl1 import design
from hsvl1.block import BlockInputError, BlockParameterError
from hsvl1.l1_blocks import L1FlightPath, L1Pitch, L1Velocity, b_flight_path, b_pitch, b_velocity
from hsvl1.linearization import dimensional_derivatives
from hsvl1.parameters import VehicleParameters

T = 0.01
NOM = VehicleParameters.nominal()
V0, H0, A0, PHI0 = 7702.0808, 85000.0, 0.0287, 0.268


def zoh(x, u, sigma, a, b):
    e = math.exp(a * T)
    return e * x + (e - 1.0) / a * b * (u + sigma)


def test_input_gains_match_appendix():
    d = dimensional_derivatives(8000.0, 0.01, A0, 84000.0, PHI0, 0.2, NOM)
    assert b_velocity(A0) == pytest.approx(d.R_Phi, rel=1e-12)
    assert b_flight_path(8000.0, A0, 84000.0, PHI0) == pytest.approx(-d.N_alpha, rel=1e-12)
    assert b_pitch(8000.0, 84000.0) == pytest.approx(d.M_delta_e, rel=1e-12)
    assert b_flight_path(8000.0, A0, 84000.0, PHI0) > 0 and b_pitch(8000.0, 84000.0) < 0


def test_velocity_tracks_with_large_sigma():
    blk = L1Velocity()
    b = b_velocity(A0)
    V = V0
    blk.initialize([V, V0, A0, H0, PHI0])
    for k in range(3000):
        blk.do_step(k * T, T, [V, V0 + 10.0, A0, H0, PHI0])
        Phi_a = blk.outputs()[0]
        V = V0 + zoh(V - V0, Phi_a, 0.2, -0.01, b)        # sigma = 0.2 in Phi units
    assert V == pytest.approx(V0 + 10.0, abs=1e-3)
    assert blk.outputs()[2] == pytest.approx(0.2 - 0.01 * 10.0 / b + 5.0 * 10.0 / b, rel=1e-3)


def test_pitch_tracks_with_large_sigma():
    blk = L1Pitch()
    b = b_pitch(V0, H0)
    q = 0.0
    blk.initialize([q, 0.0, V0, H0])
    for k in range(1500):
        blk.do_step(k * T, T, [q, 0.01, V0, H0])
        q = zoh(q, blk.outputs()[0], 0.1, -0.5, b)         # 0.1 rad elevator-equivalent
    assert q == pytest.approx(0.01, abs=1e-6)


def test_flight_path_tracks_and_qc_is_rate_of_theta_c():
    blk = L1FlightPath()
    b = b_flight_path(V0, A0, H0, PHI0)
    g = 0.0
    blk.initialize([g, 0.0, V0, A0, H0, PHI0])
    th, qc = [], []
    for k in range(6000):
        blk.do_step(k * T, T, [g, 0.005, V0, A0, H0, PHI0])
        theta_c, q_c = blk.outputs()[:2]
        th.append(theta_c)
        qc.append(q_c)
        g = zoh(g, theta_c - (0.0 + A0), 0.05, -0.07, b)   # x' = A x + b(theta_c - theta0 + sigma)
    assert g == pytest.approx(0.005, abs=1e-6)
    assert th[0] == pytest.approx(A0)                       # absolute theta_c = theta0 at start
    # q_c = d theta_c/dt: compare with central differences where the signal is smooth
    fd = [(th[i + 1] - th[i - 1]) / (2 * T) for i in range(200, 400)]
    worst = max(abs(a - c) for a, c in zip(fd, qc[200:400], strict=True))
    assert worst < 1e-3 * max(abs(c) for c in qc)


def test_trimmed_start_has_no_transient():
    blk = L1FlightPath()
    inp = [0.0, 0.0, V0, A0, H0, PHI0]
    blk.initialize(inp)
    for k in range(50):
        blk.do_step(k * T, T, inp)
    theta_c, q_c, g_hat, s = blk.outputs()
    assert theta_c == A0 and q_c == 0.0 and g_hat == 0.0 and s == 0.0


@pytest.mark.parametrize("cls,inp", [(L1Velocity, [V0, V0, A0, H0, PHI0]),
                                     (L1FlightPath, [0.0, 0.0, V0, A0, H0, PHI0]),
                                     (L1Pitch, [0.0, 0.0, V0, H0])])
def test_refusals_leave_state_unchanged(cls, inp):
    blk = cls()
    blk.initialize(inp)
    blk.do_step(0.0, T, inp)
    before = json.dumps(blk.get_state())
    with pytest.raises(BlockInputError, match="T_s"):
        blk.do_step(T, 0.02, inp)
    bad = list(inp)
    bad[0] = math.nan
    with pytest.raises(BlockInputError, match=cls.INPUTS[0].name):
        blk.do_step(T, T, bad)
    assert json.dumps(blk.get_state()) == before
    blk.do_step(T, T * (1 + 1e-12), inp)                   # within tolerance


@pytest.mark.parametrize("cls", [L1Velocity, L1FlightPath, L1Pitch])
@pytest.mark.parametrize("name,value", [("A_m", 0.0), ("A_m", 1.0), ("k", 0.0), ("k", -1.0),
                                        ("omega_0", 0.0), ("T_s", 0.0)])
def test_parameter_refusals(cls, name, value):
    with pytest.raises(BlockParameterError, match=name):
        cls({name: value})


@pytest.mark.parametrize("cls", [L1FlightPath, L1Pitch])
def test_omega_f_refused(cls):
    with pytest.raises(BlockParameterError, match="omega_f"):
        cls({"omega_f": -1.0})


def test_pitch_filter_is_second_order_with_roll_off():
    """D_q(s) = omega_f/(s (s + omega_f)): C(0) = 1 and |C| well below 1 at the bending mode."""
    blk = L1Pitch()
    assert blk.loop.n == 2
    assert blk.parameters["omega_f"] == design.PITCH["omega_f"]
    assert abs(blk.loop.C0 - 1.0) < 1e-12
    # proportional path C/(1-C) = omega k D(s): rolls off above omega_f (first bending mode 21
    # rad/s)
    s = 21.0j
    C = blk.loop.C_of_s(s)[0]
    assert abs(C / (1.0 - C)) < 0.5 * blk.parameters["k"]


def test_interface_names_and_dependencies():
    assert L1Velocity.MODEL_NAME == "L1Velocity"
    assert L1FlightPath.output_names() == ("theta_c", "q_c", "gamma_hat", "sigma_hat")
    # delta_e_c: saturation-aware law
    assert L1Pitch.input_names() == ("q", "q_c", "V", "h", "delta_e_c")
    for cls in (L1Velocity, L1FlightPath, L1Pitch):
        names = set(cls.input_names())
        for v in cls.OUTPUTS:
            assert set(v.depends_on) <= names
        for p in cls.PARAMETERS:
            assert p.unit and p.description
        assert {"A_m", "k", "omega_0", "T_s"} <= {p.name for p in cls.PARAMETERS}


def test_state_roundtrip_bit_identical():
    a, b = L1FlightPath(), L1FlightPath()
    inp = [0.0, 0.001, V0, A0, H0, PHI0]
    a.initialize(inp)
    for k in range(20):
        a.do_step(k * T, T, inp)
    b.set_state(json.loads(json.dumps(a.get_state())))
    a.do_step(20 * T, T, inp)
    b.do_step(20 * T, T, inp)
    assert a.outputs() == b.outputs()


def test_out_of_envelope_inputs_refused_not_crashing():
    """V = 0 (a host whose connectors start at 0) or an absurd altitude: refused, naming inputs."""
    import pytest as _pytest

    from hsvl1.block import BlockInputError as _E
    from hsvl1.l1_blocks import L1FlightPath as _FP
    from hsvl1.l1_blocks import L1Pitch as _P

    fp = _FP()
    fp.initialize([0.0] * len(fp.INPUTS))
    with _pytest.raises(_E, match="V=0.0"):
        fp.do_step(0.0, 0.01, [0.0] * len(fp.INPUTS))
    from hsvl1.l1_blocks import L1Velocity as _V
    v = _V()
    v.initialize([0.0] * len(v.INPUTS))
    with _pytest.raises(_E, match="V=0.0"):              # all-zero first step of a naive host
        v.do_step(0.0, 0.01, [0.0] * len(v.INPUTS))
    assert v.y0 is None                                  # nothing latched
    p = _P()
    p.initialize([0.0, 0.0, 7702.0, 85000.0])
    with _pytest.raises(_E, match=r"h=-1000000000\.0"):
        p.do_step(0.0, 0.01, [0.0, 0.0, 7702.0, -1e9])
