"""``--engine direct``: the same core blocks in one process, without FMI.

The wiring comes from the same SSD as the FMI engine; each component's source FMU name (its model
name) is mapped to a core :class:`hsvl1.block.Block` class through the unit's ``unit.toml``
(``components/<ModelName>/``, see :mod:`cosim.system.declarations`), so no model is named here. The
schedule, the initialization sweeps and the loop are those of :mod:`cosim.engine.schedule`, so in
Gauss-Seidel mode the two engines hand the same doubles to the same arithmetic in the same order and
agree bit for bit (provided the FMU adapters forward values unchanged).

Where every block offers a compiled kernel (:meth:`BlockDriver.unit_kernel`), the steps run in
the compiled loop :mod:`cosim.engine._direct_loop` (cosim/README.md, "The compiled direct loop"),
bit-identical to the Python loop; a system with a unit without one (a block of your own, an
override through ``RunSpec.blocks``) runs the Python loop, and the engine says so once per batch
and reason (logger ``cosim.engine.direct``; ``info["direct_loop"]`` of every run).
"""

from __future__ import annotations

import ctypes
import hashlib
import logging
import mmap
import time as _time
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np

from cosim.common.types import DIVERGED_LOG_CATEGORY, RunResult, RunSpec, StartValue
from cosim.engine import breadcrumb
from cosim.engine.schedule import (
    CompiledLoop,
    Schedule,
    Setup,
    Starts,
    StepError,
    UnitInfo,
    UnitSlots,
    build_schedule,
    envelope_indices,
    resolve_start_values,
    simulate,
)
from cosim.system import declarations
from cosim.system.ssp import Component, SystemDescription, load_system

log = logging.getLogger("cosim.engine.direct")

#: Use the compiled loop (:mod:`cosim.engine._direct_loop`) where it is built and every unit has a
#: compiled kernel; ``False``: the Python loop (the same results; tests compare the two).
COMPILED_LOOP = True

class _Reported:
    """The fallback reasons already reported, in an anonymous shared page (as
    :mod:`cosim.engine.breadcrumb`'s): the page is made when this module is imported, so the run
    children a batch forks share it, and each reason is reported once per batch rather than
    once per run (a dask worker, its own process, reports once)."""

    _SLOTS = 512

    def __init__(self) -> None:
        self._mm = mmap.mmap(-1, 8 * self._SLOTS)  # MAP_SHARED | MAP_ANONYMOUS
        self._words = (ctypes.c_uint64 * self._SLOTS).from_buffer(self._mm)

    @staticmethod
    def _key(why: str) -> int:
        return int.from_bytes(hashlib.blake2b(why.encode(), digest_size=8).digest(), "big") | 1

    def add(self, why: str) -> bool:
        """Mark ``why`` reported; False if it already was (a full page reports every time)."""
        key = self._key(why)
        for i in range(self._SLOTS):
            word = self._words[i]
            if word == key:
                return False
            if word == 0:
                self._words[i] = key
                return True
        return True

    def clear(self) -> None:
        """Forget every reason (tests)."""
        ctypes.memset(ctypes.addressof(self._words), 0, 8 * self._SLOTS)


#: The fallbacks already reported (one message each per batch).
_REPORTED = _Reported()


def block_class(model_name: str, overrides: Mapping[str, str] | None = None) -> type[Any]:
    """Import the core block class of ``model_name`` (``overrides``, else its ``unit.toml``;
    see :mod:`cosim.system.declarations`). The class is duck-typed (``INPUTS``, ``OUTPUTS``,
    ``PARAMETERS``, ``do_step``, ...: :class:`BlockDriver`), as the master names no model.

    Raises
    ------
    ConfigError
        If none is declared or it cannot be imported.
    """
    return declarations.import_core(declarations.core_target(model_name, overrides), model_name)


def unit_info(component: Component, overrides: Mapping[str, str] | None = None) -> UnitInfo:
    """:class:`UnitInfo` of a component from its core block's declarations and its timing
    (``unit.toml``, else the SSD annotation, else sampled; :mod:`cosim.system.declarations`)."""
    cls = block_class(component.model_name, overrides)
    # the unit.toml's timing belongs to its core block: an override brings none (SSD or sampled)
    decl = (None if (overrides or {}).get(component.model_name)
            else declarations.find_declaration(component.model_name))
    timing = declarations.resolve_timing(component, decl.timing if decl is not None else "",
                                  f"unit.toml of {component.model_name}")
    params = {p.name: p.kind for p in cls.PARAMETERS}
    params.update({v.name: "real" for v in cls.INPUTS})
    bounds = {v.name: b for v in (*cls.PARAMETERS, *cls.INPUTS)
              if (b := (getattr(v, "min", None), getattr(v, "max", None))) != (None, None)}
    return UnitInfo(component.name, component.model_name,
                    tuple(v.name for v in cls.INPUTS), tuple(float(v.start) for v in cls.INPUTS),
                    tuple(v.name for v in cls.OUTPUTS),
                    tuple(v.name for v in getattr(cls, "CALCULATED", ())), params, bounds,
                    timing, component.link)


def describe(ssp: str, overrides: Mapping[str, str] | None = None
             ) -> tuple[SystemDescription, dict[str, UnitInfo]]:
    """The full system of ``ssp`` and each component's :class:`UnitInfo` (FMUs not needed)."""
    system = load_system(ssp, require_fmus=False)
    return system, {c.name: unit_info(c, overrides) for c in system.components}


class BlockDriver:
    """Drives one core block with the :mod:`cosim.engine.schedule` driver protocol.

    Parameters
    ----------
    slots : UnitSlots
    cls : type
        The block class.
    parameters : mapping
        Parameter values (inputs excluded).
    """

    def __init__(self, slots: UnitSlots, cls: type, parameters: Mapping[str, StartValue]) -> None:
        self.slots = slots
        self.name = slots.info.name
        self.cls = cls
        self.parameters = dict(parameters)
        self.block = self._build(self.parameters)
        self._visited = False

    def _build(self, parameters: Mapping[str, StartValue]) -> Any:
        breadcrumb.current().mark(self.name, "building the block")
        try:
            return self.cls(parameters)
        except Exception as exc:
            raise StepError(f"{self.name}: building the block failed ({exc})", self.name, 0.0,
                            "__init__") from None

    def init_visit(self, sig: np.ndarray) -> None:
        """Build a fresh block (with linked parameters) and initialize it from the current inputs.

        This mirrors the FMU adapter, which re-creates and re-initializes its block whenever a
        value is read in initialization mode after a set; the block's random generators, filters
        and trim therefore start from the same place in both engines.
        """
        s = self.slots
        if s.param_links:
            self.parameters.update({p: float(sig[i]) for p, i in s.param_links})
        if self._visited:
            self.block = self._build(self.parameters)
        self._visited = True
        breadcrumb.current().mark(self.name, "initialize")
        try:
            self.block.initialize(sig[s.in_idx].tolist())
            sig[s.out_start:s.out_stop] = self.block.outputs()
            if s.info.calculated:
                sig[s.calc_start:s.calc_stop] = self.block.calculated()
        except Exception as exc:
            raise StepError(f"{self.name}: initialize failed ({exc})", self.name, 0.0,
                            "initialize") from None

    def stepper(self, src: np.ndarray, sig: np.ndarray, h: float) -> Callable[[float], None]:
        """``step(t)``: ``do_step(t, h, inputs from src)``, outputs into ``sig``."""
        do_step, outputs = self.block.do_step, self.block.outputs
        idx = self.slots.in_idx
        a, z = self.slots.out_start, self.slots.out_stop
        name = self.name
        take = src.take
        crumb = breadcrumb.current()
        ci, c_step = crumb.ints, breadcrumb.where(crumb.unit_id(name), "do_step")

        def step(t: float) -> None:
            ci[0] = c_step
            try:
                do_step(t, h, take(idx).tolist())
            except Exception as exc:
                diverged = getattr(exc, "log_category", None) == DIVERGED_LOG_CATEGORY
                raise StepError(f"{name}: do_step at t = {t:.2f} s failed: {exc}", name, t,
                                "do_step", diverged) from None
            sig[a:z] = outputs()
        return step


    def unit_kernel(self) -> Any:
        """The block's compiled step for :mod:`cosim.engine._direct_loop` (a capsule, see
        there), or ``None`` where it has none (a block without ``unit_kernel``, or one that
        answers ``None``)."""
        offer = getattr(self.block, "unit_kernel", None)
        return offer() if callable(offer) else None


class _Blocks:
    """The direct engine's :class:`~cosim.engine.schedule.EngineUnits`: one
    :class:`BlockDriver` per unit, built from its start values."""

    def __init__(self, overrides: Mapping[str, str]) -> None:
        self.overrides = overrides
        self.drivers: list[BlockDriver] = []

    def prepare(self, sched: Schedule, starts: Starts, sig: np.ndarray, t_end: float,
                info: dict[str, Any]) -> list[BlockDriver]:
        for slots in sched.units:
            ui = slots.info
            cls = block_class(ui.model_name, self.overrides)
            params = {k: v for k, v in starts[ui.name].items() if k not in ui.inputs}
            self.drivers.append(BlockDriver(slots, cls, params))
        return self.drivers

    def started(self) -> None:
        """Nothing to do: a block has no initialization mode."""

    def steppers(self, src: np.ndarray, sig: np.ndarray, h: float,
                 jacobi: bool) -> list[Callable[[float], None]]:
        return [d.stepper(src, sig, h) for d in self.drivers]

    def compiled_loop(self, sched: Schedule, sig: np.ndarray, prev: np.ndarray | None,
                      data: np.ndarray, spec: RunSpec, info: dict[str, Any]
                      ) -> CompiledLoop | None:
        """The compiled loop of this run, or ``None`` for the Python loop (the reason in
        ``info["direct_loop"]``, and once per process in the log)."""
        if not COMPILED_LOOP:
            info["direct_loop"] = "python (switched off)"
            return None
        try:
            from cosim.engine._direct_loop import DirectLoop
        except ImportError:
            self._fallback(info, "the compiled loop cosim.engine._direct_loop is not built for "
                           "this Python")
            return None
        capsules = [d.unit_kernel() for d in self.drivers]
        lacking = [d.name for d, c in zip(self.drivers, capsules, strict=True) if c is None]
        if lacking:
            self._fallback(info, "no compiled kernel for " + ", ".join(
                f"{d.name} ({declarations.core_target(d.slots.info.model_name, self.overrides)})"
                for d in self.drivers if d.name in lacking))
            return None
        crumb = breadcrumb.current()
        units = [(c, d.slots.in_idx, d.slots.out_start, len(d.slots.info.outputs),
                  d.slots.info.link and prev is not None,
                  breadcrumb.where(crumb.unit_id(d.name), "do_step"))
                 for d, c in zip(self.drivers, capsules, strict=True)]
        checks = [(i, j, limit) for _, i, j, limit in envelope_indices(sched, spec.envelope)]
        try:
            loop = DirectLoop(units, sig, prev, data, sched.n_sampled, checks,
                              ctypes.addressof(crumb.ints), spec.step,
                              (self.drivers, capsules, sig, prev, data, crumb))
        except ValueError as exc:   # a kernel that does not fit its unit's slots
            self._fallback(info, f"the compiled loop refused the system ({exc})")
            return None
        info["direct_loop"] = "compiled"
        return loop

    def _fallback(self, info: dict[str, Any], why: str) -> None:
        """Record (and, once per process, log) that this run steps in the Python loop."""
        info["direct_loop"] = f"python ({why})"
        if _REPORTED.add(why):
            log.warning("direct engine: %s; this system steps in the Python loop (the same "
                        "results, several times slower)", why)

    def finish(self) -> None:
        """Nothing to release."""

    def messages(self) -> list[str]:
        return []


def setup(spec: RunSpec) -> Setup:
    """One simulation with the core blocks in this process, set up for
    :func:`cosim.engine.schedule.simulate` (same contract as :func:`cosim.engine.fmi.setup`)."""
    wall0 = _time.perf_counter()
    spec.n_steps()  # a horizon that is not a whole number of steps is refused before any loading
    full = load_system(spec.ssp, require_fmus=False)
    system = full.without(spec.drop)
    kept = {c.name for c in system.components}
    dropped = {x for c in full.components if c.name not in kept for x in (c.name, c.model_name)}
    infos = {c.name: unit_info(c, spec.blocks) for c in system.components}
    sched = build_schedule(system, infos, spec.order)
    starts = resolve_start_values(system, infos, spec.start_values, spec.seed,
                                  ignore=tuple(dropped))
    info: dict[str, Any] = {"engine": "direct", "scheme": spec.scheme, "seed": spec.seed,
                            "start_values": {c: dict(v) for c, v in starts.items() if v},
                            "blocks": {c: declarations.core_target(infos[c].model_name, spec.blocks)
                                       for c in infos}}
    return Setup(sched, starts, _Blocks(spec.blocks), info, wall0)


def run(spec: RunSpec, progress: Callable[[int], None] | None = None) -> RunResult:
    """Run one simulation with the core blocks in this process (same contract as
    :func:`cosim.engine.fmi.run`): :func:`setup`, then :func:`cosim.engine.schedule.simulate`."""
    return simulate(spec, setup(spec), progress)
