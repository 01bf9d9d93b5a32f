"""Each block's compiled kernel is its Python reference, bit for bit (hsvl1/kernels.py).

Two twins of every block are built, one with its compiled kernel, one without (the Python
reference), and stepped side by side on the same random input rows, every mode of every block:
after each step the outputs and the whole ``get_state()`` must be equal bit for bit (compared via
``repr``, which is exact for floats, ``-0.0`` included), and a step the reference refuses (a
non-finite input, a wrong step, an airspeed ``<= 0``, an unusable input gain, an overflowing
density) must be refused by both with the same exception and message, the state left alike.
Under ``HSVL1_PURE_PYTHON=1`` the kernels are still compared: the twins are built with
:data:`hsvl1.kernels.ENABLED` set for each.
"""

from __future__ import annotations

import math
import random
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any

import pytest

from hsvl1 import baseline, delay, kernels, l1_blocks, model, reference, vehicle
from hsvl1.baseline import BaselineController
from hsvl1.delay import TransportDelay
from hsvl1.l1_blocks import L1FlightPath, L1Pitch, L1Velocity
from hsvl1.reference import ReferenceGenerator
from hsvl1.vehicle import Vehicle

T = 0.01
V0, H0, A0, PHI0, DE0 = 7702.0808, 85000.0, 0.0287, 0.268, 0.2189
MODULES = {"_baseline_kernel": baseline, "_l1_kernel": l1_blocks, "_reference_kernel": reference,
           "_delay_kernel": delay, "_processes_kernel": vehicle}


@contextmanager
def kernels_enabled(flag: bool) -> Iterator[None]:
    """Blocks built inside use their compiled kernels (``True``) or the reference only."""
    old = kernels.ENABLED
    kernels.ENABLED = flag
    try:
        yield
    finally:
        kernels.ENABLED = old


def twins(factory: Callable[[], Any]) -> tuple[Any, Any]:
    """``(compiled, reference)`` built by ``factory``; the first must have its kernel."""
    with kernels_enabled(True):
        fast = factory()
    with kernels_enabled(False):
        ref = factory()
    assert fast._kernel is not None, "the block was built without its compiled kernel"
    assert ref._kernel is None
    return fast, ref


def outcome(block: Any, t: float, h: float, inputs: list[float]) -> tuple[str, str]:
    try:
        block.do_step(t, h, inputs)
    except Exception as exc:                       # compared by type and message
        return "raises", f"{type(exc).__name__}: {exc}"
    return "ok", repr(block.outputs())


def step_both(fast: Any, ref: Any, t: float, h: float, inputs: list[float]) -> str:
    a = outcome(fast, t, h, list(inputs))
    b = outcome(ref, t, h, list(inputs))
    assert a == b, (t, inputs)
    assert repr(fast.get_state()) == repr(ref.get_state()), (t, inputs)
    assert repr(fast.outputs()) == repr(ref.outputs())
    return a[0]


@pytest.mark.parametrize("module", sorted(MODULES))
def test_every_kernel_is_built_and_used(module):
    """``make`` builds every kernel in place; a build that lost one would silently run its block
    several times slower (results/performance.md), so its absence is a failure, not a skip."""
    assert kernels.load(module) is not None, f"hsvl1.{module} is not built"
    assert MODULES[module]._KERNEL is not None


# -- baseline ------------------------------------------------------------------------------------

def baseline_row(rng: random.Random) -> list[float]:
    return [V0 + rng.uniform(-900, 900), rng.uniform(-0.05, 0.05), A0 + rng.uniform(-0.05, 0.05),
            rng.uniform(-0.05, 0.05), V0 + rng.uniform(-900, 900), rng.uniform(-0.02, 0.02),
            rng.uniform(-0.3, 0.3), rng.uniform(-0.3, 0.3)]


def spoil(rng: random.Random, row: list[float], v_index: int) -> tuple[float, list[float]]:
    """A step size and a row the reference may refuse (about one step in five)."""
    h = T
    kind = rng.randrange(12)
    row = list(row)
    if kind == 0:
        row[rng.randrange(len(row))] = rng.choice([math.nan, math.inf, -math.inf])
    elif kind == 1:
        h = rng.choice([0.0, -T, math.nan, 2 * T, T * (1 + 1e-6)])
    elif kind == 2:
        row[v_index] = rng.choice([0.0, -0.0, -1.0])
    return h, row


def test_baseline_kernel_is_the_reference():
    fast, ref = twins(BaselineController)
    rng = random.Random(1)
    row = baseline_row(rng)
    fast.initialize(row)
    ref.initialize(row)
    counts = {"ok": 0, "raises": 0}
    for k in range(2000):
        h, row = spoil(rng, baseline_row(rng), 0)
        counts[step_both(fast, ref, k * T, h, row)] += 1
    step_both(fast, ref, 0.0, T, baseline_row(rng)[:7])       # a short row: the reference decides
    step_both(fast, ref, 0.0, T, [int(v) for v in baseline_row(rng)])   # integers: likewise
    assert counts["ok"] > 1000 and counts["raises"] > 100


# -- the three L1 augmenters, every mode ---------------------------------------------------------

def l1_row(rng: random.Random, cls: type) -> list[float]:
    """A row near the trim; the commands often beyond their limits (deficits, allocation)."""
    V = V0 + rng.uniform(-300, 900)
    h = H0 + rng.uniform(-2000, 2000)
    Phi_c = rng.uniform(-0.3, 1.5)
    de_c = rng.uniform(-0.7, 0.7)
    if cls is L1Velocity:
        return [V, V + rng.uniform(-50, 50), A0 + rng.uniform(-0.05, 0.05), h,
                PHI0 + rng.uniform(-0.2, 0.2), Phi_c, de_c]
    if cls is L1FlightPath:
        q_h = 0.0 if rng.random() < 0.3 else rng.uniform(-0.01, 0.01)
        return [rng.uniform(-0.02, 0.02), rng.uniform(-0.02, 0.02), V,
                A0 + rng.uniform(-0.05, 0.05), h, PHI0 + rng.uniform(-0.2, 0.2), q_h]
    return [rng.uniform(-0.02, 0.02), rng.uniform(-0.02, 0.02), V, h, de_c]


L1_MODES = [
    {},
    {"accumulator": False},
    {"saturation_aware": True},
    {"saturation_aware": True, "hedge_reference": False},
    {"saturation_aware": True, "accumulator": False},
]
VELOCITY_MODES = [
    {"saturation_aware": True, "hedge_reference": False, "allocation_gain": 0.5,
     "allocation_onset": 0.81, "preemptive_gain": 0.25},          # augmented-sat
    {"saturation_aware": True, "allocation_gain": 0.0},
    {"saturation_aware": True, "allocation_gain": 0.0, "preemptive_gain": 0.5},
    {"saturation_aware": True, "allocation_onset": 1.0, "preemptive_gain": 1.0},
]
CASES = ([(cls, mode) for cls in (L1Velocity, L1FlightPath, L1Pitch) for mode in L1_MODES]
         + [(L1Velocity, mode) for mode in VELOCITY_MODES])
CASE_IDS = [f"{c.__name__}-{'-'.join(f'{k}={v}' for k, v in m.items()) or 'paper'}"
            for c, m in CASES]


@pytest.mark.parametrize(("cls", "mode"), CASES, ids=CASE_IDS)
def test_l1_kernel_is_the_reference(cls, mode):
    fast, ref = twins(lambda: cls(mode))
    rng = random.Random(hash((cls.__name__, tuple(sorted(mode.items())))) & 0xFFFF)
    first = l1_row(rng, cls)
    fast.initialize(first)
    ref.initialize(first)
    v_index = 0 if cls is L1Velocity else 2
    counts = {"ok": 0, "raises": 0}
    for k in range(1500):
        h, row = spoil(rng, l1_row(rng, cls), v_index)
        counts[step_both(fast, ref, k * T, h, row)] += 1
        if k == 700:                             # state restored from the reference, then on
            fast.set_state(ref.get_state())
    assert counts["ok"] > 900 and counts["raises"] > 100
    if mode.get("saturation_aware"):
        assert fast.hedge.Phi_prev is not None and fast.hedge.x_h != 0.0   # the hedge was exercised


@pytest.mark.parametrize("cls", [L1Velocity, L1FlightPath, L1Pitch])
def test_l1_kernel_leaves_unusual_steps_to_the_reference(cls):
    """An overflowing density (``h`` far below sea level), an input gain that is not usable, a
    row without the deficit inputs: refused or computed as the reference does."""
    mode = {"saturation_aware": True, "preemptive_gain": 0.25} if cls is L1Velocity else {}
    fast, ref = twins(lambda: cls(mode))
    rng = random.Random(7)
    row = l1_row(rng, cls)
    fast.initialize(row)
    ref.initialize(row)
    ih = {L1Velocity: 3, L1FlightPath: 4, L1Pitch: 3}[cls]
    for k in range(40):
        row = l1_row(rng, cls)
        if k % 4 == 1:
            row[ih] = -1e9                       # exp overflows: OverflowError / b not usable
        elif k % 4 == 2 and cls is not L1Velocity:
            row[2] = 1e-320                      # V > 0 but qbar = 0: b(t) = 0, refused
        elif k % 4 == 3 and cls is L1Velocity:
            row[0] = 1e200                       # V ** 2 overflows in the allocation
        step_both(fast, ref, k * T, T, row)
    short = l1_row(rng, cls)[:-1]                # the paper's law needs no deficit input
    plain_fast, plain_ref = twins(lambda: cls())
    plain_fast.initialize(short)
    plain_ref.initialize(short)
    for k in range(5):
        step_both(plain_fast, plain_ref, k * T, T, l1_row(rng, cls)[:-1])


# -- reference generator -------------------------------------------------------------------------

@pytest.mark.parametrize("params", [{}, {"V_step_time": 0.05, "gamma_step1_time": 0.0,
                                         "gamma_step2_time": 0.1, "gamma_step3_time": 0.1,
                                         "V_step": -300.0, "gamma_step2": -0.0}])
def test_reference_kernel_is_the_reference(params):
    fast, ref = twins(lambda: ReferenceGenerator(params))
    fast.initialize()
    ref.initialize()
    rng = random.Random(3)
    for k in range(20000):                       # over the four steps of the schedule (200 s)
        h = T
        if rng.random() < 0.01:
            h = rng.choice([T * (1 + 5e-10), T * (1 - 5e-10), 2 * T, math.nan])
        t = k * T if rng.random() > 0.001 else math.inf
        step_both(fast, ref, t, h, [])


# -- transport delay -----------------------------------------------------------------------------

@pytest.mark.parametrize("delay_s", [0.0, 0.01, 0.07])
def test_delay_kernel_is_the_reference(delay_s):
    fast, ref = twins(lambda: TransportDelay({"delay": delay_s}))
    rng = random.Random(4)
    first = [PHI0, DE0]
    fast.initialize(first)
    ref.initialize(first)
    for k in range(500):
        row = [rng.uniform(-0.5, 1.5), rng.uniform(-0.6, 0.6)]
        h = T
        if rng.random() < 0.05:
            row[rng.randrange(2)] = math.nan
        if rng.random() < 0.02:
            h = 2 * T
        if rng.random() < 0.02:
            row = row + [1.0]                    # another row length: the reference decides
        step_both(fast, ref, k * T, h, row)


# -- the vehicle's scenario processes around its RK4 ---------------------------------------------

SCENARIOS = {
    "I": {},
    "II": {"aero_uncertainty": True},
    "III": {"input_disturbance": True},
    "IV": {"parametric_variation": True},
    "V": {"reduced_control": True, "Phi_fault_time": 0.5, "delta_e_fault_time": 1.0},
    "VI": {"aero_uncertainty": True, "input_disturbance": True, "parametric_variation": True,
           "reduced_control": True, "Phi_fault_time": 0.5, "delta_e_fault_time": 1.0, "seed": 5},
}


@pytest.fixture
def compiled_rk4():
    """The RK4 kernel in force for the vehicle twins (the processes kernel rides on it)."""
    if model.KERNEL != "compiled":
        pytest.skip("the vehicle's RK4 runs its reference in this process (HSVL1_PURE_PYTHON)")


@pytest.mark.parametrize("scenario", sorted(SCENARIOS))
def test_vehicle_step_kernel_is_the_reference(scenario, compiled_rk4):
    fast, ref = twins(lambda: Vehicle(SCENARIOS[scenario]))
    fast.initialize()
    ref.initialize()
    rng = random.Random(6)
    for k in range(300):
        row = [PHI0 + rng.uniform(-0.5, 1.2), DE0 + rng.uniform(-0.6, 0.6)]
        h = T
        if rng.random() < 0.03:
            row[rng.randrange(2)] = math.inf
        if rng.random() < 0.02:
            h = rng.choice([0.0, -T, math.nan])
        step_both(fast, ref, k * T, h, row)
    step_both(fast, ref, -0.5, T, [PHI0, DE0])   # a negative step index: the reference decides


def test_vehicle_step_kernel_reads_the_disturbances_across_draws_and_restored_states(
        compiled_rk4):
    """Past several chunks of the lazily drawn disturbance sequence (its buffer grows and is
    replaced), and after both twins are given the state of a vehicle of another seed (other
    samples, a shorter sequence, a new buffer), the compiled disturbance read is the
    reference's, bit for bit."""
    fast, ref = twins(lambda: Vehicle(SCENARIOS["VI"]))
    other = Vehicle({**SCENARIOS["VI"], "seed": 6})
    for block in (fast, ref, other):
        block.initialize()
    rng = random.Random(11)
    rows = [[PHI0 + rng.uniform(-0.05, 0.05), DE0 + rng.uniform(-0.01, 0.01)]
            for _ in range(1300)]
    for k in range(600):
        other.do_step(k * T, T, list(rows[k]))
    for k in range(1300):
        step_both(fast, ref, k * T, T, rows[k])
    assert len(fast.processes._dist) > 1024     # three chunks drawn, the buffer grown twice
    fast.set_state(other.get_state())
    ref.set_state(other.get_state())
    for k in range(600, 1300):
        step_both(fast, ref, k * T, T, rows[k])


def test_vehicle_step_kernel_leaves_a_diverging_step_to_the_reference(compiled_rk4):
    """A command that makes the RK4 leave the floating-point range: both refuse alike."""
    fast, ref = twins(lambda: Vehicle({"substeps": 1}))
    fast.initialize()
    ref.initialize()
    fast.state[0] = ref.state[0] = 1e200         # an absurd airspeed: the dynamics overflow
    assert step_both(fast, ref, 0.0, T, [PHI0, DE0]) == "raises"


@pytest.mark.parametrize("scenario", ["I", "VI"])
def test_the_vehicle_integrator_is_the_reference_rk4(scenario):
    """``_rk4_kernel.Integrator`` (the vehicle's constants read once) is
    :func:`hsvl1.model.rk4_hold_python` bit for bit, exceptions included, on random states."""
    from hsvl1.parameters import VehicleParameters
    from hsvl1.scenario_processes import ScenarioProcesses, ScenarioSettings

    rk4 = kernels.load("_rk4_kernel")
    assert rk4 is not None
    nominal = VehicleParameters.nominal()
    settings = {k: v for k, v in SCENARIOS[scenario].items()
                if k not in ("Phi_fault_time", "delta_e_fault_time", "reduced_control",
                             "input_disturbance")}
    processes = ScenarioProcesses(ScenarioSettings(**settings))
    ref_c, fast_c = model.Coefficients(nominal), model.Coefficients(nominal)
    compiled = rk4.Processes(processes, nominal) if processes.time_varying else None
    integrator = rk4.Integrator(fast_c, model._scaled_terms, compiled)
    apply = processes.apply if processes.time_varying else None
    trim = Vehicle()
    trim.initialize()
    rng = random.Random(8)
    for k in range(300):
        x = [v * (1.0 + rng.uniform(-0.02, 0.02)) for v in trim.state]
        if k % 50 == 7:
            x[0] = 1e200                         # the dynamics overflow: both raise alike
        Phi, de = rng.uniform(0.0, 1.2), rng.uniform(-0.5, 0.5)
        args = (Phi, de)
        try:
            want = repr(model.rk4_hold_python(x, *args, ref_c, k * T, T, 2, apply))
        except (ArithmeticError, ValueError) as exc:
            want = type(exc).__name__
        try:
            got = repr(integrator.step(x, *args, k * T, T, 2))
        except (ArithmeticError, ValueError) as exc:
            got = type(exc).__name__
        assert got == want, k
