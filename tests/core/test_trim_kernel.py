"""The compiled trim residual (hsvl1._rk4_kernel.TrimResidual) is the Python residual bit for bit.

Same values on random conditions, coefficients (scenario factors) and trim variables near and far
from the trim, the same exception type and message where the reference raises (an overflowing
power or density, an infinite angle), and so the same trims from :func:`hsvl1.trim.solve_trim`.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from hsvl1 import model, trim
from hsvl1.model import Coefficients
from hsvl1.parameters import VehicleParameters

pytestmark = pytest.mark.skipif(trim._RK4 is None, reason="the compiled kernels are not built")


def python_residual(V, h, gamma, c):
    saved = model.KERNEL
    model.KERNEL = "python"
    try:
        return trim.trim_residual(V, h, gamma, c)
    finally:
        model.KERNEL = saved


def coefficients(rng: np.random.Generator) -> Coefficients:
    c = Coefficients(VehicleParameters.nominal())
    f = rng.uniform(0.7, 1.3, size=10)
    c.scale(eps_CL_a=f[0], eps_CL_de=f[1], eps_CD_a=f[2], eps_CM_a=f[3], eps_ce=f[4],
            mass_factor=f[5], inertia_factor=f[6], eps_S=f[7], eps_cbar=f[8], eps_zT=f[9])
    return c


def outcome(fn, z):
    try:
        return ("value", np.asarray(fn(z)).tobytes())
    except Exception as exc:  # the exception itself is what is compared
        return (type(exc).__name__, str(exc))


def test_the_residual_is_the_reference_on_random_points():
    rng = np.random.default_rng(20261224)
    for _ in range(300):
        c = coefficients(rng)
        V, h, gamma = rng.uniform(6000, 12000), rng.uniform(70000, 100000), rng.uniform(-.05, .05)
        fast = trim._RK4.TrimResidual(V, h, gamma, c)
        ref = python_residual(V, h, gamma, c)
        for scale in (0.01, 0.3, 3.0):
            z = (rng.normal(0.03, scale), rng.normal(0.3, 10 * scale), rng.normal(0.2, scale))
            assert outcome(fast, z) == outcome(ref, z)


@pytest.mark.parametrize("z", [(1e120, 0.3, 0.2), (math.inf, 0.3, 0.2), (math.nan, 0.3, 0.2),
                               (0.03, math.inf, 0.2), (0.03, 0.3, -math.inf), (0.0, 0.0, 0.0),
                               (1.0, 1.0, 1.0), (-1.0, -1e300, 1e300)])
def test_edge_points_give_the_same_value_or_exception(z):
    c = Coefficients(VehicleParameters.nominal())
    for V, h in ((7846.4, 85000.0), (1e160, 85000.0), (7846.4, -1e6)):
        fast = trim._RK4.TrimResidual(V, h, 0.0, c)
        assert outcome(fast, z) == outcome(python_residual(V, h, 0.0, c), z)


def test_solve_trim_gives_the_same_trim(monkeypatch):
    monkeypatch.setattr(trim.solver_cache, "cached", lambda kind, key, shape, solve, accept:
                        solve())                       # always solve, never read the cache
    rng = np.random.default_rng(7)
    for _ in range(5):
        c = coefficients(rng)
        V, h, gamma = rng.uniform(7000, 9000), rng.uniform(80000, 90000), 0.0
        fast = trim.solve_trim(V, h, gamma, c)
        monkeypatch.setattr(model, "KERNEL", "python")
        ref = trim.solve_trim(V, h, gamma, c)
        monkeypatch.setattr(model, "KERNEL", "compiled")
        assert fast == ref
