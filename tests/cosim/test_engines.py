"""Both engines on the dummy system and the project's system: agreement, schemes, reuse,
timing convention, divergence and FMU errors."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from dummy_system import DUMMY_BLOCKS

from cosim.common.types import Envelope, RunSpec
from cosim.engine import direct, fmi
from cosim.runner.execution import execute
from cosim.study.scenarios import load_scenarios
from cosim.system.ssp import Component, Connection, SystemDescription, write_ssd

L1 = ("L1Velocity", "L1FlightPath", "L1Pitch")
ALL_ON = {f"HypersonicVehicle.{k}": True for k in ("aero_uncertainty", "input_disturbance",
                                                     "parametric_variation", "reduced_control")}


def assert_agree(a, b, rtol=1e-9):
    assert a.status == b.status == "ok", (a.message, b.message)
    assert set(a.names) == set(b.names)
    assert np.array_equal(a.time, b.time)
    for n in a.names:
        x, y = a.signal(n), b.signal(n)
        scale = max(1.0, float(np.max(np.abs(x))))
        assert np.max(np.abs(x - y)) <= rtol * scale, n


# -- dummy system ---------------------------------------------------------------------------------

@pytest.mark.parametrize("scheme", ["gauss-seidel", "jacobi"])
@pytest.mark.parametrize("drop", [(), L1], ids=["augmented", "baseline"])
def test_dummy_fmi_equals_direct_bit_for_bit(dummy_ssp, scheme, drop):
    spec = RunSpec(ssp=str(dummy_ssp), scenario="III", controller="x", drop=drop, t_end=3.0,
                   scheme=scheme, start_values={"HypersonicVehicle.input_disturbance": True},
                   blocks=DUMMY_BLOCKS)
    a, b = fmi.run(spec), direct.run(spec)
    assert_agree(a, b, rtol=0.0)
    assert a.info["init_sweeps"] > 1 and a.calculated == b.calculated
    assert len(a.time) == 301 and a.time[-1] == 3.0 and a.time[7] == 7 * 0.01


def test_dummy_instances_are_reused_and_runs_repeat(dummy_ssp):
    spec = RunSpec(ssp=str(dummy_ssp), scenario="III", controller="augmented", t_end=1.0,
                   start_values={"HypersonicVehicle.input_disturbance": True})
    first = fmi.run(spec)
    unit = fmi.acquire_unit(fmi.get_engine(str(dummy_ssp), ()).system.component(
        "HypersonicVehicle"))
    second = fmi.run(spec)
    assert fmi.acquire_unit(fmi.get_engine(str(dummy_ssp), ()).system.component(
        "HypersonicVehicle")) is unit
    assert np.array_equal(first.data, second.data)
    other_seed = fmi.run(RunSpec(**{**spec.__dict__, "seed": 2}))
    assert not np.array_equal(first.signal("V"), other_seed.signal("V"))


def test_the_raw_fmi_functions_are_found_on_the_installed_fmpy(dummy_ssp):
    """:func:`cosim.engine.fmi.raw_fmi_functions`, the one place that relies on how fmpy loads an
    FMU, still finds the library functions fmpy configured (fails on an fmpy that no longer
    sets their types where ``fmu.dll`` gives them, on which the engine refuses to load a unit):
    they are the very objects fmpy calls, and the compiled macro step is used."""
    import ctypes

    spec = RunSpec(ssp=str(dummy_ssp), scenario="III", controller="augmented", t_end=0.05,
                   start_values={"HypersonicVehicle.input_disturbance": True})
    assert fmi.run(spec).status == "ok"
    unit = fmi.acquire_unit(fmi.get_engine(str(dummy_ssp), ()).system.component(
        "HypersonicVehicle"))
    names = ("fmi2SetReal", "fmi2GetReal", "fmi2DoStep")
    raw = fmi.raw_fmi_functions(unit.fmu, names)
    for name in names:
        assert raw[name] is not None, f"{name}: fmpy no longer configures it on fmu.dll"
        assert raw[name] is unit.fmu._functions[name]  # what fmpy's own wrapper calls
    assert list(raw["fmi2DoStep"].argtypes)[1:3] == [ctypes.c_double, ctypes.c_double]
    assert unit.macro_step_spec() is not None


def test_dummy_discard_is_an_error_naming_component_and_time(dummy_ssp):
    spec = RunSpec(ssp=str(dummy_ssp), scenario="I", controller="augmented", t_end=1.0,
                   start_values={"HypersonicVehicle.fail_time": 0.5})
    r = fmi.run(spec)
    assert r.status == "error"
    assert "HypersonicVehicle" in r.message and "fmi2DoStep" in r.message
    assert "t = 0.50 s" in r.message and "discard" in r.message
    assert "refused the step" in r.message            # the FMU's own log message
    assert fmi.run(RunSpec(**{**spec.__dict__, "start_values": {}})).status == "ok"


def test_failing_and_diverging_runs_do_not_lose_the_others(dummy_ssp):
    base = dict(ssp=str(dummy_ssp), scenario="I", controller="augmented", t_end=2.0,
                envelope=load_scenarios().envelope)
    specs = [RunSpec(**base, label="good"),
             RunSpec(**base, label="blowup",
                     start_values={"HypersonicVehicle.blowup_time": 0.5}),
             RunSpec(**base, label="fails", start_values={"HypersonicVehicle.fail_time": 1.0}),
             RunSpec(**{**base, "ssp": str(dummy_ssp) + ".missing"}, label="nossp")]
    seen = []
    results = execute(specs, workers=2, progress=False, on_result=seen.append)
    assert [r.spec.name for r in results] == ["good", "blowup", "fails", "nossp"]
    assert len(seen) == 4
    good, blowup, fails, nossp = results
    assert good.status == "ok" and good.data.shape[0] == 201
    assert blowup.status == "unstable" and 0.5 < blowup.t_unstable < 1.0
    assert "alpha" in blowup.message and blowup.time[-1] == pytest.approx(blowup.t_unstable)
    assert fails.status == "error" and "t = 1.00 s" in fails.message
    assert nossp.status == "error" and "no such" in nossp.message


def test_jacobi_adds_one_step_of_delay_exactly(tmp_path: Path):
    root = tmp_path
    comps = tuple(Component(m, f"resources/{m}.fmu", root / "resources" / f"{m}.fmu", m,
                            timing="continuous" if m == "HypersonicVehicle" else "")
                  for m in ("ReferenceGenerator", "BaselineController", "HypersonicVehicle"))
    conns = (Connection("ReferenceGenerator", "u", "BaselineController", "u"),
             Connection("BaselineController", "y", "HypersonicVehicle", "y"))
    ssd = root / "mini.ssd"
    write_ssd(SystemDescription("mini", ssd, comps, conns), ssd)
    from mini_blocks import BLOCKS

    common = dict(ssp=str(ssd), scenario="I", controller="x", t_end=1.0, blocks=BLOCKS,
                  envelope=Envelope(()))  # the mini system has none of the envelope's signals
    gs = direct.run(RunSpec(**common, scheme="gauss-seidel"))
    ja = direct.run(RunSpec(**common, scheme="jacobi"))
    t = gs.time
    u, h = np.sin(t), 0.01
    # sampled outputs: row k holds what was output over [t_k, t_k+1); the last row repeats it
    assert np.array_equal(gs.signal("u")[:-1], u[:-1]) and gs.signal("u")[-1] == u[-2]
    assert np.array_equal(ja.signal("u")[:-1], u[:-1])
    # Gauss-Seidel: the command of row k is applied over [t_k, t_k+1)
    assert np.array_equal(gs.signal("y")[:-1], u[:-1])
    assert np.allclose(np.diff(gs.signal("x")), h * u[:-1], rtol=0, atol=1e-15)
    # Jacobi: every exchange is one step late
    assert np.array_equal(ja.signal("y")[1:-1], u[:-2])
    assert np.allclose(np.diff(ja.signal("x"))[1:], h * ja.signal("y")[:-2], rtol=0, atol=1e-15)


# -- the project's system --------------------------------------------------------------------------

@pytest.mark.parametrize("scheme", ["gauss-seidel", "jacobi"])
def test_real_direct_agrees_with_fmi(real_ssp, scheme):
    for drop, starts in (((), ALL_ON), (L1, {})):
        spec = RunSpec(ssp=str(real_ssp), scenario="VI", controller="x", drop=drop, t_end=2.0,
                       start_values=starts, scheme=scheme)
        assert_agree(fmi.run(spec), direct.run(spec), rtol=1e-9)


def test_real_timing_convention_replays_the_vehicle(real_ssp):
    """Feeding the logged commands to a fresh core vehicle reproduces the logged vehicle outputs:
    row k in Gauss-Seidel, row k-1 in Jacobi (the one-step delay)."""
    from hsvl1.vehicle import Vehicle

    spec = RunSpec(ssp=str(real_ssp), scenario="I", controller="augmented", t_end=2.0)
    gs = fmi.run(spec)
    ja = fmi.run(RunSpec(**{**spec.__dict__, "scheme": "jacobi"}))
    assert not np.array_equal(gs.signal("delta_e_c"), ja.signal("delta_e_c"))
    for res, lag in ((gs, 0), (ja, 1)):
        cmd = np.column_stack([res.signal("Phi_c"), res.signal("delta_e_c")])
        v = Vehicle({"seed": 1})
        v.initialize(list(cmd[0]))
        names = Vehicle.output_names()
        out = np.array([v.outputs()])
        for k in range(len(res.time) - 1):
            v.do_step(k * 0.01, 0.01, list(cmd[max(k - lag, 0)]))
            out = np.vstack([out, v.outputs()])
        for n in ("V", "gamma", "theta", "q", "alpha"):
            assert np.allclose(out[:, names.index(n)], res.signal(n), rtol=1e-12, atol=1e-15), n
    dv = np.max(np.abs(gs.signal("V") - ja.signal("V")))
    assert dv < 1e-2


def test_real_forced_divergence_is_unstable_with_time(real_ssp):
    from hsvl1.baseline import BaselineController

    flip = {f"BaselineController.{p.name}": -5.0 * p.start for p in BaselineController.PARAMETERS
            if p.name.startswith("K[")}
    spec = RunSpec(ssp=str(real_ssp), scenario="I", controller="baseline", drop=L1, t_end=6.0,
                   start_values=flip, envelope=load_scenarios().envelope)
    r = fmi.run(spec)
    assert r.status == "unstable" and 1.0 < r.t_unstable < 6.0
    assert r.data.shape[0] == round(r.t_unstable / 0.01) + 1
    assert fmi.run(RunSpec(**{**spec.__dict__, "start_values": {}})).status == "ok"


def test_existing_scheduler_is_used(dummy_ssp):
    from dask.distributed import LocalCluster

    with LocalCluster(n_workers=1, threads_per_worker=1, processes=True,
                      dashboard_address=None) as cluster:
        specs = [RunSpec(ssp=str(dummy_ssp), scenario=s, controller="augmented", t_end=0.5,
                         label=f"{s}_x") for s in ("I", "II")]
        results = execute(specs, scheduler=cluster.scheduler_address, progress=False)
    assert [r.status for r in results] == ["ok", "ok"]
    assert results[0].data.shape == results[1].data.shape


#: The vehicle alone with zero commands (its inputs start at the trim): open loop, it diverges.
ZERO_COMMANDS = {"HypersonicVehicle.Phi_c": 0.0, "HypersonicVehicle.delta_e_c": 0.0}


def test_two_systems_with_the_same_component_names_keep_their_units_messages(real_ssp,
                                                                              dummy_ssp):
    """A process that instantiates the project's vehicle, then the dummy system's (the same
    component name ``HypersonicVehicle``, another FMU), still attributes the project vehicle's
    own log messages to it: its refusal of a diverging step is ``unstable``, with its reason."""
    real = RunSpec(ssp=str(real_ssp), scenario="I", controller="baseline",
                   drop=L1 + ("BaselineController",), t_end=0.05, envelope=Envelope(()),
                   start_values=ZERO_COMMANDS)
    assert fmi.run(real).status == "ok"
    dummy = RunSpec(ssp=str(dummy_ssp), scenario="III", controller="x", t_end=0.05,
                    blocks=DUMMY_BLOCKS)
    assert fmi.run(dummy).status == "ok"
    names = {u.instance_name for u in fmi._UNITS.values() if u.name == "HypersonicVehicle"}
    assert len(names) >= 2                                     # unique in the process
    r = fmi.run(RunSpec(**{**real.__dict__, "t_end": 20.0}))
    assert r.status == "unstable", r.message
    assert "state left the floating-point range" in r.message


@pytest.mark.parametrize("engine", ["fmi", "direct"])
def test_a_diverged_vehicle_state_is_unstable_not_error(real_ssp, engine):
    """The vehicle alone, open loop with zero commands and the alpha and speed limits switched
    off, runs until it refuses a step whose state would become non-finite (fmi2Discard, log
    category ``logStateDiverged``): the run is ``unstable`` (docs/spec.md, section 6, non-finite
    state), not
    ``error``."""
    from cosim.common.types import DIVERGED_LOG_CATEGORY as MASTER_CATEGORY
    from hsvl1.block import DIVERGED_LOG_CATEGORY

    assert MASTER_CATEGORY == DIVERGED_LOG_CATEGORY            # one convention on both sides
    spec = RunSpec(ssp=str(real_ssp), scenario="I", controller="baseline",
                   drop=L1 + ("BaselineController",), t_end=20.0, engine=engine,
                   envelope=Envelope(()), start_values=ZERO_COMMANDS)
    r = (fmi if engine == "fmi" else direct).run(spec)
    assert r.status == "unstable", r.message
    assert "non-finite state" in r.message and "HypersonicVehicle" in r.message
    assert 5.0 < r.t_unstable < 8.0                            # open loop leaves at about 6.07 s
    assert np.all(np.isfinite(r.data))                         # rows up to the last good state
