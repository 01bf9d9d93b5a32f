"""The direct engine's compiled loop (cosim/engine/_direct_loop.pyx) is its Python loop, bit
for bit.

Every scenario (I-VI) and every controller configuration of ``cosim/study/scenarios.toml``, both
schemes, scenario VI with several seeds, through the direct engine twice with the same compiled
kernels: in the compiled loop and in the Python loop of :func:`cosim.engine.schedule.run_loop`;
the logged time series must be the same bytes, the status, message and progress calls the same.
The short runs move the schedule into 30 s (the reference steps at 4, 10, 16 s, the faults of V
and VI at 8 and 14 s, as tests/cosim/test_kernels_bit_identity.py does); a few runs go the full
300 s, lost runs among them. Runs that leave the compiled loop mid-step (a diverging vehicle whose
RK4 overflows, a controller refusing a non-physical airspeed) end as the Python loop ends them.
A system with a unit without a compiled kernel runs the Python loop and says so once.
"""

from __future__ import annotations

import dataclasses
import logging
import multiprocessing
import sys

import numpy as np
import pytest
from dummy_system import DUMMY_BLOCKS

from cosim.common.types import Envelope, RunResult, RunSpec
from cosim.engine import direct
from cosim.study import api
from cosim.study.scenarios import load_scenarios
from hsvl1 import kernels, model

pytestmark = pytest.mark.skipif(model._compiled_rk4_hold is None,
                                reason="the compiled kernels are not built")

SCHEDULE = {"ReferenceGenerator.V_step_time": 4.0, "ReferenceGenerator.gamma_step1_time": 4.0,
            "ReferenceGenerator.gamma_step2_time": 10.0,
            "ReferenceGenerator.gamma_step3_time": 16.0}
FAULTS = {"HypersonicVehicle.Phi_fault_time": 8.0, "HypersonicVehicle.delta_e_fault_time": 14.0}
CONTROLLERS = tuple(load_scenarios().controllers)
SCHEMES = ("gauss-seidel", "jacobi")
CASES = ([(s, c, 1) for s in ("I", "II", "III", "IV", "V") for c in CONTROLLERS]
         + [("VI", c, seed) for c in CONTROLLERS for seed in (1, 2, 3)])


def plan(ssp, scenario: str, controller: str, seed: int, t_end: float, scheme: str,
         moved: bool) -> RunSpec:
    overrides = ({**SCHEDULE, **(FAULTS if scenario in ("V", "VI") else {})} if moved else {})
    specs, _ = api.plan([scenario], [controller], t_end=t_end, seed=seed, ssp=ssp,
                        engine="direct", scheme=scheme, overrides=overrides)
    return specs[0]


def run_both(spec: RunSpec) -> tuple[RunResult, RunResult, list[int], list[int]]:
    """``spec`` in the compiled loop and in the Python loop, with the progress calls of each."""
    calls: tuple[list[int], list[int]] = ([], [])
    results = []
    for flag, seen in zip((True, False), calls, strict=True):
        saved = direct.COMPILED_LOOP
        direct.COMPILED_LOOP = flag
        try:
            results.append(direct.run(spec, seen.append))
        finally:
            direct.COMPILED_LOOP = saved
    return results[0], results[1], calls[0], calls[1]


def assert_same(fast: RunResult, ref: RunResult) -> None:
    assert fast.info["direct_loop"] == "compiled"
    assert ref.info["direct_loop"].startswith("python")
    assert (fast.status, fast.message, fast.t_unstable, fast.names) == \
        (ref.status, ref.message, ref.t_unstable, ref.names)
    assert fast.data.shape == ref.data.shape and fast.data.tobytes() == ref.data.tobytes()


@pytest.fixture(autouse=True)
def compiled_kernels():
    saved = kernels.ENABLED
    kernels.ENABLED = True
    try:
        yield
    finally:
        kernels.ENABLED = saved


@pytest.mark.parametrize("scheme", SCHEMES)
@pytest.mark.parametrize(("scenario", "controller", "seed"), CASES)
def test_compiled_loop_is_the_python_loop(real_ssp, scenario, controller, seed, scheme):
    fast, ref, fast_calls, ref_calls = run_both(plan(real_ssp, scenario, controller, seed, 30.0,
                                                     scheme, moved=True))
    assert fast.status in ("ok", "unstable"), fast.message
    assert_same(fast, ref)
    assert fast_calls == ref_calls
    assert fast_calls[-1] == 3000 or fast.status == "unstable"


@pytest.mark.parametrize("scheme", SCHEMES)
@pytest.mark.parametrize("delay", [0.0, 0.05])
def test_the_delay_system_is_the_python_loop(real_ssp, scheme, delay):
    """The transport delay (a link component: in the Jacobi scheme its outputs reach the units
    after it in the same step) in the compiled loop, scenario VI."""
    specs, _ = api.plan(["VI"], ["augmented"], t_end=30.0, seed=2,
                        ssp=real_ssp.parent / "HypersonicL1Delay.ssp", engine="direct",
                        scheme=scheme, overrides={**SCHEDULE, **FAULTS,
                                                  "TransportDelay.delay": delay})
    fast, ref, fast_calls, ref_calls = run_both(specs[0])
    assert "TransportDelay.Phi_c_delayed" in fast.names or "Phi_c_delayed" in fast.names
    assert_same(fast, ref)
    assert fast_calls == ref_calls


@pytest.mark.parametrize(("scenario", "controller", "seed", "scheme"), [
    ("I", "augmented", 1, "gauss-seidel"),
    ("V", "augmented-sat", 1, "jacobi"),
    ("VI", "augmented", 3, "gauss-seidel"),      # lost near 228 s (results/montecarlo)
    ("VI", "baseline", 1, "gauss-seidel"),       # lost near 202 s
])
def test_full_length_runs_are_the_python_loop(real_ssp, scenario, controller, seed, scheme):
    fast, ref, fast_calls, ref_calls = run_both(plan(real_ssp, scenario, controller, seed, 300.0,
                                                     scheme, moved=False))
    assert_same(fast, ref)
    assert fast_calls == ref_calls


@pytest.mark.parametrize(("controller", "seed", "status", "ending"), [
    ("augmented", 3, "unstable", "state left the floating-point range"),   # the vehicle's RK4
    ("baseline", 1, "error", "is outside the model envelope"),             # V <= 0 refused
])
def test_a_step_a_kernel_leaves_ends_as_in_the_python_loop(real_ssp, controller, seed, status,
                                                           ending):
    """Without the envelope a lost scenario-VI run goes on until a unit refuses a step: the
    compiled loop hands that step to the units' Python steps, which raise exactly as before."""
    spec = dataclasses.replace(plan(real_ssp, "VI", controller, seed, 300.0, "gauss-seidel",
                                    moved=False), envelope=Envelope(()))
    fast, ref, fast_calls, ref_calls = run_both(spec)
    assert fast.status == status and ending in fast.message, fast.message
    assert_same(fast, ref)
    assert fast_calls == ref_calls


def test_without_progress_the_run_is_the_same(real_ssp):
    spec = plan(real_ssp, "VI", "augmented-sat", 2, 30.0, "jacobi", moved=True)
    with_calls, _, _, _ = run_both(spec)
    alone = direct.run(spec)
    assert alone.info["direct_loop"] == "compiled"
    assert alone.data.tobytes() == with_calls.data.tobytes()


def test_a_unit_without_a_kernel_runs_the_python_loop_and_says_so_once(dummy_ssp, caplog):
    direct._REPORTED.clear()
    spec = RunSpec(ssp=str(dummy_ssp), scenario="I", controller="x", t_end=0.5,
                   blocks=DUMMY_BLOCKS)
    with caplog.at_level(logging.WARNING, logger="cosim.engine.direct"):
        first = direct.run(spec)
        second = direct.run(spec)
    assert first.status == second.status == "ok", first.message
    for r in (first, second):
        assert r.info["direct_loop"].startswith("python (no compiled kernel for ")
        assert "hsvl1_cosimtest_dummies.py:DummyVehicle" in r.info["direct_loop"]
    messages = [rec.getMessage() for rec in caplog.records if rec.name == "cosim.engine.direct"]
    assert len(messages) == 1, messages
    assert "steps in the Python loop" in messages[0] and "DummyVehicle" in messages[0]


_OWN_STEP = '''from hsvl1.l1_blocks import L1Pitch

CALLS = []


class Counted(L1Pitch):
    def do_step(self, t, h, u):
        CALLS.append(t)
        return super().do_step(t, h, u)
'''


def test_a_block_subclass_with_its_own_step_runs_the_python_loop(real_ssp, tmp_path):
    """A block of one's own that overrides ``do_step`` keeps its step: the kernel it inherits
    is not offered to the compiled loop (``Block.unit_kernel``)."""
    block = tmp_path / "counted_block.py"
    block.write_text(_OWN_STEP)
    base = plan(real_ssp, "I", "augmented", 1, 0.5, "gauss-seidel", moved=False)
    spec = dataclasses.replace(base, blocks={"L1Pitch": f"{block}:Counted"})
    own = direct.run(spec)
    assert own.info["direct_loop"].startswith("python (no compiled kernel for L1Pitch (")
    module = sys.modules[direct.block_class("L1Pitch", spec.blocks).__module__]
    assert len(module.CALLS) == 50
    assert own.data.tobytes() == direct.run(base).data.tobytes()


def test_a_reason_reported_in_a_forked_run_child_is_not_reported_again():
    direct._REPORTED.clear()
    ctx = multiprocessing.get_context("fork")
    child = ctx.Process(target=direct._REPORTED.add, args=("no compiled kernel for X (y)",))
    child.start()
    child.join()
    assert child.exitcode == 0
    assert not direct._REPORTED.add("no compiled kernel for X (y)")
    assert direct._REPORTED.add("no compiled kernel for Z (y)")


def test_the_pure_python_blocks_run_the_python_loop(real_ssp):
    kernels.ENABLED = False            # restored by the fixture
    r = direct.run(plan(real_ssp, "I", "augmented", 1, 1.0, "gauss-seidel", moved=False))
    assert r.status == "ok"
    assert r.info["direct_loop"].startswith("python (no compiled kernel for ReferenceGenerator")


def test_the_loop_refuses_what_is_not_a_unit_kernel():
    from cosim.engine._direct_loop import DirectLoop

    sig, data = np.zeros(4), np.zeros((3, 2))
    bad: list[tuple[object, ...]] = [(object(), np.zeros(0, dtype=np.intp), 0, 2, False, 0)]
    with pytest.raises(ValueError, match="not a hsvl1.unit_kernel.v1 capsule"):
        DirectLoop(bad, sig, None, data, 1, [], 0, 0.01, None)

