"""RK4 with substeps (docs/spec.md, section 2): order of accuracy and convergence of the default."""

from __future__ import annotations

import math

import numpy as np

from hsvl1.baseline import BaselineController
from hsvl1.integrator import rk4_integrate
from hsvl1.reference import ReferenceGenerator
from hsvl1.vehicle import DEFAULT_SUBSTEPS, Vehicle

H = 0.01


def test_rk4_fourth_order_on_oscillator():
    def f(t, x):
        return [x[1], -x[0]]
    errors = []
    for n in (10, 20):
        x = rk4_integrate(f, 0.0, [1.0, 0.0], 1.0, n)
        errors.append(abs(x[0] - math.cos(1.0)))
    assert 14.0 < errors[0] / errors[1] < 18.0          # 2^4 = 16


def _closed_loop(substeps: int, seconds: float = 10.0) -> np.ndarray:
    """Reference steps at 1 s through the baseline and the vehicle (Gauss-Seidel, 0.01 s)."""
    ref = ReferenceGenerator({"V_step_time": 1.0, "gamma_step1_time": 1.0,
                              "gamma_step2_time": 5.0, "gamma_step3_time": 8.0})
    base = BaselineController()
    veh = Vehicle({"substeps": substeps})
    veh.initialize([])
    ref.initialize([])
    yv = dict(zip(veh.output_names(), veh.outputs(), strict=True))
    yr = dict(zip(ref.output_names(), ref.outputs(), strict=True))

    def feed():
        return [{**yv, **yr, "Phi_a": 0.0, "delta_e_a": 0.0}[n] for n in base.input_names()]

    base.initialize(feed())
    rows = []
    for k in range(int(round(seconds / H))):
        t = k * H
        ref.do_step(t, H, [])
        yr = dict(zip(ref.output_names(), ref.outputs(), strict=True))
        base.do_step(t, H, feed())
        u = dict(zip(base.output_names(), base.outputs(), strict=True))
        veh.do_step(t, H, [u["Phi_c"], u["delta_e_c"]])
        yv = dict(zip(veh.output_names(), veh.outputs(), strict=True))
        rows.append(veh.outputs()[:12])
    return np.array(rows)


def test_default_substeps_converged():
    """Halving the substep changes a 10 s closed-loop trajectory by less than 1e-6 relative."""
    coarse = _closed_loop(DEFAULT_SUBSTEPS)
    fine = _closed_loop(2 * DEFAULT_SUBSTEPS)
    assert np.ptp(coarse[:, 0]) > 1.0                  # the run is excited (V moves)
    scale = np.maximum(np.abs(fine).max(axis=0), 1e-3)
    rel = np.abs(coarse - fine).max(axis=0) / scale
    assert rel.max() < 1e-6, rel
