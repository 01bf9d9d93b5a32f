"""The compiled vehicle kernel is the pure-Python reference, bit for bit (issue 6)."""

from __future__ import annotations

import math
from dataclasses import fields

import numpy as np
import pytest

from hsvl1 import model
from hsvl1.model import Coefficients, rk4_hold_python
from hsvl1.parameters import CruiseCondition, VehicleParameters
from hsvl1.scenario_processes import ScenarioProcesses, ScenarioSettings
from hsvl1.trim import solve_trim

P = VehicleParameters.nominal()
CC = CruiseCondition()

compiled = pytest.importorskip("hsvl1._rk4_kernel", reason="compiled kernel not built")


@pytest.fixture(scope="module")
def trim():
    return solve_trim(CC.V_init, CC.h_init, CC.gamma_init, P)


def run_compiled(x, Phi_in, de_in, c, t, h, substeps, apply=None):
    return compiled.rk4_hold(x, Phi_in, de_in, c, t, h, substeps, apply, model._scaled_terms)


def coefficient_bytes(c: Coefficients) -> bytes:
    return np.array([getattr(c, f.name) for f in fields(VehicleParameters)]).tobytes()


def outcome(fn, *args):
    """``("ok", bytes of the result)`` or ``("raises", exception type)``."""
    try:
        return "ok", np.array(fn(*args)).tobytes()
    except (ArithmeticError, ValueError) as exc:
        return "raises", type(exc)


def test_the_build_compiles_the_kernel_and_rk4_hold_uses_it(monkeypatch):
    """``make`` builds the extension in place; a build that silently lost it would run ~8x
    slower (results/performance.md), so its absence is a failure here, not a skip."""
    assert model.KERNEL == "compiled"
    calls = []
    monkeypatch.setattr(model, "_compiled_rk4_hold",
                        lambda *a: calls.append(a) or compiled.rk4_hold(*a))
    model.rk4_hold(list(solve_trim(CC.V_init, CC.h_init, CC.gamma_init, P).state), 0.3, 0.2,
                   Coefficients(P), 0.0, 0.01, 2)
    assert len(calls) == 1


@pytest.mark.parametrize("time_varying", [False, True])
@pytest.mark.parametrize("substeps", [1, 2, 5])
def test_compiled_equals_reference_on_random_states(trim, time_varying, substeps):
    rng = np.random.default_rng(11 + substeps)
    proc = ScenarioProcesses(ScenarioSettings(aero_uncertainty=True, parametric_variation=True,
                                              reduced_control=True, seed=7))
    for trial in range(200):
        spread = 10.0 ** rng.uniform(-4, 0)
        x = [v * (1.0 + spread * rng.standard_normal()) + spread * rng.standard_normal()
             for v in trim.state]
        Phi_in = trim.Phi * (1.0 + rng.standard_normal())
        de_in = trim.delta_e * (1.0 + rng.standard_normal())
        t, h = rng.uniform(0.0, 300.0), 10.0 ** rng.uniform(-3, -1)
        c_ref, c_new = Coefficients(P), Coefficients(P)
        proc.apply(c_ref, t)
        proc.apply(c_new, t)
        apply = proc.apply if time_varying else None
        ref = outcome(rk4_hold_python, x, Phi_in, de_in, c_ref, t, h, substeps, apply)
        new = outcome(run_compiled, x, Phi_in, de_in, c_new, t, h, substeps, apply)
        assert new == ref, (trial, x)
        assert coefficient_bytes(c_new) == coefficient_bytes(c_ref)  # left rescaled alike


@pytest.mark.parametrize("change, expected", [
    ({0: 0.0}, ZeroDivisionError),             # V = 0: gamma_dot divides by V
    ({1: math.inf}, ValueError),               # sin(inf)
    ({4: -1e9}, OverflowError),                # exp of a huge density exponent
    ({2: 1e110}, OverflowError),               # alpha ** 3 overflows
    ({2: -1e110}, OverflowError),
    ({2: 1e-105, 1: 0.0}, None),               # alpha ** 3 subnormal: no error
    ({2: -1e-105, 1: 0.0}, None),
    ({2: 0.0, 1: 0.0}, None),                  # alpha = 0
    ({2: -0.0, 1: 0.0}, None),                 # alpha = -0.0: the sign of zero is kept
    ({0: math.nan}, None),                     # NaN propagates without an exception
    ({2: math.inf, 1: 0.0}, ValueError),       # alpha = inf: inf ** n, then cos(inf)
])
def test_compiled_raises_and_propagates_like_the_reference(trim, change, expected):
    x = list(trim.state)
    for i, v in change.items():
        x[i] = v
    ref = outcome(rk4_hold_python, x, trim.Phi, trim.delta_e, Coefficients(P), 0.0, 0.01, 2)
    new = outcome(run_compiled, x, trim.Phi, trim.delta_e, Coefficients(P), 0.0, 0.01, 2)
    assert new == ref
    assert new[0] == ("ok" if expected is None else "raises")
    if expected is not None:
        assert new[1] is expected


def test_compiled_rejects_a_state_of_the_wrong_length(trim):
    with pytest.raises(ValueError, match="12 entries"):
        run_compiled(list(trim.state)[:11], trim.Phi, trim.delta_e, Coefficients(P), 0.0,
                     0.01, 2)
    with pytest.raises(ValueError):
        rk4_hold_python(list(trim.state)[:11], trim.Phi, trim.delta_e, Coefficients(P), 0.0,
                        0.01, 2)
