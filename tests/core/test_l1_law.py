"""Tests of the shared scalar L1 loop (seed eqs. 17-21)."""

import math

import numpy as np
import pytest
from scipy.linalg import expm

from hsvl1.l1_law import ScalarL1Loop, integrator_filter, second_order_filter

T = 0.01


def plant_step(x, u, sigma, a, b, T=T):
    """Exact ZOH step of x' = a x + b (u + sigma)."""
    e = math.exp(a * T)
    return e * x + (e - 1.0) / a * b * (u + sigma)


def test_constant_matched_uncertainty_exact_after_two_steps():
    A_m, b, sigma = -2.0, 3.0, 0.7
    loop = ScalarL1Loop(A_m, 5.0, 1.0, T, integrator_filter())
    x = 0.0
    est = []
    for _ in range(4):
        u = loop.step(x, 0.0, b)
        est.append(loop.sigma_hat)
        x = plant_step(x, u, sigma, A_m, b)
    assert est[0] == 0.0
    assert est[2] == pytest.approx(sigma, rel=1e-12)
    assert est[3] == pytest.approx(sigma, rel=1e-12)


def test_accumulator_held_at_zero_is_standard_pwc_law():
    A_m, b = -3.0, -1.5
    mod = ScalarL1Loop(A_m, 4.0, 1.0, T, integrator_filter(), use_accumulator=False)
    e = math.exp(A_m * T)
    Phi = (e - 1.0) / A_m * b
    x = 0.0
    rng = np.random.default_rng(1)
    for _ in range(20):
        x_hat = mod.x_hat
        meas = x + 0.01 * rng.standard_normal()
        u = mod.step(meas, 0.1, b)
        assert mod.h_acc == 0.0
        assert mod.sigma_hat == pytest.approx(-e * (x_hat - meas) / Phi, rel=1e-12)
        x = plant_step(x, u, 0.3, -1.0, b)


def test_predictor_discretization_equals_expm():
    A_m, b, om = -1.7, 2.5, 1.3
    loop = ScalarL1Loop(A_m, 3.0, om, T, integrator_filter())
    loop.x_hat = 0.4
    loop.z = [0.2]
    x_hat0, u = 0.4, 0.2
    loop.step(0.1, 0.0, b)
    s = loop.sigma_hat
    M = np.array([[A_m, b], [0.0, 0.0]]) * T
    E = expm(M)
    expected = E[0, 0] * x_hat0 + E[0, 1] * (om * u + s)
    assert loop.x_hat == pytest.approx(expected, rel=1e-13)


@pytest.mark.parametrize("filt", [integrator_filter(), second_order_filter(4.0)])
def test_C0_is_one_and_filter_stable(filt):
    loop = ScalarL1Loop(-1.0, 2.0, 0.8, T, filt)
    assert loop.C0 == pytest.approx(1.0, abs=1e-12)
    assert abs(loop.C_of_s(1e-9)[0] - 1.0) < 1e-6
    assert np.all(np.linalg.eigvals(loop.A_f).real < 0)


def test_kg_gives_unit_dc_gain():
    # Ideal reference system x' = A_m x + b k_g r has unit DC gain (eq. 20, c = 1).
    for A_m, b in ((-2.0, 3.0), (-0.5, -1.4)):
        loop = ScalarL1Loop(A_m, 2.0, 1.0, T, integrator_filter())
        assert -1.0 / A_m * b * loop.k_g(b) == pytest.approx(1.0)


def test_closed_loop_tracking_scalar_plant_with_sigma():
    a, b, sigma = 0.5, 2.0, 3.0          # unstable plant, large constant disturbance
    loop = ScalarL1Loop(-2.0, 20.0, 1.0, T, integrator_filter())
    x = 0.0
    for _ in range(1500):
        u = loop.step(x, 1.0, b)
        x = plant_step(x, u, sigma, a, b)
    assert x == pytest.approx(1.0, abs=1e-6)


def test_second_order_filter_rate_is_derivative_of_output():
    loop = ScalarL1Loop(-1.0, 1.0, 1.0, T, second_order_filter(5.0))
    us, rates = [], []
    x = 0.0
    for _ in range(300):
        u = loop.step(x, 0.1, 0.5)
        us.append(u)
        rates.append(loop.u_rate)
        x = plant_step(x, u, 0.0, -0.1, 0.5)
    us, rates = np.array(us), np.array(rates)
    assert loop.output_rate_exact
    fd = np.gradient(us, T)
    assert np.max(np.abs(fd[5:-5] - rates[5:-5])) < 1e-3 * np.max(np.abs(rates))
    assert rates[0] == 0.0


@pytest.mark.parametrize("args,name", [((0.0, 1, 1, T), "A_m"), ((-1, 0.0, 1, T), "k"),
                                       ((-1, 1, -1.0, T), "omega_0"), ((-1, 1, 1, 0.0), "T_s")])
def test_invalid_parameters(args, name):
    with pytest.raises(ValueError, match=name):
        ScalarL1Loop(*args, integrator_filter())


def test_state_roundtrip():
    import json
    loop = ScalarL1Loop(-1.0, 1.0, 1.0, T, second_order_filter(3.0))
    for i in range(10):
        loop.step(0.01 * i, 0.2, 0.7)
    st = json.loads(json.dumps(loop.get_state()))
    other = ScalarL1Loop(-1.0, 1.0, 1.0, T, second_order_filter(3.0))
    other.set_state(st)
    assert other.step(0.3, 0.2, 0.7) == loop.step(0.3, 0.2, 0.7)
    assert other.get_state() == loop.get_state()
