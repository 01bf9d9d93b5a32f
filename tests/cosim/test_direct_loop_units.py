"""Every block's C step, as the compiled direct loop calls it, is the block's Python reference.

Each block of the core alone in :class:`cosim.engine._direct_loop.DirectLoop` (its capsule,
:meth:`hsvl1.block.Block.unit_kernel`), stepped one macro step per call with inputs written into
the signal vector, against a twin built with the block kernels off (the block's Python step,
stepped through ``do_step``; the vehicle's RK4 is compiled in both, its identity with the Python
RK4 is tests/core/test_rk4_kernel.py's): the same outputs after every step and the same
``get_state`` at the end, bit for bit. The inputs are a logged scenario-VI run's own signals
(every augmenter in its most expensive mode) with noise on top, so the saturations, hedges and
allocations are met; the vehicle gets commands around its trim, in scenario VI (every process
on).
"""

from __future__ import annotations

import ctypes
import json
from collections.abc import Callable
from typing import Any

import numpy as np
import pytest

from cosim.engine import breadcrumb, direct
from cosim.study import api
from hsvl1 import kernels, model
from hsvl1.baseline import BaselineController
from hsvl1.delay import TransportDelay
from hsvl1.l1_blocks import L1FlightPath, L1Pitch, L1Velocity
from hsvl1.reference import ReferenceGenerator
from hsvl1.vehicle import Vehicle

pytestmark = pytest.mark.skipif(model._compiled_rk4_hold is None,
                                reason="the compiled kernels are not built")

H = 0.01
STEPS = 1200
VI = {"aero_uncertainty": True, "input_disturbance": True, "parametric_variation": True,
      "reduced_control": True, "Phi_fault_time": 5.0, "delta_e_fault_time": 9.0, "seed": 4}
SAT = {"saturation_aware": True, "hedge_reference": False, "allocation_gain": 0.5,
       "allocation_onset": 0.81, "preemptive_gain": 0.25}


@pytest.fixture(scope="module")
def logged(real_ssp) -> dict[str, np.ndarray]:
    """A scenario-VI run's signals by name (the augmenters saturation-aware, the schedule and the
    faults moved into its 12 s)."""
    specs, _ = api.plan(["VI"], ["augmented-sat"], t_end=STEPS * H, seed=3, ssp=real_ssp,
                        engine="direct", overrides={
                            "ReferenceGenerator.V_step_time": 2.0,
                            "ReferenceGenerator.gamma_step1_time": 2.0,
                            "ReferenceGenerator.gamma_step2_time": 6.0,
                            "ReferenceGenerator.gamma_step3_time": 10.0,
                            "HypersonicVehicle.Phi_fault_time": 5.0,
                            "HypersonicVehicle.delta_e_fault_time": 9.0,
                            "L1FlightPath.saturation_aware": True,
                            "L1Pitch.saturation_aware": True})
    r = direct.run(specs[0])
    assert r.status == "ok", r.message
    return {n.rpartition(".")[2]: r.data[:, i] for i, n in enumerate(r.names)}


def built(cls: type, params: dict[str, Any], on: bool) -> Any:
    saved = kernels.ENABLED
    kernels.ENABLED = on
    try:
        return cls(params)
    finally:
        kernels.ENABLED = saved


def compare(cls: type, params: dict[str, Any], inputs: Callable[[int], list[float]],
            init: list[float]) -> None:
    """``cls`` in the compiled loop and as the Python reference, ``STEPS`` steps."""
    fast, ref = built(cls, params, True), built(cls, params, False)
    fast.initialize(list(init))
    ref.initialize(list(init))
    n_in, n_out = len(cls.INPUTS), len(cls.OUTPUTS)
    sig = np.zeros(n_out + n_in)
    data = np.zeros((STEPS + 1, n_out))
    crumb = breadcrumb.current()
    capsule = fast.unit_kernel()
    assert capsule is not None
    from cosim.engine._direct_loop import UNIT, DirectLoop
    loop = DirectLoop([(capsule, np.arange(n_out, n_out + n_in, dtype=np.intp), 0, n_out,
                        False, 0)], sig, None, data, n_out, [], ctypes.addressof(crumb.ints), H,
                      fast)
    loop.load()
    left = 0
    for k in range(STEPS):
        u = inputs(k)
        sig[n_out:] = u
        ref.do_step(k * H, H, list(u))
        _, why, _ = loop.run(k, k + 1)
        if why == UNIT:              # the kernel left the step: its Python step, as the loop
            left += 1
            loop.store()
            fast.do_step(k * H, H, list(u))
            sig[:n_out] = fast.outputs()
            loop.load()
        assert np.asarray(ref.outputs()).tobytes() == sig[:n_out].tobytes(), (cls.__name__, k)
    loop.store()
    assert json.dumps(fast.get_state()) == json.dumps(ref.get_state())
    assert left <= 1, left           # the reference generator's first step (no coefficients yet)


def noisy(rng: np.random.Generator, x: np.ndarray, scale: float) -> np.ndarray:
    return x + rng.normal(0.0, scale * (np.std(x) + 1e-6), size=x.shape)


@pytest.mark.parametrize(("cls", "params"), [
    (L1Velocity, {}), (L1Velocity, SAT), (L1Velocity, {**SAT, "hedge_reference": True}),
    (L1Velocity, {"accumulator": False}),
    (L1FlightPath, {}), (L1FlightPath, {"saturation_aware": True}),
    (L1Pitch, {}), (L1Pitch, {"saturation_aware": True}),
    (BaselineController, {}),
])
def test_a_controller_in_the_compiled_loop_is_its_reference(logged, cls, params):
    rng = np.random.default_rng(11)
    cols = {n: noisy(rng, logged[n], 0.05) for n in cls.input_names()}

    def inputs(k: int) -> list[float]:
        return [float(cols[n][k]) for n in cls.input_names()]
    compare(cls, params, inputs, inputs(0))


def test_the_reference_generator_in_the_compiled_loop_is_its_reference():
    compare(ReferenceGenerator, {"V_step_time": 2.0, "gamma_step1_time": 2.0,
                                 "gamma_step2_time": 6.0, "gamma_step3_time": 10.0},
            lambda k: [], [])


@pytest.mark.parametrize("delay", [0.0, 0.01, 0.07])
def test_the_delay_in_the_compiled_loop_is_its_reference(logged, delay):
    cols = (logged["Phi_c"], logged["delta_e_c"])
    compare(TransportDelay, {"delay": delay}, lambda k: [float(c[k]) for c in cols],
            [float(c[0]) for c in cols])


@pytest.mark.parametrize("params", [{}, VI, {**VI, "substeps": 3}])
def test_the_vehicle_in_the_compiled_loop_is_its_reference(params):
    trim = built(Vehicle, params, False)
    trim.initialize([])
    Phi0, de0 = trim.calculated()[1], trim.calculated()[2]
    rng = np.random.default_rng(5)
    commands = np.column_stack([Phi0 + np.cumsum(rng.normal(0, 0.002, STEPS)),
                                de0 + np.cumsum(rng.normal(0, 0.0005, STEPS))])
    compare(Vehicle, params, lambda k: [float(v) for v in commands[k]], [])
