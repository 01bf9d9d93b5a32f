"""Tests of the L1-norm condition evaluation (seed 3.2.3)."""

import numpy as np
import pytest
from scipy.linalg import expm

from hsvl1 import design
from hsvl1.l1_law import ScalarL1Loop, integrator_filter, second_order_filter
from hsvl1.l1_norm import G_state_space, evaluate_design, first_order_G_l1_norm, l1_norm


def _l1_norm_by_matrix_exponential(A, B, C) -> float:
    """Independent ``int |C e^{At} B| dt``: exact stepping with ``e^{A dt}``, composite Simpson.

    Not the code path of :func:`hsvl1.l1_norm.l1_norm` (which uses ``scipy.signal.impulse`` and the
    trapezoid rule on its own grid): the step follows the fastest eigenvalue, the horizon (60
    slowest time constants) the slowest, and the response must have decayed below 1e-12 of its
    peak.
    """
    A = np.atleast_2d(np.asarray(A, float))
    x = np.asarray(B, float).reshape(-1)
    c = np.asarray(C, float).reshape(-1)
    eig = np.linalg.eigvals(A)
    slowest = float(np.min(-eig.real))
    dt = 0.01 / float(np.max(np.abs(eig)))                  # 100 points per fastest time constant
    step = expm(A * dt)
    n = int(np.ceil(60.0 / slowest / dt / 2.0)) * 2          # even number of intervals
    g = np.empty(n + 1)
    for i in range(n + 1):
        g[i] = c @ x
        x = step @ x
    assert abs(g[-1]) < 1e-12 * np.max(np.abs(g))
    w = np.ones(n + 1)
    w[1:-1:2], w[2:-1:2] = 4.0, 2.0
    return float(dt / 3.0 * np.sum(w * np.abs(g)))


_LOOPS = {
    "velocity": (design.VELOCITY, lambda p: integrator_filter()),
    "flight path": (design.FLIGHT_PATH, lambda p: second_order_filter(p["omega_f"])),
    "pitch rate": (design.PITCH, lambda p: second_order_filter(p["omega_f"])),
}


@pytest.mark.parametrize("A_m,wc,b", [(-2.0, 5.0, 3.0), (-1.0, 1.0, -2.0), (-5.0, 12.0, 24.7)])
def test_numerical_l1_norm_matches_analytic_first_order(A_m, wc, b):
    loop = ScalarL1Loop(A_m, wc, 1.0, 0.01, integrator_filter())
    num = l1_norm(*G_state_space(loop, b, 1.0))
    assert num == pytest.approx(first_order_G_l1_norm(A_m, wc, b), rel=1e-4)


def test_l1_norm_of_first_order_lag_is_dc_gain():
    assert l1_norm(np.array([[-3.0]]), np.array([1.0]), np.array([6.0])) == pytest.approx(
        2.0, rel=1e-5)


def test_evaluate_design_reports_three_loops():
    res = evaluate_design()
    assert [r.name for r in res] == ["velocity", "flight path", "pitch rate"]
    for r in res:
        assert r.lam >= r.lam_nominal * 0.999 or r.omega_range[0] > 1.0
        assert np.isfinite(r.lam)
    assert res[0].satisfied


@pytest.fixture(scope="module")
def design_checks():
    return evaluate_design()


@pytest.mark.parametrize("index", [0, 1, 2])
def test_evaluate_design_norms_agree_with_an_independent_computation(design_checks, index):
    """lambda = ||G||_L1 L (seed 3.2.3) recomputed from the design numbers by another method."""
    r = design_checks[index]
    params, make_filter = _LOOPS[r.name]
    loop = ScalarL1Loop(params["A_m"], params["k"], params["omega_0"], design.T_S,
                        make_filter(params))
    L = max(abs(a - params["A_m"]) for a in r.a_range) / abs(r.b_nominal)
    norm_at = {om: _l1_norm_by_matrix_exponential(*G_state_space(loop, r.b_nominal, om))
               for om in (r.omega_range[0], r.omega_worst, r.omega_range[1], params["omega_0"])}
    assert r.L == pytest.approx(L, rel=1e-12)
    assert r.G_norm_worst == pytest.approx(norm_at[r.omega_worst], rel=2e-3)
    assert r.lam == pytest.approx(norm_at[r.omega_worst] * L, rel=2e-3)
    assert r.lam_nominal == pytest.approx(norm_at[params["omega_0"]] * L, rel=2e-3)
    # the worst case really is the largest norm over the input-gain range (ends included)
    assert r.G_norm_worst >= max(norm_at[r.omega_range[0]], norm_at[r.omega_range[1]]) * (1 - 2e-3)
