"""Tests of the L1-norm condition evaluation (seed 3.2.3)."""

import numpy as np
import pytest

from hsvl1.l1_law import ScalarL1Loop, integrator_filter
from hsvl1.l1_norm import G_state_space, evaluate_design, first_order_G_l1_norm, l1_norm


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
        assert r.lam == pytest.approx(r.G_norm_worst * r.L)
        assert r.lam >= r.lam_nominal * 0.999 or r.omega_range[0] > 1.0
        assert np.isfinite(r.lam)
    assert res[0].satisfied
