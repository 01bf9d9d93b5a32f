#!/usr/bin/env python3
"""Performance benchmark of the co-simulation, written to ``results/performance.md``.

Usage (from the repository root, after ``make fmus``)::

    python benchmarks/run_benchmarks.py                 # full: 300 s horizon, MC 1 vs 2 workers
    python benchmarks/run_benchmarks.py --quick         # 30 s horizon, small MC
    python benchmarks/run_benchmarks.py --smoke         # 2 s, sections 1-2, 5, 6 (FMI), < 1 min
    python benchmarks/run_benchmarks.py --no-campaign   # full, without the 400-run campaign

Everything is measured in ONE run on this machine, side by side:

1. **Direct vs FMI** on scenario I (augmented, Gauss-Seidel) over ``--t-end`` (300 s): the direct
   in-process engine (``cosim.engine.direct``) and the FMI co-simulation (``cosim.engine.fmi``),
   each after a
   1-s warm-up run in the same process (imports, FMU unpacking and instantiation are reported
   separately as cold start). Wall time, macro steps per second, ratio FMI/direct, real-time factor.
2. **Where the time goes**: per unit, the core block's ``do_step`` time in the direct engine
   (instrumented run), and per FMU the wall time of its ``fmi2SetReal``, ``fmi2DoStep`` and
   ``fmi2GetReal`` calls and of its whole step, in an FMI run of the master's real loop with timers
   around its real step functions (:func:`fmi_call_times`; no copy of the loop). FMI overhead of a
   unit = its whole step minus the block's compute. The timers need the master's Python step of
   each unit (``cosim.engine.fmi.COMPILED_STEP`` off for that run); every other run here uses the
   compiled macro step (:mod:`cosim.engine._fmi_step`) as a user's run does.
3. **The floor**: six do-nothing PythonFMU FMUs with exactly the variables of ours (names,
   causalities, kinds generated from the Block declarations into ``build/bench/``, built with
   pythonfmu in a subprocess, unique module names, globals pinned as in our slave scripts), driven
   by a bare fmpy loop (preallocated buffers, raw ``fmi2SetReal``/``fmi2DoStep``/
   ``fmi2GetReal``, called through the master's compiled macro step
   :class:`cosim.engine._fmi_step.MacroStep`
   where it is built, so that floor and master pay the same per call; otherwise through ctypes)
   for the same number of steps. Two variants are measured: ``plain`` (a bare
   ``pythonfmu.Fmi2Slave`` registering the variables, ``do_step`` returns True) and ``adapter``
   (our :class:`hsvl1.fmi_adapter.BlockSlave` around a block that does nothing). The floor used for
   the target is the cheaper of the two (the stricter target).
4. **Monte-Carlo throughput**: the same campaign (scenarios IV and VI, both controllers, seeds,
   ``--mc-t-end`` s) on a LocalCluster with 1 and with 2 worker processes (cluster start and one
   warm-up run per worker excluded); efficiency ``t1 / (2 t2)``. Beside it, what the machine gives a
   second process without dask: the floor loop and a pure-Python arithmetic loop, each run alone
   and as two concurrent copies.

5. **Whole processes** (:mod:`whole_process`): ``cosim/run.py --scenarios I --controllers
   augmented --no-plots`` as fresh processes, FMI and ``--engine direct`` interleaved (``--repeat``
   each, median and spread), and the table of where such a process's time goes (start-up,
   initialization, stepping, logging, writing).
6. **The 400-run campaign**: ``cosim/run.py --monte-carlo 50 --scenarios II,III,IV,VI
   --controllers baseline,augmented --workers 2`` as one process, FMI then direct (about 5-11
   minutes each; ``--no-campaign`` skips it, ``--campaign-seeds`` sizes it).

Targets: FMI overhead per FMU per macro step (FMI time minus direct time, / 6 / steps)
within 1.2x the floor's per-FMU-per-step cost, as the median of the interleaved repetitions with
their spread; the 300-s scenario in co-simulation >= 100x real time (the loop in a warm
process); 2-worker Monte-Carlo efficiency >= 0.8. The whole process of the scenario-I
command >= 150x real time; the 400-run campaign <= 300 s on 2 workers (FMI).
"""

from __future__ import annotations

import argparse
import ctypes
import hashlib
import json
import logging
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import hsvl1
from cosim.common.types import RunSpec
from cosim.engine import direct, fmi, schedule
from cosim.engine.dispatch import run_one
from cosim.engine.schedule import execution_order
from cosim.runner.cluster import quiet_dask as _quiet_dask
from cosim.runner.execution import execute
from cosim.study.reducers import METRICS_ONLY
from cosim.study.scenarios import load_scenarios
from hsvl1.model import KERNEL as vehicle_kernel


def _sibling(name: str) -> Any:
    """``benchmarks/<name>.py`` as a module (this script also runs loaded by path, in the
    floor's subprocesses, where its directory is not on ``sys.path``)."""
    import importlib.util

    spec = importlib.util.spec_from_file_location(f"hsvl1_bench_{name}",
                                                  Path(__file__).resolve().parent / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod  # dataclasses look their module up there
    spec.loader.exec_module(mod)  # type: ignore[union-attr]
    return mod


wp = _sibling("whole_process")  # benchmarks/whole_process.py
st = _sibling("speed_targets")  # benchmarks/speed_targets.py

ROOT = Path(__file__).resolve().parent.parent

SSP = ROOT / "build" / "HypersonicL1.ssp"
BENCH_DIR = ROOT / "build" / "bench"
OUT_FILE = ROOT / "results" / "performance.md"
STEP = 0.01
TARGET_OVERHEAD_RATIO = 1.2
TARGET_RTF = 100.0
TARGET_EFFICIENCY = 0.8
#: whole-process real-time factor of the single scenario-I run (time series written)
TARGET_CLI_RTF = 150.0
#: wall time of the 400-run, 50-seed campaign on 2 workers (FMI engine) [s]
TARGET_CAMPAIGN_S = 300.0
CAMPAIGN_SEEDS = 50


def log(msg: str) -> None:
    """Progress line on stderr."""
    print(f"[bench] {msg}", file=sys.stderr, flush=True)


def spec_for(scenario: str, controller: str, t_end: float, engine: str, seed: int = 1,
             reduce: str = "") -> RunSpec:
    """A :class:`RunSpec` of the project's system."""
    book = load_scenarios()
    return RunSpec(ssp=str(SSP), scenario=scenario, controller=controller,
                   drop=book.controller(controller).drop,
                   start_values=dict(book.scenario(scenario).start_values), seed=seed,
                   t_end=t_end, step=book.step, engine=engine, reduce=reduce,
                   envelope=book.envelope, label=f"{scenario}_{controller}_seed{seed}")


# -- 1. direct vs FMI --------------------------------------------------------------------------
def cold_run(engine: str) -> float:
    """A 1-s run (imports, FMU unpacking and instantiation happen here); its wall time."""
    mod = _engine(engine)
    t0 = time.perf_counter()
    mod.run(spec_for("I", "augmented", 1.0, engine))
    return time.perf_counter() - t0


def _engine(engine: str) -> Any:
    return direct if engine == "direct" else fmi


def timed_run(engine: str, t_end: float) -> tuple[float, Any]:
    """One measured run (after :func:`cold_run`); returns ``(wall_s, result)``."""
    mod = _engine(engine)
    spec = spec_for("I", "augmented", t_end, engine)
    t0 = time.perf_counter()
    res = mod.run(spec)
    wall = time.perf_counter() - t0
    if res.status != "ok":
        raise RuntimeError(f"{engine} run: {res.status} {res.message}")
    return wall, res


# -- 2. where the time goes --------------------------------------------------------------------
def direct_block_times(t_end: float) -> dict[str, float]:
    """Seconds spent in each core block's ``do_step`` during a direct run (the real
    :meth:`cosim.engine.direct.BlockDriver.stepper`, with the block's ``do_step`` timed; the
    Python loop, which calls those steps: the compiled loop calls the kernels' C steps)."""
    acc: dict[str, list[float]] = {}
    orig = direct.BlockDriver.stepper
    pc = time.perf_counter

    def stepper(self, src, sig, h):  # type: ignore[no-untyped-def]
        do = self.block.do_step
        a = acc.setdefault(self.name, [0.0])

        def timed(t: float, hh: float, x: Any) -> None:
            t0 = pc()
            do(t, hh, x)
            a[0] += pc() - t0
        self.block.do_step = timed
        return orig(self, src, sig, h)

    direct.BlockDriver.stepper = stepper  # type: ignore[method-assign]
    saved, direct.COMPILED_LOOP = direct.COMPILED_LOOP, False   # the steps that are timed
    try:
        res = direct.run(spec_for("I", "augmented", t_end, "direct"))
    finally:
        direct.BlockDriver.stepper = orig  # type: ignore[method-assign]
        direct.COMPILED_LOOP = saved
    if res.status != "ok":
        raise RuntimeError(f"instrumented direct run: {res.status}")
    return {k: v[0] for k, v in acc.items()}


def fmi_call_times(t_end: float) -> dict[str, dict[str, float]]:
    """Seconds per FMU in ``fmi2SetReal``, ``fmi2DoStep``, ``fmi2GetReal`` and in its whole step
    (``total``: the master's real step closure, input gather and checks included), and of the
    master's real loop (``{"loop": {"total": s}}``), in one instrumented FMI run.

    Instrumented, not copied: the real :meth:`cosim.engine.fmi.FmuUnit.stepper` builds its step from
    the unit's raw FMI functions, which are swapped for timed wrappers while it does; the step
    it returns is wrapped in a timer; :func:`cosim.engine.schedule.run_loop`, as the engine calls
    it, is
    wrapped too. The timers add about 0.3 us per call.
    """
    acc: dict[str, dict[str, float]] = {}
    pc = time.perf_counter

    def timed(fn: Any, a: dict[str, float], key: str) -> Any:
        def call(*args: Any) -> int:
            t0 = pc()
            status = fn(*args)
            a[key] += pc() - t0
            return status
        return call

    orig_stepper, orig_loop = fmi.FmuUnit.stepper, schedule.run_loop

    def stepper(self, src, sig, h):  # type: ignore[no-untyped-def]
        a = acc.setdefault(self.name, {"set": 0.0, "doStep": 0.0, "get": 0.0, "total": 0.0})
        raw = self._raw
        self._raw = {**raw, "fmi2SetReal": timed(raw["fmi2SetReal"], a, "set"),
                     "fmi2DoStep": timed(raw["fmi2DoStep"], a, "doStep"),
                     "fmi2GetReal": timed(raw["fmi2GetReal"], a, "get")}
        try:
            step = orig_stepper(self, src, sig, h)
        finally:
            self._raw = raw

        def timed_step(t: float) -> None:
            t0 = pc()
            step(t)
            a["total"] += pc() - t0
        return timed_step

    def loop(*args: Any, **kw: Any) -> Any:
        t0 = pc()
        try:
            return orig_loop(*args, **kw)
        finally:
            acc["loop"] = {"total": pc() - t0}

    fmi.FmuUnit.stepper = stepper  # type: ignore[method-assign]
    schedule.run_loop = loop  # type: ignore[assignment]
    compiled, fmi.COMPILED_STEP = fmi.COMPILED_STEP, False  # the per-unit Python steps
    try:
        res = fmi.run(spec_for("I", "augmented", t_end, "fmi"))
    finally:
        fmi.FmuUnit.stepper = orig_stepper  # type: ignore[method-assign]
        schedule.run_loop = orig_loop  # type: ignore[assignment]
        fmi.COMPILED_STEP = compiled
    if res.status != "ok":
        raise RuntimeError(f"instrumented FMI run: {res.status}")
    return acc


# -- 3. the floor ------------------------------------------------------------------------------
_PLAIN = '''"""Do-nothing PythonFMU slave with the variables of {model} (benchmark floor,
generated)."""
import ctypes

from pythonfmu import Fmi2Slave
from pythonfmu.enums import Fmi2Causality, Fmi2Variability
from pythonfmu.variables import Boolean, Integer, Real

_incref = ctypes.pythonapi.Py_IncRef
_incref.argtypes = [ctypes.py_object]
_incref.restype = None
_incref(globals())  # PythonFMU 0.7.0 releases a borrowed reference to the globals (see fmi_adapter)

VARIABLES = {variables!r}
_KIND = {{"real": Real, "integer": Integer, "boolean": Boolean}}
_CAUS = {{"input": Fmi2Causality.input, "output": Fmi2Causality.output,
         "parameter": Fmi2Causality.parameter,
         "calculated": Fmi2Causality.calculatedParameter}}
_VARI = {{"input": Fmi2Variability.continuous, "output": Fmi2Variability.continuous,
         "parameter": Fmi2Variability.fixed, "calculated": Fmi2Variability.fixed}}


class {cls}(Fmi2Slave):
    """Registers the variables; do_step does nothing."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        for name, role, kind, start in VARIABLES:
            setattr(self, name, start)
            self.register_variable(_KIND[kind](name, causality=_CAUS[role],
                                               variability=_VARI[role]))

    def do_step(self, current_time, step_size):
        return True
'''

_ADAPTER = '''"""Do-nothing BlockSlave with the variables of {model} (benchmark floor,
generated)."""
from hsvl1.block import Block, Variable
from hsvl1.fmi_adapter import BlockSlave, pin_script_globals
from {module} import {block} as _Real

pin_script_globals(globals())


class Null{block}(Block):
    """Same declarations as the real block; does nothing."""

    MODEL_NAME = {cls!r}
    INPUTS = _Real.INPUTS
    OUTPUTS = _Real.OUTPUTS
    PARAMETERS = _Real.PARAMETERS
    CALCULATED = getattr(_Real, "CALCULATED", ())

    def __init__(self, parameters=None):
        self.parameters = dict(parameters or {{}})
        self._out = [float(v.start) for v in self.OUTPUTS]
        self._calc = [float(v.start) for v in self.CALCULATED]

    def initialize(self, inputs=()):
        pass

    def do_step(self, t, h, inputs):
        pass

    def outputs(self):
        return self._out

    def calculated(self):
        return self._calc

    def get_state(self):
        return {{}}

    def set_state(self, state):
        pass


class {cls}(BlockSlave):
    """Do-nothing unit."""

    BLOCK = Null{block}
'''


def floor_units() -> list[tuple[str, Any]]:
    """``(model name, Block class)`` of the system's units, in the master's execution order
    (derived from the SSD and the units' timing, :func:`cosim.engine.schedule.execution_order`)."""
    system, infos = direct.describe(str(SSP))
    order = execution_order(system, {n: i.timing for n, i in infos.items()})
    return [(infos[n].model_name, direct.block_class(infos[n].model_name)) for n in order]


def _core_files() -> list[Path]:
    """The core package's sources (the adapter floor bundles them)."""
    return sorted(p for p in Path(hsvl1.__file__).parent.rglob("*")
                  if p.is_file() and p.suffix in (".py", ".pyx", ".toml")
                  and "__pycache__" not in p.parts)


def build_floor(variant: str) -> list[Path]:
    """Generate and build (if changed) the six do-nothing FMUs of ``variant``."""
    out = []
    BENCH_DIR.mkdir(parents=True, exist_ok=True)
    import pythonfmu

    for model, cls in floor_units():
        name = f"Null{model}" if variant == "plain" else f"NullA{model}"
        module = f"bench_floor_{variant}_{model.lower()}"
        if variant == "plain":
            variables = ([(v.name, "input", "real", float(v.start)) for v in cls.INPUTS]
                         + [(v.name, "output", "real", float(v.start)) for v in cls.OUTPUTS]
                         + [(v.name, "parameter", v.kind, (float(v.start) if v.kind == "real"
                                                            else int(v.start) if v.kind ==
                                                            "integer" else bool(v.start)))
                            for v in cls.PARAMETERS]
                         + [(v.name, "calculated", "real", float(v.start))
                            for v in getattr(cls, "CALCULATED", ())])
            text = _PLAIN.format(model=model, variables=variables, cls=name)
        else:
            text = _ADAPTER.format(model=model, module=cls.__module__, block=cls.__name__,
                                   cls=name)
        script = BENCH_DIR / f"{module}.py"
        fmu = BENCH_DIR / f"{name}.fmu"
        stamp = hashlib.sha256((text + pythonfmu.__version__).encode()).hexdigest()
        if variant == "adapter":  # the adapter variant bundles hsvl1
            for f in _core_files():
                stamp = hashlib.sha256(stamp.encode() + f.read_bytes()).hexdigest()
        stamp_file = BENCH_DIR / f"{name}.stamp"
        if fmu.exists() and stamp_file.exists() and stamp_file.read_text() == stamp:
            out.append(fmu)
            continue
        script.write_text(text)
        with tempfile.TemporaryDirectory(dir=BENCH_DIR) as tmp:
            cmd = [sys.executable, "-m", "pythonfmu", "build", "-f", str(script), "-d", tmp]
            if variant == "adapter":
                cmd.append(str(ROOT / "components" / "hsvl1"))
            env = dict(os.environ, PYTHONDONTWRITEBYTECODE="1")
            proc = subprocess.run(cmd, cwd=BENCH_DIR, env=env, capture_output=True, text=True)
            built = Path(tmp) / f"{name}.fmu"
            if proc.returncode != 0 or not built.exists():
                raise RuntimeError(f"building {name} failed:\n{proc.stdout}\n{proc.stderr}")
            os.replace(built, fmu)
        stamp_file.write_text(stamp)
        out.append(fmu)
    return out


def floor_loop(fmus: list[Path], n_steps: int) -> tuple[float, dict[str, float]]:
    """Bare fmpy loop (set inputs, doStep, get outputs per FMU per step); returns the loop's wall
    time and the per-FMU call time."""
    from fmpy import extract, read_model_description  # lazy: the report's other parts need none
    from fmpy.fmi2 import FMU2Slave

    units = []
    for path in fmus:
        md = read_model_description(str(path))
        unzip = extract(str(path), tempfile.mkdtemp(prefix="bench-floor-"))
        fmu = FMU2Slave(guid=md.guid, unzipDirectory=unzip,
                        modelIdentifier=md.coSimulation.modelIdentifier,
                        instanceName=md.modelName)
        fmu.instantiate(loggingOn=False)
        fmu.setupExperiment(startTime=0.0)
        fmu.enterInitializationMode()
        fmu.exitInitializationMode()
        ins = [v.valueReference for v in md.modelVariables
               if v.causality == "input" and v.type == "Real"]
        outs = [v.valueReference for v in md.modelVariables
                if v.causality == "output" and v.type == "Real"]
        f = fmi.raw_fmi_functions(fmu, ("fmi2SetReal", "fmi2DoStep", "fmi2GetReal"))
        units.append((md.modelName, fmu.component, f["fmi2SetReal"], f["fmi2DoStep"],
                      f["fmi2GetReal"], len(ins), (ctypes.c_uint * max(1, len(ins)))(*ins),
                      (ctypes.c_double * max(1, len(ins)))(), len(outs),
                      (ctypes.c_uint * max(1, len(outs)))(*outs),
                      (ctypes.c_double * max(1, len(outs)))(), fmu))
    h = STEP
    kernel = _floor_macro_step(units, h)
    t0 = time.perf_counter()
    if kernel is not None:
        step = kernel.step
        for k in range(n_steps):
            step(k * h)
    else:
        for k in range(n_steps):
            t = k * h
            for (_n, comp, set_real, do_step, get_real, n_in, in_vr, in_c, n_out, out_vr, out_c,
                 _f) in units:
                if n_in:
                    set_real(comp, in_vr, n_in, in_c)
                do_step(comp, t, h, 1)
                get_real(comp, out_vr, n_out, out_c)
    wall = time.perf_counter() - t0
    # per-FMU split (separate, shorter instrumented pass)
    per: dict[str, float] = {}
    pc = time.perf_counter
    m = min(n_steps, 5000)
    for (name, comp, set_real, do_step, get_real, n_in, in_vr, in_c, n_out, out_vr, out_c,
         _f) in units:
        a = pc()
        for k in range(m):
            if n_in:
                set_real(comp, in_vr, n_in, in_c)
            do_step(comp, (n_steps + k) * h, h, 1)
            get_real(comp, out_vr, n_out, out_c)
        per[name] = (pc() - a) / m
    for u in units:
        try:
            u[-1].terminate()
            u[-1].freeInstance()
        except Exception:
            pass
    return wall, per


def _floor_macro_step(units: list[tuple[Any, ...]], h: float) -> Any:
    """The floor's units in one :class:`cosim.engine._fmi_step.MacroStep` (inputs all read from one
    zero vector), or ``None`` where it is not built."""
    try:
        from cosim.engine._fmi_step import MacroStep
    except ImportError:
        return None
    import numpy as np

    width = max([u[5] for u in units] + [1])
    src = np.zeros(width)
    idx = [np.arange(max(1, u[5]), dtype=np.intp) for u in units]
    crumb = (ctypes.c_int64 * 8)()
    specs = [fmi.macro_step_entry(comp, set_real, do_step, get_real, n_in, ix, in_vr, in_c,
                                     n_out, out_vr, out_c)
             for (_n, comp, set_real, do_step, get_real, n_in, in_vr, in_c, n_out, out_vr, out_c,
                  _f), ix in zip(units, idx, strict=False)]
    return MacroStep(specs, src.ctypes.data, ctypes.addressof(crumb), h, (units, src, idx, crumb))


#: Code that loads this file as module ``b`` in a fresh ``python -c`` (no ``sys.path`` change).
_LOAD_SELF = ("import json, importlib.util as u; s = u.spec_from_file_location('run_benchmarks', "
              f"{str(Path(__file__).resolve())!r}); b = u.module_from_spec(s); "
              "s.loader.exec_module(b); ")


def _floor_code(variant: str, n_steps: int) -> str:
    fmus = build_floor(variant)
    paths = [str(f) for f in fmus]
    return (_LOAD_SELF + f"w, per = b.floor_loop([__import__('pathlib').Path(p) for p in "
            f"{paths!r}], {n_steps:d}); print(json.dumps({{'wall': w, 'per': per}}))")


def _campaign_code(n_seeds: int, t_end: float, part: int, parts: int) -> str:
    return (_LOAD_SELF + f"print(json.dumps({{'wall': b.campaign_part({n_seeds:d}, {t_end!r}, "
            f"{part:d}, {parts:d})}}))")


def _run_concurrently(codes: list[str], what: str) -> list[dict[str, Any]]:
    """Run one fresh ``python -c code`` process per entry of ``codes``, all at the same time;
    each prints one JSON line with its own ``wall`` (interpreter start excluded)."""
    procs = [subprocess.Popen([sys.executable, "-c", code], cwd=ROOT, stdout=subprocess.PIPE,
                              stderr=subprocess.PIPE, text=True) for code in codes]
    out = []
    for proc in procs:
        stdout, stderr = proc.communicate()
        if proc.returncode != 0:
            raise RuntimeError(f"{what} failed:\n{stderr[-3000:]}")
        out.append(json.loads(stdout.strip().splitlines()[-1]))
    return out


def floor_in_subprocess(variant: str, n_steps: int) -> dict[str, Any]:
    """Run :func:`floor_loop` in a fresh process (PythonFMU: one instance per module per
    process, no interference with the master's FMUs)."""
    return _run_concurrently([_floor_code(variant, n_steps)], f"floor loop ({variant})")[0]


def machine_scaling(n_steps: int, n_seeds: int, t_end: float) -> dict[str, float]:
    """What a second process gives on this machine, without dask.

    ``floor``: the floor loop alone against two copies at once (``t_alone / t_pair``).
    ``campaign``: the Monte-Carlo campaign of :func:`mc_throughput` in one plain process against
    split over two plain processes at once (``t_one / (2 t_two)``, as the dask efficiency).
    Best of 2 each.
    """
    floor = _floor_code("plain", n_steps)
    one_part = [_campaign_code(n_seeds, t_end, 0, 1)]
    two_parts = [_campaign_code(n_seeds, t_end, i, 2) for i in range(2)]

    def best(codes: list[str], what: str) -> float:
        return min(max(r["wall"] for r in _run_concurrently(codes, what)) for _ in range(2))

    return {"floor": best([floor], "floor") / best([floor, floor], "floor pair"),
            "campaign": best(one_part, "campaign") / (2.0 * best(two_parts, "campaign halves"))}


# -- 4. Monte-Carlo throughput ----------------------------------------------------------------
def mc_specs(n_seeds: int, t_end: float) -> list[RunSpec]:
    """The benchmark campaign: scenarios IV and VI, both controllers, ``n_seeds`` seeds."""
    return [spec_for(s, c, t_end, "fmi", seed=1000 + i, reduce=METRICS_ONLY)
            for i in range(n_seeds) for s in ("IV", "VI") for c in ("baseline", "augmented")]


def campaign_part(n_seeds: int, t_end: float, part: int, parts: int) -> float:
    """Wall time of runs ``part::parts`` of :func:`mc_specs`, one after the other in this
    process without dask (after one warm-up run)."""
    run_one(spec_for("VI", "augmented", 0.1, "fmi", reduce=METRICS_ONLY))
    t0 = time.perf_counter()
    for spec in mc_specs(n_seeds, t_end)[part::parts]:
        run_one(spec)
    return time.perf_counter() - t0


def mc_throughput(workers: int, n_seeds: int, t_end: float) -> float:
    """Wall time of a campaign on a fresh LocalCluster of ``workers`` processes (start excluded)."""
    from dask.distributed import Client, LocalCluster  # lazy: only this measurement needs dask

    specs = mc_specs(n_seeds, t_end)
    _quiet_dask()
    with LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                      dashboard_address=":0", silence_logs=logging.ERROR) as cluster:
        with Client(cluster) as client:
            client.wait_for_workers(workers)
            # warm every worker (imports, FMU unpacking, instantiation): steady-state throughput
            client.run(run_one, spec_for("VI", "augmented", 0.1, "fmi", reduce=METRICS_ONLY))
            t0 = time.perf_counter()
            res = execute(specs, scheduler=cluster.scheduler_address, progress=False)
            wall = time.perf_counter() - t0
    bad = [r for r in res if r.status == "error"]
    if bad:
        raise RuntimeError(f"MC run failed: {bad[0].message}")
    return wall


# -- report ------------------------------------------------------------------------------------
def unit_rows(blocks: dict[str, float], calls: dict[str, dict[str, float]], n: int,
              floors: dict[str, dict[str, Any]] | None = None
              ) -> tuple[list[str], dict[str, float]]:
    """Rows of the per-unit table (us per macro step) and their totals."""
    rows, tot = [], {"c": 0.0, "s": 0.0, "d": 0.0, "g": 0.0, "t": 0.0}
    for model, _cls in floor_units():
        name = model  # component names equal model names in the SSD
        c = blocks.get(name, 0.0) / n * 1e6
        k = calls.get(name, {"set": 0.0, "doStep": 0.0, "get": 0.0, "total": 0.0})
        s, dd, g, st = (k[x] / n * 1e6 for x in ("set", "doStep", "get", "total"))
        for key, v in (("c", c), ("s", s), ("d", dd), ("g", g), ("t", st)):
            tot[key] += v
        row = f"| {model} | {c:.1f} | {s:.1f} | {dd:.1f} | {g:.1f} | {st:.1f} | {st - c:.1f} |"
        if floors is not None:
            fp = floors["plain"]["per"].get(f"Null{model}", float("nan")) * 1e6
            fa = floors["adapter"]["per"].get(f"NullA{model}", float("nan")) * 1e6
            row += f" {fp:.1f} | {fa:.1f} |"
        rows.append(row)
    return rows, tot


def smoke(out: Path, t_end: float = 2.0) -> int:
    """Sections 1-2 on a short horizon: the instrumented real loop still runs and its numbers add
    up (every unit timed, each call inside its step, the steps inside the loop); report to
    ``out``. Returns 0, or 1 when the numbers do not add up."""
    n = int(round(t_end / STEP))
    cold_run("direct")
    cold_run("fmi")
    d_wall, _ = timed_run("direct", t_end)
    f_wall, _ = timed_run("fmi", t_end)
    blocks, calls = direct_block_times(t_end), fmi_call_times(t_end)
    rows, tot = unit_rows(blocks, calls, n)
    units = [m for m, _ in floor_units()]
    problems = [f"{m}: not timed" for m in units if m not in calls or m not in blocks]
    problems += [f"{m}: calls exceed the step" for m in units if m in calls
                 and calls[m]["set"] + calls[m]["doStep"] + calls[m]["get"] > calls[m]["total"]]
    if sum(calls[m]["total"] for m in units if m in calls) > calls["loop"]["total"]:
        problems.append("the steps exceed the loop")
    # the whole-process measurements on the same short horizon, and a 1-seed campaign
    cli = wp.cli_runs(1, t_end)
    phases = {e: wp.phases(e, t_end) for e in ("fmi", "direct")}
    campaign = wp.campaign_runs(1, t_end, engines=("fmi",))  # the machinery; direct: full run
    problems += [f"phase {k} of {e}: {v[k]!r} s" for e, v in phases.items()
                 for k, _ in wp.PHASE_ROWS if not -0.05 <= v[k] < 600.0]  # timer noise
    L = ["# Performance (smoke)", "", f"{t_end:g} s of scenario I, augmented: direct "
         f"{d_wall:.3f} s, FMI {f_wall:.3f} s; master loop {calls['loop']['total']:.3f} s.", "",
         "| unit | block compute [us] | set [us] | doStep [us] | get [us] | step [us] "
         "| FMI overhead [us] |", "|---|---|---|---|---|---|---|", *rows, "",
         f"Whole process `cosim/run.py --scenarios I --controllers augmented --no-plots "
         f"--t-end {t_end:g}`: FMI {cli['fmi'][0]:.3f} s, direct {cli['direct'][0]:.3f} s. "
         f"Campaign of 8 runs (1 seed, {wp.CAMPAIGN_SCENARIOS}, 2 workers, {t_end:g} s): FMI "
         f"{campaign['fmi']:.1f} s.", "",
         *wp.phase_table(phases, {"fmi": cli["fmi"][0], "direct": cli["direct"][0]}), "",
         *(f"problem: {p}" for p in problems)]
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text("\n".join(L) + "\n")
    log(f"wrote {out}")
    print("\n".join(L))
    return 1 if problems else 0


def _ok(flag: bool) -> str:
    return "**PASS**" if flag else "**FAIL**"


def main(argv: list[str] | None = None) -> int:
    """Run every measurement and write the report; returns 0 (targets are reported, not
    enforced)."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--t-end", type=float, default=300.0, help="horizon of scenario I [s]")
    ap.add_argument("--mc-seeds", type=int, default=3, help="seeds per scenario/controller")
    ap.add_argument("--mc-t-end", type=float, default=60.0, help="MC run horizon [s]")
    ap.add_argument("--repeat", type=int, default=5,
                    help="interleaved repetitions of the direct/FMI/floor timings and of the "
                         "whole-process runs (median and spread reported; at least 5 for the "
                         "overhead target)")
    ap.add_argument("--campaign-seeds", type=int, default=CAMPAIGN_SEEDS,
                    help="seeds of the whole-process Monte-Carlo campaign (50: the 400-run "
                         "campaign, about 5-11 minutes per engine)")
    ap.add_argument("--no-campaign", action="store_true",
                    help="skip the whole-process Monte-Carlo campaigns (the FMI one and the "
                         "scenario VI speed target)")
    ap.add_argument("--vi-runs", type=int, default=st.CAMPAIGN_RUNS,
                    help="runs of the scenario VI speed-target campaign (direct engine, "
                         f"default {st.CAMPAIGN_RUNS:,}: the target's size)")
    ap.add_argument("--quick", action="store_true", help="30-s horizon, tiny MC")
    ap.add_argument("--smoke", action="store_true",
                    help="2-s horizon, sections 1-2 and the whole-process runs (one each, a "
                         "1-seed campaign) only, into build/bench/ (under a minute; a check that "
                         "the instrumentation still fits the master)")
    ap.add_argument("--out", default=None, help=f"report file (default {OUT_FILE})")
    args = ap.parse_args(argv)
    if args.quick:
        args.t_end, args.mc_seeds, args.mc_t_end, args.repeat = 30.0, 1, 10.0, 1
        args.campaign_seeds = 1
    if not SSP.exists():
        print(f"{SSP} missing: run `make fmus`", file=sys.stderr)
        return 2
    if args.repeat < 1 or args.campaign_seeds < 1 or args.vi_runs < 1:
        print("run_benchmarks.py: --repeat, --campaign-seeds and --vi-runs must be >= 1",
              file=sys.stderr)
        return 2
    if args.smoke:
        return smoke(Path(args.out) if args.out else BENCH_DIR / "performance-smoke.md")
    args.out = args.out or str(OUT_FILE)
    n = int(round(args.t_end / STEP))
    load0 = os.getloadavg()

    log("floor FMUs (build if needed) ...")
    build_floor("plain")
    build_floor("adapter")
    d_cold, f_cold = cold_run("direct"), cold_run("fmi")
    d_walls, f_walls = [], []
    floor_runs: dict[str, list[dict[str, Any]]] = {"plain": [], "adapter": []}
    for rep in range(args.repeat):  # interleaved (slow drifts of the machine hit all alike);
        log(f"direct engine, FMI co-simulation (scenario I, {args.t_end:g} s) and floor loops "
            f"({rep + 1}/{args.repeat}) ...")  # the minimum is the least disturbed run
        w, d_res = timed_run("direct", args.t_end)
        d_walls.append(w)
        w, f_res = timed_run("fmi", args.t_end)
        f_walls.append(w)
        for v in ("plain", "adapter"):
            floor_runs[v].append(floor_in_subprocess(v, n))
    d_wall, f_wall = min(d_walls), min(f_walls)
    identical = d_res.data.tobytes() == f_res.data.tobytes()
    floors = {v: min(runs, key=lambda r: r["wall"]) for v, runs in floor_runs.items()}
    log("instrumented runs ...")
    blocks = direct_block_times(args.t_end)
    calls = fmi_call_times(args.t_end)
    log(f"Monte-Carlo throughput ({args.mc_seeds} seeds x IV,VI x 2 controllers, "
        f"{args.mc_t_end:g} s) ...")
    mc_walls: dict[int, list[float]] = {1: [], 2: []}
    for _rep in range(max(1, args.repeat - 1)):  # interleaved; the minimum of each is reported
        for workers in (1, 2):
            mc_walls[workers].append(mc_throughput(workers, args.mc_seeds, args.mc_t_end))
    t1, t2 = min(mc_walls[1]), min(mc_walls[2])
    log("machine scaling (1 vs 2 concurrent processes, no dask) ...")
    scaling = machine_scaling(min(n, 30000), args.mc_seeds, args.mc_t_end)
    cli_t_end = None if args.t_end == 300.0 else args.t_end
    log(f"whole processes: cosim/run.py scenario I, FMI and direct ({args.repeat} each) ...")
    cli = wp.cli_runs(args.repeat, cli_t_end)
    log("whole process taken apart (phases) ...")
    phases = {e: wp.phases(e, cli_t_end) for e in ("fmi", "direct")}
    log(f"60-s Jacobi system: fmpy's SSP runner and the FMI master ({args.repeat} each) ...")
    ssp_pair = st.ssp_runner_pair(args.repeat)
    campaign: dict[str, float] = {}
    vi: Any = None  # speed_targets.CampaignReading once measured
    if not args.no_campaign:
        log(f"whole-process campaign: {args.campaign_seeds} seeds x {wp.CAMPAIGN_SCENARIOS} x 2 "
            "controllers, 2 workers, FMI (minutes) ...")
        campaign = wp.campaign_runs(args.campaign_seeds, engines=("fmi",))
        log(f"scenario VI campaign, {args.vi_runs:,} runs, direct engine, 2 workers (minutes to "
            "an hour) ...")
        vi = st.vi_campaign(args.vi_runs)
    load1 = os.getloadavg()
    # the loop the direct runs above took: the compiled one where it is switched on and built
    # (cosim.engine.direct.COMPILED_LOOP; every unit of this system has a kernel)
    import importlib.util

    compiled = (getattr(direct, "COMPILED_LOOP", False) and not os.environ.get("HSVL1_PURE_PYTHON")
                and importlib.util.find_spec("cosim.engine._direct_loop") is not None)
    loop_kind = "compiled loop" if compiled else "Python loop"

    n_units = 6
    overhead_total = f_wall - d_wall
    overhead_us = overhead_total / n_units / n * 1e6
    floor_us = {v: f["wall"] / n_units / n * 1e6 for v, f in floors.items()}
    floor_variant = min(floor_us, key=floor_us.get)
    floor = floor_us[floor_variant]
    rtf = args.t_end / f_wall
    eff = t1 / (2.0 * t2)
    n_mc = args.mc_seeds * 4
    ratios = []  # per interleaved repetition: (FMI - direct) per FMU per step / floor
    for r in range(args.repeat):
        fl = min(floor_runs[v][r]["wall"] for v in floor_runs) / n_units / n * 1e6
        ratios.append((f_walls[r] - d_walls[r]) / n_units / n * 1e6 / fl)
    ratio_med, ratio_lo, ratio_hi = wp.median_spread(ratios)
    pass_overhead = ratio_med <= TARGET_OVERHEAD_RATIO
    cli_fmi, cli_fmi_lo, cli_fmi_hi = wp.median_spread(cli["fmi"])
    cli_dir, cli_dir_lo, cli_dir_hi = wp.median_spread(cli["direct"])
    cli_rtf = args.t_end / cli_fmi
    pass_cli = cli_rtf >= TARGET_CLI_RTF
    n_campaign = args.campaign_seeds * 8
    pass_rtf = rtf >= TARGET_RTF
    pass_eff = eff >= TARGET_EFFICIENCY

    L: list[str] = []
    L += ["# Performance", "",
          f"Measured by `benchmarks/run_benchmarks.py` ({'quick' if args.quick else 'full'}) on "
          f"{platform.node()} ({os.cpu_count()} cores, {platform.processor() or platform.machine()}"
          f", Python {platform.python_version()}), {time.strftime('%Y-%m-%d %H:%M')}. Load "
          f"average before/after: {load0[0]:.2f} / {load1[0]:.2f} (other processes on the machine "
          "disturb every number here). Vehicle kernel: "
          f"{'compiled (`hsvl1._rk4_kernel`)' if vehicle_kernel == 'compiled' else 'pure Python'}"
          ".", "",
          "## Speed targets (docs/benchmarks.md, \"Speed targets\")", "",
          *st.target_rows(d_wall, cli_fmi,
                          (n_campaign * 300.0 / campaign["fmi"]) if campaign else None, vi,
                          ssp_pair, min(f["wall"] for f in floors.values()) / n * 1e6,
                          d_wall / n * 1e6, loop_kind), "",
          *(["The scenario VI campaign was not run (`--no-campaign`).", ""] if vi is None
            else []),
          "## Earlier targets", "",
          "| target | measured | required | result |", "|---|---|---|---|",
          f"| FMI overhead per FMU per macro step vs floor (median of {args.repeat} "
          f"interleaved repetitions) | {ratio_med:.2f} x floor (spread {ratio_lo:.2f}-"
          f"{ratio_hi:.2f}) | <= {TARGET_OVERHEAD_RATIO} x floor | {_ok(pass_overhead)} |",
          f"| whole process `cosim/run.py --scenarios I --controllers augmented --no-plots` "
          f"({args.t_end:g} s, FMI, median of {args.repeat}) | {cli_rtf:.1f} x real time "
          f"({cli_fmi:.2f} s) | >= {TARGET_CLI_RTF:g} x | {_ok(pass_cli)} |",
          *([f"| whole-process campaign, {n_campaign} runs of 300 s, 2 workers, FMI | "
             f"{campaign['fmi']:.1f} s ({n_campaign * 300.0 / campaign['fmi']:.0f} simulated s "
             f"per wall s) | <= {TARGET_CAMPAIGN_S:g} s (400 runs) | "
             f"{_ok(campaign['fmi'] <= TARGET_CAMPAIGN_S and n_campaign == 400)} |"]
            if campaign else []),
          f"| scenario I, {args.t_end:g} s, co-simulation | {rtf:.1f} x real time "
          f"({f_wall:.2f} s) | >= {TARGET_RTF:g} x | {_ok(pass_rtf)} |",
          f"| 2-worker Monte-Carlo efficiency t1/(2 t2) | {eff:.2f} | >= {TARGET_EFFICIENCY} | "
          f"{_ok(pass_eff)} |", "",
          f"## Direct engine vs FMI co-simulation (scenario I, augmented, {args.t_end:g} s, "
          f"{n} macro steps)", "",
          "| engine | wall [s] | macro steps/s | real-time factor | cold start [s] |",
          "|---|---|---|---|---|",
          f"| direct (in-process core blocks) | {d_wall:.3f} | {n / d_wall:,.0f} | "
          f"{args.t_end / d_wall:.1f} | {d_cold:.2f} |",
          f"| FMI (fmpy, six PythonFMU FMUs) | {f_wall:.3f} | {n / f_wall:,.0f} | {rtf:.1f} | "
          f"{f_cold:.2f} |", "",
          f"Ratio FMI / direct: **{f_wall / d_wall:.2f}**. FMI minus direct: {overhead_total:.3f} s"
          f" = {overhead_us:.2f} us per FMU per macro step ({overhead_us / floor:.2f} x the "
          f"fastest floor run, {floor:.2f} us, {floor_variant}; the direct engine's own Python "
          "step per block, input gather and output copy, is in the subtracted term, so the "
          "ratio can fall below 1). The two engines' logged outputs are "
          f"{'identical bit for bit' if identical else 'NOT identical'}. Wall times are of the "
          f"fastest of {args.repeat} interleaved runs (all: direct "
          + ", ".join(f"{w:.2f}" for w in d_walls) + "; FMI "
          + ", ".join(f"{w:.2f}" for w in f_walls)
          + " s; floor loops, each in a fresh process: plain "
          + ", ".join(f"{r['wall']:.2f}" for r in floor_runs["plain"]) + ", adapter "
          + ", ".join(f"{r['wall']:.2f}" for r in floor_runs["adapter"])
          + " s), after a 1-s warm-up run in the same process (cold start: imports, FMU "
          "unpacking, instantiation, trim and L1 design of that first run).", "",
          "## Where the co-simulation's time goes (per macro step)", "",
          "Block compute: the core block's `do_step` in an instrumented direct run. FMI calls: "
          "wall time of the unit's `fmi2SetReal`, `fmi2DoStep` and `fmi2GetReal` and of its "
          "whole step (`step`: the calls plus the input gather and status checks) in an FMI run "
          "of the master's real loop, timed around its real step functions (the timers add "
          "about 0.3 us per call; this one run uses the master's Python step of each unit, "
          "which the timers need, every other run the compiled macro step "
          "`cosim.engine._fmi_step`). "
          "FMI overhead = step - compute. Floor: the same three calls on the do-nothing FMU "
          "with the same variables (bare fmpy loop; its whole-loop time through the same "
          "compiled macro step as the master, its per-unit split through ctypes).", "",
          "| unit | block compute [us] | set [us] | doStep [us] | get [us] | step [us] "
          "| FMI overhead [us] | floor plain [us] | floor adapter [us] |",
          "|---|---|---|---|---|---|---|---|---|"]
    rows, tot = unit_rows(blocks, calls, n, floors)
    L += rows
    L += [f"| **all six** | {tot['c']:.1f} | {tot['s']:.1f} | {tot['d']:.1f} | {tot['g']:.1f} "
          f"| {tot['t']:.1f} | {tot['t'] - tot['c']:.1f} | "
          f"{floors['plain']['wall'] / n * 1e6:.1f} (loop) | "
          f"{floors['adapter']['wall'] / n * 1e6:.1f} (loop) |", "",
          f"The master's `run_loop` took {calls['loop']['total'] / n * 1e6:.1f} us per macro step "
          "in the instrumented run (timers included).", "",
          f"Per macro step: FMI run {f_wall / n * 1e6:.1f} us, direct run {d_wall / n * 1e6:.1f} "
          f"us, of which block compute {tot['c']:.1f} us; the rest of the direct run "
          f"({d_wall / n * 1e6 - tot['c']:.1f} us) is the loop itself (input gather, output "
          "copy, logging row, envelope checks). Floor loops (six FMUs, per macro step): plain "
          f"{floors['plain']['wall'] / n * 1e6:.1f} us, adapter "
          f"{floors['adapter']['wall'] / n * 1e6:.1f} us.", "",
          "## Whole processes, as a user runs them", "",
          "Fresh processes of `cosim/run.py`, timed from outside (interpreter start, imports, "
          "FMU unpacking, the run in its forked child, time series and tables written), "
          f"FMI and `--engine direct` interleaved, {args.repeat} of each.", "",
          "| command | engine | wall, median [s] | spread [s] | real-time factor |",
          "|---|---|---|---|---|",
          f"| `cosim/run.py --scenarios I --controllers augmented --no-plots` | FMI | "
          f"{cli_fmi:.3f} | {cli_fmi_lo:.3f}-{cli_fmi_hi:.3f} | {args.t_end / cli_fmi:.1f} |",
          f"| same, `--engine direct` | direct | {cli_dir:.3f} | {cli_dir_lo:.3f}-"
          f"{cli_dir_hi:.3f} | {args.t_end / cli_dir:.1f} |", "",
          *([f"Campaign `cosim/run.py --monte-carlo {args.campaign_seeds} --scenarios "
             f"{wp.CAMPAIGN_SCENARIOS} --controllers baseline,augmented --workers 2` "
             f"({n_campaign} runs of 300 s, box plots included), one process each:", "",
             "| engine | wall [s] | runs/min | simulated s per wall s |", "|---|---|---|---|",
             *(f"| {e} | {w:.1f} | {n_campaign / w * 60:.1f} | {n_campaign * 300.0 / w:.0f} |"
               for e, w in campaign.items()), ""] if campaign else
            ["Campaign: not measured (`--no-campaign`).", ""]),
          "### Where the whole process's time goes (scenario I, one fresh process per engine)",
          "",
          "The single run taken apart in a fresh process, each phase through the functions the "
          "command calls (`benchmarks/whole_process.py`); for the direct engine the units' "
          "imports fall in planning, where the core blocks are loaded. Stepping of the FMI "
          "engine is the compiled macro step (`cosim.engine._fmi_step`).", "",
          *wp.phase_table(phases, {"fmi": cli_fmi, "direct": cli_dir}), "",
          "## Monte-Carlo throughput", "",
          f"Campaign: scenarios IV and VI x baseline/augmented x {args.mc_seeds} seeds = "
          f"{n_mc} runs of {args.mc_t_end:g} s (metrics only), FMI engine, fresh LocalCluster "
          "(cluster start excluded; every worker is warmed with one 0.1-s run first, so this is "
          "the "
          "steady-state throughput of workers that keep their FMU instances).", "",
          "| workers | wall [s] | runs/min | simulated s per wall s |", "|---|---|---|---|",
          f"| 1 | {t1:.2f} | {n_mc / t1 * 60:.1f} | {n_mc * args.mc_t_end / t1:.0f} |",
          f"| 2 | {t2:.2f} | {n_mc / t2 * 60:.1f} | {n_mc * args.mc_t_end / t2:.0f} |", "",
          f"Efficiency t1 / (2 t2) = **{eff:.2f}** (fastest of {len(mc_walls[1])} interleaved "
          f"campaigns each; all: 1 worker {', '.join(f'{w:.2f}' for w in mc_walls[1])} s, "
          f"2 workers {', '.join(f'{w:.2f}' for w in mc_walls[2])} s).", "",
          "For reference, what the machine itself gives a second process, without dask (best "
          "of 2 each): the "
          "same campaign run in one plain process against split over two plain processes at "
          f"once, t_one / (2 t_two) = **{scaling['campaign']:.2f}**; the floor loop (six "
          "do-nothing FMUs, the FMI call path) alone against two copies at once, t_alone / "
          f"t_pair = **{scaling['floor']:.2f}**. The execution layer adds little where the dask "
          "efficiency is close to the first number; all three vary from run to run with the "
          "load on the host of this virtual machine.",
          ""]
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text("\n".join(L))
    log(f"wrote {out}")
    print("\n".join(L[:12]))
    return 0


if __name__ == "__main__":
    sys.exit(main())
