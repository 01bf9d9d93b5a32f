"""The vehicle's actuator path as it is stepped: limits, disturbance, effectiveness, fault instants.

Signal path of each command (``hsvl1.vehicle``; ``components/HypersonicVehicle/README.md``,
"Equations")::

    Phi_c     -> + d_Phi     -> saturate [Phi_min, Phi_max] -> x Phi effectiveness     -> engine
    delta_e_c -> + d_delta_e -> saturate [-de_max, de_max]  -> x delta_e effectiveness -> elevator

Every limit is checked on both sides (a command beyond it acts exactly as the limit itself, a
command just inside it does not), and every fault's switching instant to the step: the
effectiveness is the one at the step's start ``t_k = k h`` (held over the step), so with
``t_k`` as the master computes it the first degraded step is the first ``k`` with
``t_k >= fault_time``. The actuator inputs are read where the vehicle hands them to the
integrator (:func:`hsvl1.model.rk4_hold`, or its compiled twin with the processes).
"""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest

from hsvl1 import vehicle as vehicle_module
from hsvl1.vehicle import Vehicle

H = 0.01
NOMINAL = Vehicle().nominal
PHI_MIN, PHI_MAX, DE_MAX = NOMINAL.Phi_min, NOMINAL.Phi_max, NOMINAL.de_max


@pytest.fixture
def inputs_seen(monkeypatch):
    """The ``(t, Phi_in, delta_e_in)`` of every step, as handed to the integrator (by the
    Python step, or by its compiled twin to the compiled RK4: hsvl1/kernels.py)."""
    seen: list[tuple[float, float, float]] = []

    def spy(hold):
        def call(x, Phi_in, de_in, c, t, *rest):
            seen.append((t, Phi_in, de_in))
            return hold(x, Phi_in, de_in, c, t, *rest)
        return call

    monkeypatch.setattr(vehicle_module, "rk4_hold", spy(vehicle_module.rk4_hold))
    monkeypatch.setattr(vehicle_module, "rk4_hold_processes",
                        spy(vehicle_module.rk4_hold_processes))
    compiled = vehicle_module._RK4      # what the compiled step of vehicles built now calls
    if compiled is not None:
        def integrator(*args):
            inner = compiled.Integrator(*args)

            def step(x, Phi_in, de_in, t, *rest):
                seen.append((t, Phi_in, de_in))
                return inner.step(x, Phi_in, de_in, t, *rest)
            return SimpleNamespace(step=step)
        monkeypatch.setattr(vehicle_module, "_RK4", SimpleNamespace(Integrator=integrator))
    return seen


def _fresh(**params) -> Vehicle:
    v = Vehicle(params)
    v.initialize([])
    return v


def _states(v: Vehicle, commands, k0: int = 0) -> list[bytes]:
    """Step ``v`` with ``commands[i]`` at ``t = (k0 + i) h``; the state bytes after each step."""
    out = []
    for i, u in enumerate(commands):
        v.do_step((k0 + i) * H, H, list(u))
        out.append(np.array(v.state).tobytes())
    return out


# (channel, limit, command beyond it, command just inside it)
LIMITS = [
    ("Phi", PHI_MIN, PHI_MIN - 0.3, PHI_MIN + 1e-3),
    ("Phi", PHI_MAX, PHI_MAX + 2.0, PHI_MAX - 1e-3),
    ("delta_e", -DE_MAX, -DE_MAX - 0.4, -DE_MAX + 1e-3),
    ("delta_e", DE_MAX, DE_MAX + 0.4, DE_MAX - 1e-3),
]
LIMIT_IDS = ["Phi_min", "Phi_max", "-de_max", "+de_max"]


def _command(v: Vehicle, channel: str, value: float) -> tuple[float, float]:
    trim = (v.trim.Phi, v.trim.delta_e)
    return (value, trim[1]) if channel == "Phi" else (trim[0], value)


@pytest.mark.parametrize("channel,limit,beyond,inside", LIMITS, ids=LIMIT_IDS)
def test_a_command_beyond_a_limit_acts_as_the_limit(channel, limit, beyond, inside,
                                                    inputs_seen):
    """Beyond the limit: the very state of a vehicle commanded at the limit, step by step; just
    inside it: another state (the limit is the declared one, not a wider or missing one)."""
    runs = {}
    for name, value in (("beyond", beyond), ("limit", limit), ("inside", inside)):
        v = _fresh()
        runs[name] = _states(v, [_command(v, channel, value)] * 20)
    assert runs["beyond"] == runs["limit"]
    assert all(a != b for a, b in zip(runs["inside"], runs["limit"], strict=True))
    i = 1 if channel == "Phi" else 2
    applied = {round(s[i], 12) for s in inputs_seen}
    assert applied == {round(limit, 12), round(inside, 12)}


@pytest.mark.parametrize("channel,limit,beyond,inside", LIMITS, ids=LIMIT_IDS)
def test_the_integrator_receives_the_saturated_command(channel, limit, beyond, inside,
                                                      inputs_seen):
    """Commands moving across the limit from step to step: each step's actuator input is that
    step's command clipped (no lag, no other limit), the other channel untouched."""
    v = _fresh()
    values = np.linspace(inside, beyond, 12)
    commands = [_command(v, channel, float(x)) for x in values]
    _states(v, commands)
    lo, hi = (PHI_MIN, PHI_MAX) if channel == "Phi" else (-DE_MAX, DE_MAX)
    i = 1 if channel == "Phi" else 2
    for (t, *applied), u, k in zip(inputs_seen, commands, range(len(commands)), strict=True):
        assert t == k * H
        c = u[0] if channel == "Phi" else u[1]
        assert applied[i - 1] == min(max(c, lo), hi)
        assert applied[2 - i] == (u[1] if channel == "Phi" else u[0])
    assert inputs_seen[-1][i] == limit


@pytest.mark.parametrize("channel,limit,beyond,inside", LIMITS, ids=LIMIT_IDS)
def test_the_disturbance_is_added_before_the_limit(channel, limit, beyond, inside, inputs_seen):
    """Scenario III: ``sat(c + d)``. Far beyond the limit the disturbed command is still the
    limit; inside the range the input is the command plus the disturbance of the step."""
    v = _fresh(input_disturbance=True, seed=4)
    far = limit + 10.0 * (beyond - limit)
    _states(v, [_command(v, channel, far)] * 10)
    i = 1 if channel == "Phi" else 2
    assert {s[i] for s in inputs_seen} == {limit}
    inputs_seen.clear()
    v = _fresh(input_disturbance=True, seed=4)
    mid = 0.5 * (PHI_MIN + PHI_MAX) if channel == "Phi" else 0.0
    commands = [_command(v, channel, mid)] * 10
    _states(v, commands)
    for k, (_t, Phi_in, de_in) in enumerate(inputs_seen):
        d_Phi, d_de = v.processes.disturbances(k)
        assert (d_Phi, d_de) != (0.0, 0.0)
        assert (Phi_in, de_in) == (commands[k][0] + d_Phi, commands[k][1] + d_de)


@pytest.mark.parametrize("channel,limit,beyond,inside", LIMITS, ids=LIMIT_IDS)
def test_the_effectiveness_multiplies_the_saturated_command(channel, limit, beyond, inside,
                                                           inputs_seen):
    """Scenario V from t = 0: the actuator receives the effectiveness times the *saturated*
    command (``components/HypersonicVehicle/README.md``), so a command beyond the limit gives
    effectiveness x limit."""
    v = _fresh(reduced_control=True, Phi_fault_time=0.0, delta_e_fault_time=0.0)
    eff = (v.settings.Phi_effectiveness, v.settings.delta_e_effectiveness)
    _states(v, [_command(v, channel, beyond)] * 5)
    trim = (v.trim.Phi, v.trim.delta_e)
    if channel == "Phi":
        expected = (eff[0] * limit, eff[1] * trim[1])
    else:
        expected = (eff[0] * trim[0], eff[1] * limit)
    assert {s[1:] for s in inputs_seen} == {expected}


def _first_degraded_step(fault_time: float) -> int:
    """The first ``k`` with ``t_k = k h >= fault_time`` (the effectiveness at the step's start)."""
    k = max(0, math.ceil(fault_time / H) - 2)
    while k * H < fault_time:
        k += 1
    return k


def _lockstep(settings: dict, k_from: int, k_to: int, inputs_seen) -> tuple[list, list, list]:
    """A faulted and a healthy vehicle stepped together at ``t_k = k h``, ``k_from <= k < k_to``
    (started from the trim at ``t = t_{k_from}``: the effectiveness depends on ``t_k`` only);
    the actuator inputs of the faulted one and the state bytes of both after each step."""
    faulted, healthy = _fresh(**settings), _fresh(**{**settings, "reduced_control": False})
    u = [faulted.trim.Phi, faulted.trim.delta_e]
    inputs_seen.clear()
    a = _states(faulted, [u] * (k_to - k_from), k_from)
    applied = list(inputs_seen)
    b = _states(healthy, [u] * (k_to - k_from), k_from)
    return applied, a, b


@pytest.mark.parametrize("fault", ["Phi", "delta_e"])
@pytest.mark.parametrize("fault_time", [None, 0.0, 0.01, 0.355, 0.36, 1.2345, 47.0])
def test_each_fault_switches_at_its_step(fault, fault_time, inputs_seen):
    """The faulted channel is healthy up to the step before the first ``t_k >= fault_time`` and
    degraded from that step on, bit for bit against a healthy twin; the other channel is
    healthy throughout (its fault is set far later). ``None``: the default fault time of
    scenario V (120 s for the engine, 200 s for the elevator)."""
    name = f"{fault}_fault_time"
    other = "delta_e_fault_time" if fault == "Phi" else "Phi_fault_time"
    settings = {"reduced_control": True, other: 1e6}
    if fault_time is not None:
        settings[name] = fault_time
    when = Vehicle(settings).settings.__getattribute__(name)
    k_fault = _first_degraded_step(when)
    k_from = max(0, k_fault - 30)
    applied, faulted, healthy = _lockstep(settings, k_from, k_fault + 30, inputs_seen)
    v = Vehicle(settings)
    v.initialize([])
    trim = (v.trim.Phi, v.trim.delta_e)
    eff = v.settings.Phi_effectiveness if fault == "Phi" else v.settings.delta_e_effectiveness
    i = 0 if fault == "Phi" else 1
    for n, (t, *inp) in enumerate(applied):
        k = k_from + n
        assert t == k * H
        assert inp[1 - i] == trim[1 - i], (k, "the other channel stays healthy")
        assert inp[i] == (eff * trim[i] if k >= k_fault else trim[i]), (k, k_fault)
    split = k_fault - k_from
    assert faulted[:split] == healthy[:split]                 # bit for bit before the fault
    assert all(a != b for a, b in zip(faulted[split:], healthy[split:], strict=True))


def test_the_default_fault_instants_are_the_scenario_V_ones():
    """Scenario V's faults (``cosim/study/scenarios.toml``) fall on the grid: the engine's at step
    12000 (t = 120 s), the elevator's at step 20000 (t = 200 s)."""
    s = Vehicle({"reduced_control": True}).settings
    assert (s.Phi_fault_time, s.delta_e_fault_time) == (120.0, 200.0)
    assert (s.Phi_effectiveness, s.delta_e_effectiveness) == (0.8, 0.5)
    assert _first_degraded_step(120.0) == 12000 and _first_degraded_step(200.0) == 20000


def test_the_vehicle_stepped_from_zero_switches_at_the_fault_steps(inputs_seen):
    """One vehicle of scenario V stepped from t = 0 as the master steps it (``t_k = k h``),
    both fault times moved early: the inputs switch exactly at their steps, in order."""
    v = _fresh(reduced_control=True, Phi_fault_time=0.5, delta_e_fault_time=0.87)
    u = [v.trim.Phi, v.trim.delta_e]
    _states(v, [u] * 100)
    phi_eff, de_eff = v.settings.Phi_effectiveness, v.settings.delta_e_effectiveness
    for k, (t, Phi_in, de_in) in enumerate(inputs_seen):
        assert t == k * H
        assert Phi_in == (phi_eff * u[0] if k >= 50 else u[0]), k
        assert de_in == (de_eff * u[1] if k >= 87 else u[1]), k


def test_every_process_on_the_inputs_follow_the_actuator_path(inputs_seen):
    """Scenario VI's processes all on (the time-varying ones run in the compiled kernel where it
    is built): each step's inputs are ``eff(t_k) sat(c_k + d_k)`` of that step's command."""
    v = _fresh(reduced_control=True, Phi_fault_time=0.3, delta_e_fault_time=0.6,
               aero_uncertainty=True, parametric_variation=True, input_disturbance=True, seed=9)
    rng = np.random.default_rng(2)
    commands = [(v.trim.Phi + 0.8 * rng.standard_normal(), v.trim.delta_e + 0.5 *
                 rng.standard_normal()) for _ in range(80)]
    _states(v, commands)
    s = v.settings
    clipped = 0
    seen = zip(inputs_seen, commands, strict=True)
    for k, ((t, Phi_in, de_in), (Phi_c, de_c)) in enumerate(seen):
        d_Phi, d_de = v.processes.disturbances(k)
        e_Phi = s.Phi_effectiveness if k >= 30 else 1.0
        e_de = s.delta_e_effectiveness if k >= 60 else 1.0
        assert t == k * H
        assert Phi_in == e_Phi * min(max(Phi_c + d_Phi, PHI_MIN), PHI_MAX), k
        assert de_in == e_de * min(max(de_c + d_de, -DE_MAX), DE_MAX), k
        clipped += not PHI_MIN <= Phi_c + d_Phi <= PHI_MAX
        clipped += not -DE_MAX <= de_c + d_de <= DE_MAX
    assert clipped > 10                                     # the limits were exercised
