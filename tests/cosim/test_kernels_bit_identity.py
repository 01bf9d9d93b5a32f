"""The whole closed loop with the compiled block kernels is the Python reference, bit for bit.

Every scenario (I-VI) and every controller configuration (baseline, augmented, augmented-sat) of
``cosim/study/scenarios.toml``, scenario VI with several seeds, through the direct engine twice:
with every compiled kernel (hsvl1/kernels.py; the vehicle's RK4 included) and with none (the
Python reference of every block); the logged time series must be the same bytes. The horizon is
cut to 30 s and the schedule moved into it: the reference steps (at 70, 110 and 160 s in the
experiment file) at 4, 10 and 16 s, the faults of scenarios V and VI (120 and 200 s) at 8 and 14 s;
so every switching instant lies inside the runs, and those that go unstable end at the same row
with the same message.

The FMI engine (the kernels inside the FMUs, unless ``HSVL1_PURE_PYTHON=1``) agrees with the
direct engine bit for bit on scenario VI with augmented-sat.
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager

import numpy as np
import pytest

from cosim.engine import direct, fmi
from cosim.study import api
from hsvl1 import kernels, model

T_END = 30.0
SCHEDULE = {"ReferenceGenerator.V_step_time": 4.0, "ReferenceGenerator.gamma_step1_time": 4.0,
            "ReferenceGenerator.gamma_step2_time": 10.0,
            "ReferenceGenerator.gamma_step3_time": 16.0}
FAULTS = {"HypersonicVehicle.Phi_fault_time": 8.0, "HypersonicVehicle.delta_e_fault_time": 14.0}
CONTROLLERS = ("baseline", "augmented", "augmented-sat")
CASES = ([(s, c, 1) for s in ("I", "II", "III", "IV", "V") for c in CONTROLLERS]
         + [("VI", c, seed) for c in CONTROLLERS for seed in (1, 2, 3, 4)])


@contextmanager
def kernels_in_force(on: bool) -> Iterator[None]:
    """Blocks built inside run their compiled kernels, the vehicle's RK4 too (``on``), or every
    block its Python reference (also under ``HSVL1_PURE_PYTHON=1``, which only sets the
    default)."""
    saved = kernels.ENABLED, model._FORCE_PYTHON, model.KERNEL
    kernels.ENABLED, model._FORCE_PYTHON, model.KERNEL = on, not on, \
        "compiled" if on else "python"
    try:
        yield
    finally:
        kernels.ENABLED, model._FORCE_PYTHON, model.KERNEL = saved


def spec(real_ssp, scenario: str, controller: str, seed: int, engine: str = "direct"):
    overrides = {**SCHEDULE, **(FAULTS if scenario in ("V", "VI") else {})}
    specs, _ = api.plan([scenario], [controller], t_end=T_END, seed=seed, ssp=real_ssp,
                        engine=engine, overrides=overrides)
    return specs[0]


@pytest.fixture
def compiled_everywhere():
    """The kernels are built (a build without them fails in tests/core/test_block_kernels.py);
    blocks built in the test use them unless a test says otherwise."""
    if model._compiled_rk4_hold is None:
        pytest.skip("the compiled kernels are not built")
    with kernels_in_force(True):
        yield


@pytest.mark.parametrize(("scenario", "controller", "seed"), CASES)
def test_kernels_give_the_reference_time_series(real_ssp, compiled_everywhere, scenario,
                                                controller, seed):
    s = spec(real_ssp, scenario, controller, seed)
    fast = direct.run(s)
    with kernels_in_force(False):
        ref = direct.run(s)
    assert fast.status in ("ok", "unstable"), fast.message
    assert (fast.status, fast.message, fast.names) == (ref.status, ref.message, ref.names)
    assert fast.data.shape == ref.data.shape and fast.data.tobytes() == ref.data.tobytes()


def test_the_runs_cross_every_switching_instant(real_ssp, compiled_everywhere):
    """The moved steps and faults lie inside the runs (the time series would not see a kernel
    that mishandled a switching instant otherwise)."""
    run = direct.run(spec(real_ssp, "VI", "augmented-sat", 1))
    assert run.status == "ok" and run.time[-1] == T_END
    V_ref = run.signal("V_ref")
    assert V_ref[400] == V_ref[0] and V_ref[450] > V_ref[0]          # the velocity step at 4 s
    de = run.signal("delta_e")
    assert not np.array_equal(de[1400:1500], de[1400:1500] * 0.0)   # past the elevator fault


def test_fmi_engine_equals_direct_engine_with_kernels(real_ssp, compiled_everywhere):
    a = fmi.run(spec(real_ssp, "VI", "augmented-sat", 2, engine="fmi"))
    b = direct.run(spec(real_ssp, "VI", "augmented-sat", 2))
    assert (a.status, a.names) == (b.status, b.names)
    assert a.data.tobytes() == b.data.tobytes()
