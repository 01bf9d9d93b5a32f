"""The compiled vehicle kernel is the pure-Python reference, bit for bit.

Under ``HSVL1_PURE_PYTHON=1`` (the reference selected for the whole process) the kernel is still
compared with the reference: the tests call it directly rather than through :func:`rk4_hold`.
"""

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
#: ``HSVL1_PURE_PYTHON=1``: the process runs the reference (hsvl1.model._FORCE_PYTHON).
PURE = model._FORCE_PYTHON


def kernel_processes(processes: ScenarioProcesses):
    """The compiled twin of ``processes.apply``, built directly (``model.compiled_processes``
    gives None when the process runs the reference)."""
    return compiled.Processes(processes, P)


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
    slower (results/performance.md), so its absence is a failure here, not a skip. With
    ``HSVL1_PURE_PYTHON=1`` the built kernel is left unused: :func:`rk4_hold` runs the
    reference."""
    assert model.KERNEL == ("python" if PURE else "compiled")
    calls = []
    monkeypatch.setattr(model, "_compiled_rk4_hold",
                        lambda *a: calls.append(a) or compiled.rk4_hold(*a))
    model.rk4_hold(list(solve_trim(CC.V_init, CC.h_init, CC.gamma_init, P).state), 0.3, 0.2,
                   Coefficients(P), 0.0, 0.01, 2)
    assert len(calls) == (0 if PURE else 1)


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


# -- the scenario processes evaluated in the kernel ------------------------------------

SETTINGS = {
    "II": dict(aero_uncertainty=True),
    "IV": dict(parametric_variation=True),
    "VI": dict(aero_uncertainty=True, parametric_variation=True, reduced_control=True,
               input_disturbance=True),
    "short-correlation": dict(aero_uncertainty=True, aero_corr_time=0.0037,
                              parametric_variation=True, mass_loss_fraction=0.9, T_sim=7.0),
}


def run_processes(x, Phi_in, de_in, c, t, h, substeps, kp):
    return compiled.rk4_hold_processes(x, Phi_in, de_in, c, t, h, substeps, kp,
                                       model._scaled_terms)


@pytest.mark.parametrize("case", sorted(SETTINGS))
@pytest.mark.parametrize("substeps", [1, 2, 3])
def test_compiled_processes_equal_the_python_callback(trim, case, substeps):
    """rk4_hold_processes (factors, mass, inertia, geometry in C) is rk4_hold_python with
    ``apply = ScenarioProcesses.apply``, bit for bit, and draws the same samples."""
    rng = np.random.default_rng(100 + substeps)
    settings = ScenarioSettings(seed=int(rng.integers(0, 1000)), **SETTINGS[case])
    ref_proc, new_proc = ScenarioProcesses(settings), ScenarioProcesses(settings)
    kp = kernel_processes(new_proc)
    for trial in range(150):
        spread = 10.0 ** rng.uniform(-4, -1)
        x = [v * (1.0 + spread * rng.standard_normal()) for v in trim.state]
        # times from 0 (sample boundaries) to late in the run; steps shorter and longer than
        # the correlation time, so stage times fall on both sides of sample boundaries
        t = float(rng.choice([0.0, rng.uniform(0.0, 5.0), rng.uniform(0.0, 700.0),
                              float(rng.integers(0, 600))]))
        h = float(rng.choice([0.01, 10.0 ** rng.uniform(-3, 0.3)]))
        c_ref, c_new = Coefficients(P), Coefficients(P)
        ref_proc.apply(c_ref, t)
        ref = outcome(rk4_hold_python, x, trim.Phi, trim.delta_e, c_ref, t, h, substeps,
                      ref_proc.apply)
        new = outcome(run_processes, x, trim.Phi, trim.delta_e, c_new, t, h, substeps, kp)
        assert new == ref, (case, trial, t, h)
    assert new_proc.get_state() == ref_proc.get_state()  # the same draws, in the same chunks


def test_compiled_processes_raise_like_the_reference(trim):
    """A non-finite stage time fails as ``aero_factors`` does (ValueError / OverflowError)."""
    settings = ScenarioSettings(aero_uncertainty=True, seed=3)
    kp = kernel_processes(ScenarioProcesses(settings))
    ref_proc = ScenarioProcesses(settings)
    for t, h in ((math.nan, 0.01), (math.inf, 0.01), (0.0, math.inf)):
        ref = outcome(rk4_hold_python, list(trim.state), trim.Phi, trim.delta_e, Coefficients(P),
                      t, h, 2, ref_proc.apply)
        new = outcome(run_processes, list(trim.state), trim.Phi, trim.delta_e, Coefficients(P),
                      t, h, 2, kp)
        assert new == ref and new[0] == "raises", (t, h, new)
    with pytest.raises(TypeError, match="Processes instance"):
        run_processes(list(trim.state), trim.Phi, trim.delta_e, Coefficients(P), 0.0, 0.01, 2,
                      None)


def test_compiled_processes_only_when_time_varying_and_compiled(monkeypatch):
    timed = ScenarioProcesses(ScenarioSettings(aero_uncertainty=True))
    assert (model.compiled_processes(timed, P) is None) == PURE
    assert model.compiled_processes(ScenarioProcesses(ScenarioSettings()), P) is None
    assert model.compiled_processes(ScenarioProcesses(ScenarioSettings(
        input_disturbance=True, reduced_control=True)), P) is None
    monkeypatch.setattr(model, "KERNEL", "python")
    assert model.compiled_processes(ScenarioProcesses(ScenarioSettings(
        aero_uncertainty=True)), P) is None


@pytest.mark.parametrize("case", ["II", "IV", "VI"])
def test_vehicle_block_with_compiled_processes_is_the_callback_path(case):
    """The vehicle block over 1500 steps (15 s): outputs identical bit for bit whether its
    processes run in the kernel or through ``apply`` callbacks; a get/set state in between
    (which re-reads the samples) keeps them identical."""
    from hsvl1.vehicle import Vehicle

    params = {k: (1.0 if v is True else v) for k, v in SETTINGS[case].items()}
    params["seed"] = 5
    fast, slow = Vehicle(params), Vehicle(params)
    if PURE:                       # the vehicle runs the reference: give it the kernel's twin
        assert fast._kernel_processes is None
        fast._kernel_processes = kernel_processes(fast.processes)
    assert fast._kernel_processes is not None
    slow._kernel_processes = None
    for v in (fast, slow):
        v.initialize([0.0, 0.0])
    rng = np.random.default_rng(1)
    trim_in = [fast.trim.Phi, fast.trim.delta_e]
    for k in range(1500):
        u = [trim_in[0] * (1 + 0.05 * rng.standard_normal()),
             trim_in[1] * (1 + 0.05 * rng.standard_normal())]
        for v in (fast, slow):
            v.do_step(k * 0.01, 0.01, u)
        assert np.array(fast.outputs()).tobytes() == np.array(slow.outputs()).tobytes(), k
        if k == 700:
            state = fast.get_state()
            fast.set_state(state)
            assert state == slow.get_state()
