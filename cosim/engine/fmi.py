"""The FMI engine: one fmpy ``FMU2Slave`` per component, fixed step, Gauss-Seidel or Jacobi.

Per process, every FMU is extracted once (:func:`extract_fmu`), every system keeps its FMU
instances (:func:`get_engine`), and later runs reuse them through ``fmi2Reset``, which is what a
Monte-Carlo worker needs. Instances are created with logging on; FMU messages go to the Python
logger ``cosim.fmu`` and warnings/errors are kept with the run's result.

The per-step loop is lean: every unit makes one ``fmi2SetReal`` (inputs gathered into a
preallocated buffer), one ``fmi2DoStep`` and one ``fmi2GetReal`` that writes the outputs straight
into the signal vector. In the Gauss-Seidel scheme the calls of all units are made by one compiled
macro step (:func:`macro_stepper`, :mod:`cosim.engine._fmi_step`) on the function pointers fmpy
resolved; in the Jacobi scheme, or where that module is not built, by each unit's Python step
(:meth:`FmuUnit.stepper`, ctypes): the same calls with the same arguments. A status other than
OK/warning (including ``fmi2Discard`` from ``doStep``) stops the run as an error naming the
component, the time and the call.
"""

from __future__ import annotations

import ctypes
import functools
import logging
import threading
import time as _time
from collections.abc import Callable, Mapping
from contextlib import suppress
from pathlib import Path
from typing import Any

import numpy as np

from cosim.common.types import DIVERGED_LOG_CATEGORY, ConfigError, RunResult, RunSpec, StartValue
from cosim.engine import breadcrumb
from cosim.engine.schedule import (
    Schedule,
    Setup,
    Starts,
    StepError,
    UnitInfo,
    UnitSlots,
    build_schedule,
    resolve_start_values,
    simulate,
)
from cosim.system import declarations
from cosim.system.archives import Archive, InputError
from cosim.system.ssp import Component, SSPError, SystemDescription, load_system, process_temp_dir
from cosim.system.unpack_cache import unpacked

log = logging.getLogger("cosim.engine.fmi")
fmu_log = logging.getLogger("cosim.fmu")

_STATUS = ("ok", "warning", "discard", "error", "fatal", "pending")
#: log category of a unit whose state would become non-finite (bytes, as the logger receives it)
_DIVERGED_CATEGORY = DIVERGED_LOG_CATEGORY.encode()  # cosim.common.types: the convention
_LEVEL = (logging.DEBUG, logging.WARNING, logging.WARNING, logging.ERROR, logging.CRITICAL,
          logging.INFO)
_KIND = {"Real": "real", "Integer": "integer", "Boolean": "boolean"}


def _status_name(status: int) -> str:
    """``"discard"`` for the FMI status 2 (the number itself for one FMI 2 does not define)."""
    return _STATUS[status] if 0 <= status < len(_STATUS) else str(status)

#: PythonFMU's own text for an exception it caught; never shown without the unit's reason.
_GENERIC = ("PyObject_CallMethod\nunknown error", "PyObject_CallMethod unknown error")

_LOCK = threading.RLock()
#: Instance name -> unit, for the FMI logger. fmpy's native logger proxy (``addLoggerProxy``)
#: keeps one Python logger for the whole process (the last registered), so every unit's callback
#: dispatches on the ``instanceName`` the FMU passes instead of on the closure it was made in.
#: Instance names are therefore unique in the process (:func:`_unique_instance_name`): two FMUs
#: whose components share a name (two systems run by one script) must not swap messages.
_BY_INSTANCE: dict[str, FmuUnit] = {}
_EXTRACTED: dict[tuple[str, int, int], tuple[Path, Any]] = {}
_ENGINES: dict[tuple[Any, ...], FmiEngine] = {}
_UNITS: dict[str, FmuUnit] = {}


def _unique_instance_name(name: str) -> str:
    """``name``, or ``name#2``, ``name#3``, ... if an instance of this process has it already."""
    with _LOCK:
        candidate, k = name, 1
        while candidate in _BY_INSTANCE:
            k += 1
            candidate = f"{name}#{k}"
        return candidate


def extract_fmu(path: Path, label: str | None = None) -> tuple[Path, Any]:
    """Extract ``path`` once per process (and once per user for the same archive contents,
    :mod:`cosim.system.unpack_cache`); return ``(unzip directory, model description)``.

    Parameters
    ----------
    path : Path
        The FMU file (for an SSP: inside the SSP's temporary extraction directory).
    label : str, optional
        How messages name the FMU (e.g. ``"x.ssp: resources/Foo.fmu (component Foo)"``);
        default: ``path``.

    Raises
    ------
    ConfigError
        If the FMU cannot be read or is not an FMI 2.0 co-simulation FMU.
    """
    # fmpy is imported where an FMU is first opened (here, FmuUnit): a process of the direct
    # engine never loads it, and the CLI's option checks start without it
    from fmpy import read_model_description

    where = label or str(path)
    st = path.stat()
    key = (str(path.resolve()), st.st_mtime_ns, st.st_size)
    with _LOCK:
        if key not in _EXTRACTED:
            try:  # regular file, limits (cosim.system.archives): before fmpy reads any member
                Archive(path, where).close()
            except InputError as exc:
                raise ConfigError(str(exc)) from None
            except Exception:  # a damaged archive: fmpy's message below names it
                pass
            try:
                md = read_model_description(str(path))
            except Exception as exc:  # fmpy raises plain Exceptions for bad archives
                why = " ".join(str(exc).split())
                raise ConfigError(f"{where}: not a readable FMU, the archive is corrupt or "
                                  f"incomplete ({why})") from None
            if md.fmiVersion != "2.0" or md.coSimulation is None:
                raise ConfigError(f"{where}: not an FMI 2.0 co-simulation FMU")
            try:
                unzip = unpacked(path, f"{path.stem}-",
                                 lambda: process_temp_dir(f"hsvl1-{path.stem}-"), label=where)
            except InputError as exc:  # beyond a limit, or a write failed (a full disk)
                raise ConfigError(str(exc)) from None
            except Exception as exc:  # a damaged member (CRC, truncated data)
                why = " ".join(str(exc).split())
                raise ConfigError(f"{where}: the FMU archive is corrupt ({type(exc).__name__}: "
                                  f"{why})") from None
            _EXTRACTED[key] = (unzip, md)
        return _EXTRACTED[key]


def _label(component: Component, origin: Path | None) -> str:
    """How messages name a component's FMU: by its name in the SSP, not a temporary path."""
    where = f"{origin}: " if origin is not None else ""
    return f"{where}{component.source} (component {component.name})"


def unit_info(component: Component, origin: Path | None = None) -> UnitInfo:
    """:class:`UnitInfo` of a component from its FMU's model description (``origin``: the SSP,
    for messages); the timing from its vendor annotation, else the SSD
    (:mod:`cosim.system.declarations`)."""
    label = _label(component, origin)
    unzip, md = extract_fmu(component.path, label)
    timing = declarations.resolve_timing(
        component, declarations.fmu_timing(unzip / "modelDescription.xml"), label)
    inputs, starts, outputs, calc = [], [], [], []
    params: dict[str, str] = {}
    bounds: dict[str, tuple[float | None, float | None]] = {}
    for v in md.modelVariables:
        kind = _KIND.get(v.type)
        if v.causality == "input" and kind == "real":
            inputs.append(v.name)
            starts.append(float(v.start) if v.start is not None else 0.0)
        elif v.causality == "output" and kind == "real":
            outputs.append(v.name)
        elif v.causality == "calculatedParameter" and kind == "real":
            calc.append(v.name)
        if v.causality in ("parameter", "input") and v.variability != "constant" and kind:
            params[v.name] = kind
            if v.min is not None or v.max is not None:
                bounds[v.name] = (_bound(v.min), _bound(v.max))
    return UnitInfo(component.name, md.modelName or component.model_name, tuple(inputs),
                    tuple(starts), tuple(outputs), tuple(calc), params, bounds, timing,
                    component.link)


def _bound(raw: Any) -> float | None:
    """An FMI ``min``/``max`` attribute as a number (fmpy keeps the text), ``None`` if absent."""
    if raw is None:
        return None
    try:
        return float(raw)
    except (TypeError, ValueError):
        return None


def describe(ssp: str) -> tuple[SystemDescription, dict[str, UnitInfo]]:
    """The full system of ``ssp`` and the :class:`UnitInfo` of each component (no instances)."""
    system = load_system(ssp)
    return system, {c.name: unit_info(c, system.origin) for c in system.components}


def raw_fmi_functions(fmu: Any, names: tuple[str, ...]) -> dict[str, Any]:
    """The ctypes functions ``names`` of the FMU's shared library as fmpy configured them
    (argument and result types set).

    The one place that relies on how fmpy loads an FMU: fmpy's public ``FMU2Slave.fmi2SetReal``
    etc. are Python wrappers (about 1 us per call), and the master's step calls the library
    functions themselves. They are found through the public ``fmu.dll`` (the
    :class:`ctypes.CDLL` fmpy loaded): ctypes caches a function fetched as an attribute, so
    ``fmu.dll.fmi2SetReal`` is the very object fmpy looked up the same way and gave its
    ``argtypes``/``restype``. The pinned fmpy (``pyproject.toml``) does; one that no longer sets
    them there is refused here, and ``tests/cosim/test_engines.py`` fails on it.

    Raises
    ------
    RuntimeError
        If fmpy did not configure one of ``names`` on ``fmu.dll``.
    """
    dll = getattr(fmu, "dll", None)
    found: dict[str, Any] = {}
    for name in names:
        f = getattr(dll, name, None) if dll is not None else None
        if f is None or not getattr(f, "argtypes", None):
            raise RuntimeError(f"{name}: the installed fmpy did not configure it on the FMU's "
                               "library (FMU2Slave.dll); the master needs the fmpy version "
                               "pinned in pyproject.toml")
        found[name] = f
    return found


class FmuUnit:
    """One FMU instance, kept across runs (``fmi2Reset`` between them).

    Parameters
    ----------
    component : Component
        The SSD component; its name is the instance name.
    """

    def __init__(self, component: Component) -> None:
        from fmpy.fmi2 import FMU2Slave

        self.component = component
        self.name = component.name
        unzip, md = extract_fmu(component.path)
        self.md = md
        self.guid = md.guid
        self.vars = {v.name: v for v in md.modelVariables}
        self.messages: list[tuple[int, str]] = []
        #: a message logged under hsvl1.block.DIVERGED_LOG_CATEGORY since the last prepare()
        self.diverged = False
        self.broken = False
        self.fresh = True
        self.instance_name = _unique_instance_name(component.name)
        _BY_INSTANCE[self.instance_name] = self
        breadcrumb.current().mark(self.name, "loading the FMU binary")
        try:
            self.fmu = FMU2Slave(guid=md.guid, unzipDirectory=str(unzip),
                                 modelIdentifier=md.coSimulation.modelIdentifier,
                                 instanceName=self.instance_name)
        except Exception as exc:  # missing or truncated shared library, missing symbol, ...
            text = " ".join(str(exc).split())
            raise StepError(f"{self.name}: cannot load the FMU binary of {component.source} "
                            f"({type(exc).__name__}: {text})", self.name, None,
                            "loading the FMU binary") from None
        self._callbacks = self._make_callbacks()
        breadcrumb.current().mark(self.name, "fmi2Instantiate")
        try:
            self.fmu.instantiate(callbacks=self._callbacks, loggingOn=True)
        except Exception as exc:
            raise StepError(self._explain(f"{self.name}: fmi2Instantiate failed ({exc})"),
                            self.name, None, "fmi2Instantiate") from None
        self._raw = raw_fmi_functions(self.fmu, ("fmi2SetReal", "fmi2GetReal", "fmi2DoStep"))

    # -- logging ------------------------------------------------------------------------------
    def _make_callbacks(self) -> Any:
        from fmpy import calloc, free
        from fmpy.fmi2 import (
            fmi2CallbackAllocateMemoryTYPE,
            fmi2CallbackFreeMemoryTYPE,
            fmi2CallbackFunctions,
            fmi2CallbackLoggerTYPE,
        )

        def logger(env: Any, instance: bytes | None, status: int, category: bytes | None,
                   message: bytes | None) -> None:
            text = " ".join((message.decode("utf-8", "replace") if message else "").split())
            name = instance.decode("utf-8", "replace") if instance else ""
            unit = _BY_INSTANCE.get(name, self)
            if len(unit.messages) < 1000:
                unit.messages.append((int(status), text))
            if category == _DIVERGED_CATEGORY:
                unit.diverged = True
            level = _LEVEL[status] if 0 <= status < len(_LEVEL) else logging.ERROR
            fmu_log.log(level, "%s [%s] %s", unit.name, _status_name(status), text)

        cb = fmi2CallbackFunctions()
        cb.logger = fmi2CallbackLoggerTYPE(logger)
        cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        with suppress(Exception):  # the proxy only formats variadic messages
            from fmpy.logging import addLoggerProxy

            addLoggerProxy(ctypes.byref(cb))
        self._logger_ref = logger
        return cb

    def _explain(self, text: str) -> str:
        """``"<unit>: <first error it logged> (<text>)"``; PythonFMU's generic exception text only
        with a note that the unit gave no reason of its own."""
        errs = [m for s, m in self.messages if s >= 2 and m]
        own = [m for m in errs if not any(g in m for g in _GENERIC)]
        if own:
            cause = own[0]
            for prefix in (f"{self.name}: ", f"{self.md.modelName}: "):
                cause = cause.removeprefix(prefix)
            return f"{self.name}: {cause} ({text.removeprefix(self.name + ': ')})"
        if errs:
            return (f"{text}; the unit logged no reason, only PythonFMU's generic "
                    f"'{errs[0]}'")
        return f"{text}; the unit logged no message"

    def warnings(self) -> list[str]:
        """Messages of status warning or worse logged since the last :meth:`prepare`."""
        return [f"{self.name} [{_status_name(s)}] {m}" for s, m in self.messages if s >= 1]

    def _call(self, call: str, fn: Callable[[], Any], t: float | None) -> None:
        from fmpy.fmi1 import FMICallException

        breadcrumb.current().mark(self.name, call)
        try:
            fn()
        except FMICallException as exc:
            self._fail(call, exc.status, t)
        except Exception as exc:
            self.broken = True
            raise StepError(self._explain(f"{self.name}: {call} failed ({exc})"),
                            self.name, t, call) from None

    # -- one run ------------------------------------------------------------------------------
    def prepare(self, slots: UnitSlots, starts: Mapping[str, StartValue], t_end: float,
                sig: np.ndarray) -> None:
        """Reset (if used before), set up the experiment, apply start values, enter
        initialization mode and bind the value-reference/buffer arrays to ``sig``."""
        fmu = self.fmu
        if not self.fresh:
            self._call("fmi2Reset", fmu.reset, None)
        self.fresh = False
        self.broken = False
        self.messages.clear()
        self.diverged = False
        self._call("fmi2SetupExperiment",
                   lambda: fmu.setupExperiment(startTime=0.0, stopTime=t_end), 0.0)
        by_kind: dict[str, tuple[list[int], list[Any]]] = {"real": ([], []), "integer": ([], []),
                                                           "boolean": ([], [])}
        for name, value in starts.items():
            v = self.vars[name]
            vrs, vals = by_kind[_KIND[v.type]]
            vrs.append(v.valueReference)
            vals.append(value)
        for kind, setter in (("real", fmu.setReal), ("integer", fmu.setInteger),
                             ("boolean", fmu.setBoolean)):
            vrs, vals = by_kind[kind]
            if vrs:
                self._call(f"fmi2Set{kind.capitalize()}", functools.partial(setter, vrs, vals), 0.0)
        self._call("fmi2EnterInitializationMode", fmu.enterInitializationMode, 0.0)
        self._bind(slots, sig)

    def _bind(self, slots: UnitSlots, sig: np.ndarray) -> None:
        info = slots.info
        vr = self.vars
        self.slots = slots
        self.n_in = len(info.inputs)
        self.in_vr = (ctypes.c_uint * max(1, self.n_in))(*[vr[n].valueReference
                                                           for n in info.inputs])
        self.in_c = (ctypes.c_double * max(1, self.n_in))()
        self.in_np = np.ctypeslib.as_array(self.in_c)[:self.n_in]
        self.n_out = len(info.outputs)
        self.out_vr = (ctypes.c_uint * max(1, self.n_out))(*[vr[n].valueReference
                                                             for n in info.outputs])
        base = sig.ctypes.data
        self.out_c = (ctypes.c_double * max(1, self.n_out)).from_address(
            base + 8 * slots.out_start)
        self.n_calc = len(info.calculated)
        self.calc_vr = [vr[n].valueReference for n in info.calculated]
        self.link_vr = [vr[p].valueReference for p, _ in slots.param_links]
        self.link_idx = [i for _, i in slots.param_links]
        self._sig = sig

    def init_visit(self, sig: np.ndarray) -> None:
        """Initialization mode: set inputs and linked parameters, read outputs and calculated
        parameters back into ``sig``."""
        fmu = self.fmu
        s = self.slots
        if self.n_in:
            np.take(sig, s.in_idx, out=self.in_np, mode="clip")
            self._call("fmi2SetReal", lambda: fmu.fmi2SetReal(fmu.component, self.in_vr,
                                                              self.n_in, self.in_c), 0.0)
        if self.link_vr:
            vals = [float(sig[i]) for i in self.link_idx]
            self._call("fmi2SetReal", lambda: fmu.setReal(self.link_vr, vals), 0.0)
        self._read_outputs(0.0)

    def _read_outputs(self, t: float) -> None:
        fmu = self.fmu
        s = self.slots
        if self.n_out:
            self._call("fmi2GetReal", lambda: fmu.fmi2GetReal(fmu.component, self.out_vr,
                                                              self.n_out, self.out_c), t)
        if self.n_calc:
            vals: list[float] = []
            self._call("fmi2GetReal", lambda: vals.extend(fmu.getReal(self.calc_vr)), t)
            self._sig[s.calc_start:s.calc_stop] = vals

    def exit_initialization(self) -> None:
        """Leave initialization mode and read the outputs again."""
        self._call("fmi2ExitInitializationMode", self.fmu.exitInitializationMode, 0.0)
        self._read_outputs(0.0)

    def stepper(self, src: np.ndarray, sig: np.ndarray, h: float) -> Callable[[float], None]:
        """``step(t)``: inputs from ``src``, ``doStep(t, h)``, outputs into ``sig`` (bound)."""
        assert sig is self._sig
        comp = self.fmu.component
        set_real, get_real, do_step = (self._raw["fmi2SetReal"], self._raw["fmi2GetReal"],
                                       self._raw["fmi2DoStep"])
        n_in, in_vr, in_c, in_np, idx = self.n_in, self.in_vr, self.in_c, self.in_np, \
            self.slots.in_idx
        n_out, out_vr, out_c = self.n_out, self.out_vr, self.out_c
        take = src.take  # the bound method: np.take's Python wrapper costs ~1 us per call
        fail = self._fail
        crumb = breadcrumb.current()
        ci, uid = crumb.ints, crumb.unit_id(self.name)  # one int store per call: where a crash
        c_set, c_step, c_get = (breadcrumb.where(uid, c)  # happened (cosim/engine/breadcrumb.py)
                                for c in ("fmi2SetReal", "fmi2DoStep", "fmi2GetReal"))

        def step(t: float) -> None:
            if n_in:  # a unit without inputs makes no fmi2SetReal
                ci[0] = c_set
                take(idx, None, in_np, "clip")
                st = set_real(comp, in_vr, n_in, in_c)
                if st > 1:
                    fail("fmi2SetReal", st, t)
            ci[0] = c_step
            st = do_step(comp, t, h, 1)
            if st > 1:
                fail("fmi2DoStep", st, t)
            ci[0] = c_get
            st = get_real(comp, out_vr, n_out, out_c)
            if st > 1:
                fail("fmi2GetReal", st, t)
        return step

    def macro_step_spec(self) -> tuple[Any, ...]:
        """This unit's entry of :class:`cosim.engine._fmi_step.MacroStep` (inputs read from the
        bound signal vector)."""
        calls = ("fmi2SetReal", "fmi2DoStep", "fmi2GetReal")
        raw = self._raw
        self._in_idx = np.ascontiguousarray(self.slots.in_idx, dtype=np.intp)
        uid = breadcrumb.current().unit_id(self.name)
        crumbs = (breadcrumb.where(uid, calls[0]), breadcrumb.where(uid, calls[1]),
                  breadcrumb.where(uid, calls[2]))
        return macro_step_entry(self.fmu.component, raw["fmi2SetReal"], raw["fmi2DoStep"],
                                raw["fmi2GetReal"], self.n_in,
                                self._in_idx, self.in_vr, self.in_c, self.n_out, self.out_vr,
                                self.out_c, crumbs)

    def _fail(self, call: str, status: int, t: float | None) -> None:
        """Raise the :class:`StepError` of ``call`` returning ``status`` at ``t`` (None: before
        the experiment's time exists, ``fmi2Reset``)."""
        self.broken = True
        at = f" at t = {t:.2f} s" if t is not None else ""
        raise StepError(self._explain(f"{self.name}: {call}{at} returned {_status_name(status)}"),
                        self.name, t, call, self.diverged and status == 2) from None

    def finish(self) -> None:
        """Terminate after a run (errors ignored: the next run resets or re-creates)."""
        if self.broken:
            return
        try:
            self.fmu.terminate()
        except Exception:
            self.broken = True

    def free(self) -> None:
        """Free the instance (and fmpy's handle on the library)."""
        with suppress(Exception):
            self.fmu.freeInstance()


class FmiEngine:
    """A system's FMU instances in this process, run after run.

    Parameters
    ----------
    ssp : str
        The full system's ``.ssp``/``.ssd``.
    drop : tuple of str
        Components left out (the controller configuration).
    """

    def __init__(self, ssp: str, drop: tuple[str, ...]) -> None:
        self.full = load_system(ssp)
        self.system = self.full.without(drop)
        self.infos = {c.name: unit_info(c, self.full.origin) for c in self.system.components}
        kept = {c.name for c in self.system.components}
        self.dropped = {n for c in self.full.components if c.name not in kept
                        for n in (c.name, c.model_name)}
        self._schedules: dict[tuple[str, ...], Schedule] = {}

    def setup(self, spec: RunSpec) -> Setup:
        """``spec`` set up on these instances (see :func:`setup`)."""
        wall0 = _time.perf_counter()
        spec.n_steps()  # a horizon that is not a whole number of steps is refused first
        order = tuple(spec.order)
        if order not in self._schedules:  # one Schedule per execution order, kept
            self._schedules[order] = build_schedule(self.system, self.infos, order)
        sched = self._schedules[order]
        starts = resolve_start_values(self.system, self.infos, spec.start_values, spec.seed,
                                      ignore=tuple(self.dropped))
        info: dict[str, Any] = {"engine": "fmi", "scheme": spec.scheme, "seed": spec.seed,
                                "start_values": {c: dict(v) for c, v in starts.items() if v}}
        return Setup(sched, starts, _Instances(self), info, wall0)


class _Instances:
    """The FMI engine's :class:`~cosim.engine.schedule.EngineUnits`: the system's FMU
    instances (:class:`FmuUnit`), set up for one run."""

    def __init__(self, engine: FmiEngine) -> None:
        self.engine = engine
        self.units: list[FmuUnit] = []

    def prepare(self, sched: Schedule, starts: Starts, sig: np.ndarray, t_end: float,
                info: dict[str, Any]) -> list[FmuUnit]:
        for slots in sched.units:
            u = acquire_unit(self.engine.system.component(slots.info.name))
            self.units.append(u)
            u.prepare(slots, starts[slots.info.name], t_end, sig)
        info["guids"] = {u.name: u.guid for u in self.units}
        return self.units

    def started(self) -> None:
        for u in self.units:
            u.exit_initialization()

    def steppers(self, src: np.ndarray, sig: np.ndarray, h: float,
                 jacobi: bool) -> list[Callable[[float], None]]:
        # Gauss-Seidel: one compiled call for all units where it is built (macro_stepper)
        steppers = None if jacobi else macro_stepper(self.units, sig, h)
        return steppers if steppers is not None else [u.stepper(src, sig, h) for u in self.units]

    def finish(self) -> None:
        for u in self.units:
            u.finish()

    def messages(self) -> list[str]:
        return [m for u in self.units for m in u.warnings()]


def macro_step_entry(component: Any, set_real: Any, do_step: Any, get_real: Any, n_in: int,
                     in_idx: np.ndarray, in_vr: Any, in_buf: Any, n_out: int, out_vr: Any,
                     out: Any, crumbs: tuple[int, int, int] = (0, 0, 0)) -> tuple[Any, ...]:
    """One unit's entry of :class:`cosim.engine._fmi_step.MacroStep`, from fmpy's raw FMI functions
    and the unit's ctypes buffers (the master's units and the benchmark's floor alike).

    Parameters
    ----------
    component : int
        The FMU instance (``fmi2Component``).
    set_real, do_step, get_real : ctypes function
        ``fmi2SetReal``, ``fmi2DoStep``, ``fmi2GetReal`` as fmpy resolved them.
    n_in, n_out : int
        Number of inputs and outputs.
    in_idx : numpy.ndarray
        ``intp`` indices of the inputs in the signal vector (the caller keeps it alive).
    in_vr, in_buf, out_vr, out : ctypes arrays
        Input value references and buffer, output value references and destination.
    crumbs : tuple of int
        Breadcrumb words of the three calls (:func:`cosim.engine.breadcrumb.where`).
    """
    def address(f: Any) -> int | None:              # None: a NULL pointer (callers check first)
        return ctypes.cast(f, ctypes.c_void_p).value

    return (component, address(set_real), address(do_step), address(get_real), n_in,
            in_idx.ctypes.data, ctypes.addressof(in_vr), ctypes.addressof(in_buf), n_out,
            ctypes.addressof(out_vr), ctypes.addressof(out), *crumbs)


#: Use the compiled macro step (:mod:`cosim.engine._fmi_step`) where it is built and the scheme is
#: Gauss-Seidel; ``False``: the Python step of each unit (the same calls; tests compare the two).
COMPILED_STEP = True


def macro_stepper(units: list[FmuUnit], sig: np.ndarray, h: float
                  ) -> list[Callable[[float], None]] | None:
    """One step function for all ``units`` in order (Gauss-Seidel: inputs read from ``sig`` as
    updated by the units before): :meth:`cosim.engine._fmi_step.MacroStep.step` itself, which the
    loop calls; ``None`` where that is not built or switched off (:data:`COMPILED_STEP`). A failed
    call raises :class:`StepError` as the unit's Python step does."""
    if not COMPILED_STEP:
        return None
    try:
        from cosim.engine._fmi_step import CALLS, MacroStep
    except ImportError:
        return None
    specs = [u.macro_step_spec() for u in units]
    crumb = breadcrumb.current()

    def fail(i: int, call: int, status: int, t: float) -> None:
        units[i]._fail(CALLS[call], status, t)
    return [MacroStep(specs, sig.ctypes.data, ctypes.addressof(crumb.ints), h,
                      (units, sig, crumb), fail).step]


def _slave_key(component: Component) -> str:
    unzip, _ = extract_fmu(component.path)
    marker = unzip / "resources" / "slavemodule.txt"
    if marker.is_file():
        return "pythonfmu:" + marker.read_text().strip()
    return "path:" + str(component.path.resolve())


def acquire_unit(component: Component) -> FmuUnit:
    """The process's one instance of this FMU, created on first use.

    PythonFMU 0.7.0 crashes when a second instance of the same slave module is created in a
    process (even after the first was freed), so every FMU gets exactly one instance per process,
    reused across runs and system configurations through ``fmi2Reset``.

    Raises
    ------
    ConfigError
        If another FMU file with the same slave module but a different GUID was instantiated
        earlier in this process.
    StepError
        If the instance cannot be created, or a broken instance cannot be recovered.
    """
    key = _slave_key(component)
    with _LOCK:
        unit = _UNITS.get(key)
        if unit is None:
            unit = FmuUnit(component)
            _UNITS[key] = unit
            return unit
    _, md = extract_fmu(component.path)
    if md.guid != unit.guid:
        raise ConfigError(f"{component.path}: slave module of {unit.name} already loaded in this "
                          "process from a different FMU (PythonFMU allows one per process)")
    if unit.name != component.name:
        unit.name = component.name
    return unit


def get_engine(ssp: str, drop: tuple[str, ...]) -> FmiEngine:
    """The per-process engine for ``(ssp, drop)``, created on first use and kept."""
    p = Path(ssp)
    if not p.exists():
        raise SSPError(f"{p}: no such SSP/SSD file")
    st = p.stat()
    key = (str(p.resolve()), st.st_mtime_ns, st.st_size, tuple(sorted(drop)))
    with _LOCK:
        if key not in _ENGINES:
            _ENGINES[key] = FmiEngine(ssp, tuple(drop))
        return _ENGINES[key]


def setup(spec: RunSpec) -> Setup:
    """One co-simulation through FMI on the system's instances (:func:`get_engine`), set up for
    :func:`cosim.engine.schedule.simulate`; ConfigError, SSPError if it cannot be (bad SSP,
    unknown start value target, ...)."""
    return get_engine(spec.ssp, tuple(spec.drop)).setup(spec)


def run(spec: RunSpec, progress: Callable[[int], None] | None = None) -> RunResult:
    """Run one co-simulation through FMI (:func:`setup`, then the loop); ``progress`` is called
    with the step index now and then. Status ``ok``, ``unstable`` (envelope left, data up to
    then) or ``error`` (an FMU call failed; the message names component, time and call)."""
    return simulate(spec, setup(spec), progress)
