"""Signal layout, execution order, start values and the fixed-step loop shared by both engines.

Both engines (:mod:`cosim.engine.fmi` through FMI, :mod:`cosim.engine.direct` in-process) build the
same :class:`Schedule` from the same system description and run the same :func:`simulate` (start
values, initialization sweeps, :func:`run_loop`, the result); they differ only in their units
(:class:`EngineUnits`) and how one unit is initialized and stepped (a *driver*). That is what
makes them agree bit for bit in Gauss-Seidel mode.

Signal vector
-------------
All values exchanged live in one float64 vector ``sig``:

``[ sampled units' outputs | continuous units' outputs | calculated parameters | free inputs ]``

Each unit's outputs are contiguous, so an FMU writes them in place with one ``getReal``. An input
that no connection feeds gets a slot in the *free inputs* region holding its start value, so every
input is gathered by one index array.

Timing of the logged rows (``hsvl1.block`` convention)
------------------------------------------------------
Row ``k`` is time ``t_k = k h``. After the step at ``t_k`` a sampled unit's outputs are those it
holds over ``[t_k, t_{k+1})`` and go to row ``k``; a continuous unit's outputs are valid at
``t_{k+1}`` and go to row ``k + 1``. Row 0 of the continuous units is the initialized state; the
sampled units' last row repeats the values held over the last step.

Initialization
--------------
In initialization mode the units are visited in execution order, each given its inputs from the
current signal values and read back; sweeps repeat until no signal changes (at most
``len(units) + 2`` sweeps), so that the vehicle's trim outputs reach the controllers.
"""

from __future__ import annotations

import math
import time as _time
from collections import Counter
from collections.abc import Callable, Mapping, Sequence
from contextlib import suppress
from dataclasses import dataclass, field
from typing import Any, NamedTuple, Protocol

import numpy as np

from cosim.common.types import ConfigError, Envelope, EnvelopeCheck, RunResult, RunSpec, StartValue
from cosim.engine import breadcrumb
from cosim.system.ssp import SystemDescription

#: Unit timings (``hsvl1.block`` convention): a *sampled* unit holds over ``[t_k, t_{k+1})`` the
#: outputs it computed from the inputs at ``t_k``; a *continuous* unit's outputs after the step are
#: valid at ``t_{k+1}``.
from unitdecl import TIMINGS  # noqa: E402


@dataclass(frozen=True)
class UnitInfo:
    """Variables of one unit, as the engine sees them.

    Attributes
    ----------
    name, model_name : str
    inputs : tuple of str
        Real inputs, in the order the unit takes them.
    input_starts : tuple of float
        Their start values.
    outputs : tuple of str
        Real outputs in the order the unit gives them.
    calculated : tuple of str
        Real calculated parameters.
    parameters : dict of str to str
        Settable variables (parameters, inputs) to their kind ``real|integer|boolean``.
    bounds : dict of str to (float or None, float or None)
        Declared inclusive ``(min, max)`` of settable variables that have one (FMI ``min``/``max``
        of the model description, or ``hsvl1.block.Variable.min/max`` for the direct engine).
    timing : str
        ``"sampled"`` or ``"continuous"`` (see :data:`TIMINGS`); the FMI engine reads it from the
        FMU's vendor annotation or the SSD, the direct engine from the unit's ``unit.toml``.
    link : bool
        The SSD declares the component a *link* (``cosim.system.ssp.Component.link``): in the Jacobi
        scheme its consumers read its outputs of the same step.
    """

    name: str
    model_name: str
    inputs: tuple[str, ...]
    input_starts: tuple[float, ...]
    outputs: tuple[str, ...]
    calculated: tuple[str, ...] = ()
    parameters: dict[str, str] = field(default_factory=dict)
    bounds: dict[str, tuple[float | None, float | None]] = field(default_factory=dict)
    timing: str = "sampled"
    link: bool = False

    def __post_init__(self) -> None:
        if self.timing not in TIMINGS:
            raise ConfigError(f"{self.name}: timing {self.timing!r} is not one of "
                              f"{', '.join(TIMINGS)}")
        if self.link and self.timing != "sampled":
            raise ConfigError(f"{self.name}: a link component must be sampled, not {self.timing}")

    @property
    def continuous(self) -> bool:
        """True for a unit whose outputs after a step are valid at the end of the step."""
        return self.timing == "continuous"


@dataclass
class UnitSlots:
    """Where one unit's values sit in the signal vector."""

    info: UnitInfo
    out_start: int
    calc_start: int
    in_idx: np.ndarray
    param_links: list[tuple[str, int]] = field(default_factory=list)

    @property
    def out_stop(self) -> int:
        """End (exclusive) of the output slice."""
        return self.out_start + len(self.info.outputs)

    @property
    def calc_stop(self) -> int:
        """End (exclusive) of the calculated-parameter slice."""
        return self.calc_start + len(self.info.calculated)


@dataclass
class Schedule:
    """Execution order and signal layout of one system (see the module docstring)."""

    units: list[UnitSlots]
    n_signals: int
    n_sampled: int
    n_logged: int
    names: tuple[str, ...]
    free_inputs: dict[tuple[str, str], int]
    index: dict[tuple[str, str], int]

    def unit(self, name: str) -> UnitSlots:
        """Slots of the unit called ``name`` (component or model name)."""
        for u in self.units:
            if u.info.name == name:
                return u
        for u in self.units:
            if u.info.model_name == name:
                return u
        raise KeyError(name)


def execution_order(system: SystemDescription, timing: Mapping[str, str],
                    order: Sequence[str] = ()) -> list[str]:
    """Component names in Gauss-Seidel execution order.

    Without an explicit ``order`` (docs/spec.md, section 6: every unit reads the newest outputs of
    the
    units before it), the order is derived from the system alone:

    1. the sampled units, in topological order of the connections among them (a unit runs after
       every sampled unit that feeds it, so that the commands computed from the measurements at
       ``t_k`` reach the units they drive within the same step); ties, and the remainder of a
       cycle of sampled units (an algebraic loop, cut at the first unit in SSD order), by SSD
       listing order;
    2. then the continuous units, in SSD listing order (their outputs are valid at ``t_{k+1}``
       and reach the others at the next step, whatever the order).

    Parameters
    ----------
    system : SystemDescription
    timing : mapping
        Component name -> ``"sampled"`` | ``"continuous"``.
    order : sequence of str, optional
        Explicit order by component (or model) name; those named come first, in that order, the
        rest follows in the derived order.
    """
    listed = [c.name for c in system.components]
    sampled = [n for n in listed if timing[n] != "continuous"]
    feeders: dict[str, set[str]] = {n: set() for n in sampled}
    for k in system.connections:
        if (k.end_element in feeders and k.start_element in feeders
                and k.start_element != k.end_element):
            feeders[k.end_element].add(k.start_element)
    derived: list[str] = []
    left = list(sampled)
    while left:
        ready = next((n for n in left if not feeders[n] & set(left)), left[0])
        derived.append(ready)
        left.remove(ready)
    derived += [n for n in listed if timing[n] == "continuous"]
    if not order:
        return derived
    rank: dict[str, int] = {}
    for c in system.components:
        for i, key in enumerate(order):
            if key in (c.name, c.model_name):
                rank[c.name] = i
                break
    named = sorted((n for n in listed if n in rank), key=rank.__getitem__)
    return named + [n for n in derived if n not in rank]


def build_schedule(system: SystemDescription, infos: Mapping[str, UnitInfo],
                   order: Sequence[str] = ()) -> Schedule:
    """Lay out the signal vector and resolve every connection to an index (units in
    :func:`execution_order`).

    Raises
    ------
    ConfigError
        If a connection names a variable that is not an output/calculated parameter of its start
        or not an input/parameter of its end.
    """
    names_in_order = execution_order(system, {n: u.timing for n, u in infos.items()}, order)
    units = [infos[n] for n in names_in_order]
    _check_link_order(system, infos, names_in_order)
    index: dict[tuple[str, str], int] = {}
    out_start: dict[str, int] = {}
    pos = 0
    n_sampled = 0
    for continuous in (False, True):
        for u in units:
            if u.continuous != continuous:
                continue
            out_start[u.name] = pos
            for n in u.outputs:
                index[(u.name, n)] = pos
                pos += 1
        if not continuous:
            n_sampled = pos
    n_logged = pos
    calc_start: dict[str, int] = {}
    for u in units:
        calc_start[u.name] = pos
        for n in u.calculated:
            index[(u.name, n)] = pos
            pos += 1
    feeds, param_links = _resolve_connections(system, infos, units, index)
    free: dict[tuple[str, str], int] = {}
    slots = []
    for u in units:
        idx = []
        for n in u.inputs:
            if (u.name, n) in feeds:
                idx.append(feeds[(u.name, n)])
            else:
                free[(u.name, n)] = pos
                idx.append(pos)
                pos += 1
        slots.append(UnitSlots(u, out_start[u.name], calc_start[u.name],
                               np.asarray(idx, dtype=np.intp), param_links[u.name]))
    col = _column_names(units, index, n_logged)
    return Schedule(slots, pos, n_sampled, n_logged, col, free, index)


def _check_link_order(system: SystemDescription, infos: Mapping[str, UnitInfo],
                      names_in_order: Sequence[str]) -> None:
    """Refuse a link component that does not run before the units it feeds."""
    rank = {n: i for i, n in enumerate(names_in_order)}
    for k in system.connections:
        if (k.start_element in infos and infos[k.start_element].link
                and k.end_element in rank and rank[k.end_element] <= rank[k.start_element]):
            raise ConfigError(f"connection {k}: the link component {k.start_element} must run "
                              f"before {k.end_element} (execution order "
                              f"{', '.join(names_in_order)})")


def _resolve_connections(system: SystemDescription, infos: Mapping[str, UnitInfo],
                         units: Sequence[UnitInfo], index: Mapping[tuple[str, str], int]
                         ) -> tuple[dict[tuple[str, str], int], dict[str, list[tuple[str, int]]]]:
    """The signal index feeding each connected input, and each unit's parameter links
    ``(parameter, signal index)``."""
    feeds: dict[tuple[str, str], int] = {}
    param_links: dict[str, list[tuple[str, int]]] = {u.name: [] for u in units}
    for k in system.connections:
        src = index.get((k.start_element, k.start_connector))
        if src is None:
            raise ConfigError(f"connection {k}: {k.start_element} has no output "
                              f"{k.start_connector!r}")
        end = infos[k.end_element]
        if k.end_connector in end.inputs:
            feeds[(k.end_element, k.end_connector)] = src
        elif end.parameters.get(k.end_connector) == "real":
            param_links[k.end_element].append((k.end_connector, src))
        else:
            raise ConfigError(f"connection {k}: {k.end_element} has no real input or parameter "
                              f"{k.end_connector!r}")
    return feeds, param_links


def _column_names(units: Sequence[UnitInfo], index: Mapping[tuple[str, str], int],
                  n_logged: int) -> tuple[str, ...]:
    """Column names of the logged outputs: plain where unique, ``Component.name`` otherwise."""
    counts = Counter(n for u in units for n in u.outputs)
    col = [""] * n_logged
    for u in units:
        for n in u.outputs:
            col[index[(u.name, n)]] = n if counts[n] == 1 else f"{u.name}.{n}"
    return tuple(col)


def parse_value(raw: str) -> StartValue:
    """Parse a ``--set`` value: ``true``/``false``, an integer or a float.

    Raises
    ------
    ConfigError
        If ``raw`` is none of these.
    """
    low = raw.strip().lower()
    if low in ("true", "false"):
        return low == "true"
    with suppress(ValueError):
        return int(low)
    try:
        return float(low)
    except ValueError:
        raise ConfigError(f"value {raw!r} is not a number or true/false") from None


def split_target(target: str, where: str = "start value ") -> tuple[str, str]:
    """Split ``"Component.variable"`` at the first dot (variables may contain dots/brackets);
    ``where`` starts the message that refuses a target without a component or a variable."""
    comp, dot, var = target.partition(".")
    if not dot or not comp or not var:
        raise ConfigError(f"{where}target {target!r} is not Component.variable")
    return comp, var


def resolve_start_values(system: SystemDescription, infos: Mapping[str, UnitInfo],
                         start_values: Mapping[str, StartValue], seed: int | None,
                         ignore: Sequence[str] = ()) -> dict[str, dict[str, StartValue]]:
    """Per-component typed start values: SSD bindings, then ``start_values``, then the seed.

    Parameters
    ----------
    system : SystemDescription
        The system actually run.
    infos : mapping
        :class:`UnitInfo` by component name.
    start_values : mapping
        ``{"Component.variable": value}``; the component may be given by its model name.
    seed : int or None
        Set on every component with an integer ``seed`` variable unless given explicitly.
    ignore : sequence of str
        Components (or model names) that were dropped: their targets are skipped silently.

    Raises
    ------
    ConfigError
        For an unknown component or variable, or a value of the wrong type.
    """
    out: dict[str, dict[str, StartValue]] = {c.name: dict(c.start_values)
                                             for c in system.components}
    for target, value in start_values.items():
        comp, var = split_target(target)
        if comp in ignore:
            continue
        try:
            c = system.component(comp)
        except KeyError:
            raise ConfigError(f"unknown start value target {target!r}: no component "
                              f"{comp!r}") from None
        kind = infos[c.name].parameters.get(var)
        if kind is None:
            raise ConfigError(f"unknown start value target {target!r}: {c.name} has no "
                              f"settable variable {var!r}")
        out[c.name][var] = coerce(value, kind, target)
    if seed is not None:
        for c in system.components:
            if infos[c.name].parameters.get("seed") == "integer" and "seed" not in out[c.name]:
                out[c.name]["seed"] = int(seed)
    return out



def apply_free_inputs(sched: Schedule, starts: Mapping[str, Mapping[str, StartValue]],
                      sig: np.ndarray) -> None:
    """Put the start value of every input no connection feeds into its slot of ``sig``
    (the scenario's or ``--set`` value if given, else the unit's declared start)."""
    for slots in sched.units:
        info = slots.info
        for j, name in enumerate(info.inputs):
            pos = sched.free_inputs.get((info.name, name))
            if pos is not None:
                sig[pos] = float(starts[info.name].get(name, info.input_starts[j]))

def coerce(value: StartValue, kind: str, target: str) -> StartValue:
    """Convert ``value`` to ``kind`` (``real|integer|boolean``) or raise :class:`ConfigError`."""
    if kind == "real":
        if isinstance(value, bool):
            raise ConfigError(f"{target} is Real, got {value!r}")
        return float(value)
    if kind == "integer":
        if isinstance(value, bool) or float(value) != int(value):
            raise ConfigError(f"{target} is Integer, got {value!r}")
        return int(value)
    if kind == "boolean":
        if isinstance(value, bool):
            return value
        if value in (0, 1):
            return bool(value)
        raise ConfigError(f"{target} is Boolean, got {value!r}")
    raise ConfigError(f"{target} has unsupported type {kind}")


# -- the loop --------------------------------------------------------------------------------------

class Driver(Protocol):
    """How an engine initializes and steps one unit (see :mod:`cosim.engine.fmi`,
    :mod:`cosim.engine.direct`)."""

    def init_visit(self, sig: np.ndarray) -> None:
        """In initialization: push inputs (and linked parameters) from ``sig``, read back outputs
        and calculated parameters into ``sig``."""

    def stepper(self, src: np.ndarray, sig: np.ndarray, h: float) -> Callable[[float], None]:
        """A function ``step(t)`` reading inputs from ``src`` and writing outputs into ``sig``."""


class StepError(RuntimeError):
    """A unit failed; the message names component, time and call."""

    def __init__(self, message: str, component: str = "", time: float | None = None,
                 call: str = "", diverged: bool = False) -> None:
        super().__init__(message)
        self.component, self.time, self.call = component, time, call
        #: the unit refused the step because its state would become non-finite (FMI log
        #: category ``hsvl1.block.DIVERGED_LOG_CATEGORY``): the run left the envelope
        #: (docs/spec.md, section 6)
        self.diverged = diverged


def initialize(drivers: Sequence[Driver], sig: np.ndarray, n_check: int) -> int:
    """Initialization sweeps in execution order until ``sig[:n_check]`` stops changing.

    Returns
    -------
    int
        Number of sweeps made; ``-1`` if the values had not settled after the last sweep.
    """
    max_sweeps = len(drivers) + 2
    last = sig.copy()
    for sweep in range(1, max_sweeps + 1):
        for d in drivers:
            d.init_visit(sig)
        if np.array_equal(sig[:n_check], last[:n_check], equal_nan=True) and sweep > 1:
            return sweep
        last[:] = sig
    return -1


@dataclass
class LoopOutcome:
    """What :func:`run_loop` returns: rows filled, status and reason."""

    rows: int
    status: str
    t_stop: float | None = None
    message: str = ""


class CompiledLoop(Protocol):
    """Many steps of :func:`run_loop` in one call (:mod:`cosim.engine._direct_loop`)."""

    def load(self) -> None:
        """The units' states into the compiled loop."""

    def store(self) -> None:
        """The units' states back into the units."""

    def run(self, k: int, stop: int) -> tuple[int, int, int]:
        """Steps from ``k`` up to ``stop``: ``(k, DONE, 0)``, ``(k, UNIT, j)`` or
        ``(k, CHECK, 0)`` (:meth:`cosim.engine._direct_loop.DirectLoop.run`)."""


#: The answers of :meth:`CompiledLoop.run` (as :mod:`cosim.engine._direct_loop` numbers them).
LOOP_DONE, LOOP_UNIT, LOOP_CHECK = 0, 1, 2


def run_loop(schedule: Schedule, steppers: Sequence[Callable[[float], None]], sig: np.ndarray,
             prev: np.ndarray | None, data: np.ndarray, spec: RunSpec,
             progress: Callable[[int], None] | None = None,
             compiled: CompiledLoop | None = None) -> LoopOutcome:
    """Fixed-step loop ``t_k = k h``; fills ``data`` (``n_steps + 1`` rows) as described above.

    ``prev`` is the snapshot buffer of the Jacobi scheme (``None`` for Gauss-Seidel: every unit
    then reads ``sig`` as updated by the units before it). In the Jacobi scheme a *link* unit
    (:attr:`UnitInfo.link`) reads the snapshot like the others, but its outputs of the step are
    copied into the snapshot at once, so the units after it read them: a link adds no step of
    delay of its own (a transport delay of ``n`` steps then shifts by exactly ``n`` steps in both
    schemes).

    With ``compiled`` (the direct engine's compiled loop, cosim/README.md) the steps run there in
    chunks up to each progress call; a step it leaves (a unit's kernel did not take it, or its
    checks might stop the run) is finished here by the same code as below.
    """
    if prev is not None:
        steppers = [_linked(step, prev, sig, s.out_start, s.out_stop) if s.info.link else step
                    for step, s in zip(steppers, schedule.units, strict=True)]
    if compiled is not None:
        return _run_compiled(compiled, schedule, steppers, sig, prev, data, spec, progress)
    n = spec.n_steps()
    h = spec.step
    S, L = schedule.n_sampled, schedule.n_logged
    data[0, :L] = sig[:L]
    checks = envelope_indices(schedule, spec.envelope)
    logged = sig[:L]
    add = np.add.reduce
    copyto = np.copyto
    every = max(1, n // 200)
    ci = breadcrumb.current().ints  # ci[2]: the step in hand, read if the process crashes
    k = 0
    try:
        for k in range(n):
            ci[2] = k
            t = k * h
            if prev is not None:
                copyto(prev, sig)
            for step in steppers:
                step(t)
            data[k, :S] = sig[:S]
            data[k + 1, S:L] = sig[S:L]
            s = float(add(logged))
            if s - s != 0.0 or checks:
                stopped = _after_step(schedule, sig, s, checks, data, k, h)
                if stopped is not None:
                    return stopped
            if progress is not None and k % every == 0:
                progress(k)
    except StepError as exc:
        return _step_failed(exc, data, k, S, h)
    data[n, :S] = data[n - 1, :S]
    if progress is not None:
        progress(n)
    return LoopOutcome(n + 1, "ok")


def _after_step(schedule: Schedule, sig: np.ndarray, total: float,
                checks: Sequence[tuple[Any, int, int, float]], data: np.ndarray, k: int,
                h: float) -> LoopOutcome | None:
    """The envelope after step ``k`` (docs/spec.md, section 6): the run's outcome when a logged
    signal is not finite (``total``, their sum, is not) or a check exceeds its limit, else
    ``None``. Shared by the Python and the compiled loop."""
    S, L = schedule.n_sampled, schedule.n_logged
    if total - total != 0.0:
        bad = [schedule.names[i] for i in range(L) if not math.isfinite(sig[i])]
        return _stop(data, k, S, "unstable", f"non-finite {', '.join(bad[:4])}", h)
    for check, i, j, limit in checks:
        x = abs(sig[i] - sig[j]) if j >= 0 else abs(sig[i])
        if not x <= limit:
            return _stop(data, k, S, "unstable", f"{check.label} = " + exceeds(
                check.shown(x), check.limit, check.unit, check.digits), h)
    return None


def _step_failed(exc: StepError, data: np.ndarray, k: int, S: int, h: float) -> LoopOutcome:
    """The outcome of a unit's refused step ``k``: ``unstable`` for a non-finite state (the
    envelope's first criterion, docs/spec.md, section 6), else ``error``."""
    if k > 0:
        data[k, :S] = data[k - 1, :S]
    if exc.diverged:
        return LoopOutcome(k + 1, "unstable", (k + 1) * h, f"non-finite state ({exc})")
    return LoopOutcome(k + 1, "error", k * h, str(exc))


def _run_compiled(fast: CompiledLoop, schedule: Schedule,
                  steppers: Sequence[Callable[[float], None]], sig: np.ndarray,
                  prev: np.ndarray | None, data: np.ndarray, spec: RunSpec,
                  progress: Callable[[int], None] | None) -> LoopOutcome:
    """:func:`run_loop` with the steps in the compiled loop ``fast`` (see there): the same rows,
    checks, progress calls and outcome."""
    n = spec.n_steps()
    h = spec.step
    S, L = schedule.n_sampled, schedule.n_logged
    data[0, :L] = sig[:L]
    checks = envelope_indices(schedule, spec.envelope)
    logged = sig[:L]
    every = max(1, n // 200)
    ci = breadcrumb.current().ints
    k = 0
    try:
        while k < n:
            # through the next progress call (without one: to the end; a stop signal is only
            # recorded while a run steps, cosim/README.md, "Stop signals")
            stop = min(n, (k + every - 1) // every * every + 1) if progress is not None else n
            fast.load()
            try:
                k, why, j = fast.run(k, stop)
            finally:
                fast.store()
            if why == LOOP_DONE:
                if progress is not None and (k - 1) % every == 0:
                    progress(k - 1)
                continue
            ci[2] = k
            if why == LOOP_UNIT:                   # the rest of step k by the units' Python steps
                t = k * h
                for step in steppers[j:]:
                    step(t)
                data[k, :S] = sig[:S]
                data[k + 1, S:L] = sig[S:L]
            stopped = _after_step(schedule, sig, float(np.add.reduce(logged)), checks, data, k,
                                  h)
            if stopped is not None:
                return stopped
            if progress is not None and k % every == 0:
                progress(k)
            k += 1
    except StepError as exc:
        return _step_failed(exc, data, k, S, h)
    data[n, :S] = data[n - 1, :S]
    if progress is not None:
        progress(n)
    return LoopOutcome(n + 1, "ok")


def _linked(step: Callable[[float], None], prev: np.ndarray, sig: np.ndarray, a: int, z: int
            ) -> Callable[[float], None]:
    """``step``, then the unit's outputs ``sig[a:z]`` copied into the Jacobi snapshot ``prev``."""
    def linked_step(t: float) -> None:
        step(t)
        prev[a:z] = sig[a:z]
    return linked_step


def envelope_indices(schedule: Schedule, envelope: Envelope
                     ) -> list[tuple[EnvelopeCheck, int, int, float]]:
    """``(check, signal index, minus index or -1, threshold)`` of every check of ``envelope``
    whose components take part in the run (a check on a dropped component is skipped).

    Raises
    ------
    ConfigError
        If a component of the run lacks the checked variable.
    """
    out = []
    for check in envelope.checks:
        idx = []
        for target in (check.signal, check.minus) if check.minus else (check.signal,):
            comp, var = split_target(target)
            try:
                unit = schedule.unit(comp)
            except KeyError:
                break
            i = schedule.index.get((unit.info.name, var))
            if i is None:
                raise ConfigError(f"envelope check on {target}: {unit.info.name} has no output "
                                  f"or calculated parameter {var!r}")
            idx.append(i)
        else:
            out.append((check, idx[0], idx[1] if len(idx) > 1 else -1, check.threshold))
    return out


def exceeds(value: float, limit: float, unit: str, digits: int = 4) -> str:
    """``"<value> <unit> > <limit> <unit>"`` with as many digits as it takes for the two numbers
    to read differently (``20.00004 deg > 20 deg``, never ``20 deg > 20 deg``; docs/spec.md,
    section 6,
    envelope)."""
    for shown in range(digits, 18):
        v, lim = f"{value:.{shown}g}", f"{limit:.{shown}g}"
        if v != lim:
            break
    return f"{v} {unit} > {lim} {unit}"


def _stop(data: np.ndarray, k: int, S: int, status: str, why: str, h: float) -> LoopOutcome:
    data[k + 1, :S] = data[k, :S]
    t = (k + 1) * h
    return LoopOutcome(k + 2, status, t, f"{why} at t = {t:.2f} s")


# -- one run: the same skeleton for both engines --------------------------------------------------

Starts = Mapping[str, Mapping[str, StartValue]]


class EngineUnits(Protocol):
    """What an engine brings to :func:`simulate`: the units of one run and their steps.

    An engine may also offer ``compiled_loop(sched, sig, prev, data, spec, info)``, a
    :class:`CompiledLoop` of the run or ``None`` (the direct engine's,
    :meth:`cosim.engine.direct._Blocks.compiled_loop`); :func:`simulate` hands it to
    :func:`run_loop`.
    """

    def prepare(self, sched: Schedule, starts: Starts, sig: np.ndarray, t_end: float,
                info: dict[str, Any]) -> Sequence[Driver]:
        """The units in execution order, given their start values (may add to ``info``; a
        failure of a unit raises :class:`~cosim.engine.schedule.StepError`)."""

    def started(self) -> None:
        """The initialization sweeps have settled (FMI: leave initialization mode)."""

    def steppers(self, src: np.ndarray, sig: np.ndarray, h: float,
                 jacobi: bool) -> list[Callable[[float], None]]:
        """``step(t)`` per unit in execution order, or one for all (Gauss-Seidel; inputs from
        ``src``, outputs into ``sig``)."""

    def finish(self) -> None:
        """The run has ended, well or not."""

    def messages(self) -> list[str]:
        """Warnings and errors the units logged."""


class Setup(NamedTuple):
    """A run set up by its engine (``fmi.setup``, ``direct.setup``) for :func:`simulate`; ``wall0``
    is the :func:`time.perf_counter` reading its wall time counts from."""

    sched: Schedule
    starts: Starts
    units: EngineUnits
    info: dict[str, Any]
    wall0: float


def simulate(spec: RunSpec, setup: Setup, progress: Callable[[int], None] | None = None
             ) -> RunResult:
    """Run ``spec`` as set up by its engine; the :class:`RunResult` (``info`` completed with the
    initialization sweeps, the wall time and the number of steps)."""
    sched, starts, units, info, wall0 = setup
    n = spec.n_steps()
    sig = np.zeros(sched.n_signals)
    apply_free_inputs(sched, starts, sig)
    try:
        drivers = units.prepare(sched, starts, sig, spec.t_end, info)
        info["init_sweeps"] = initialize(drivers, sig, sched.n_signals)
        units.started()
    except StepError as exc:
        units.finish()
        return RunResult(spec, "error", 0.0, f"initialization: {exc}", info=info,
                         fmu_messages=units.messages())
    calculated = {s.info.name: {nm: float(sig[s.calc_start + i])
                                for i, nm in enumerate(s.info.calculated)}
                  for s in sched.units if s.info.calculated}
    data = np.zeros((n + 1, sched.n_logged))
    prev = sig.copy() if spec.scheme == "jacobi" else None
    src = prev if prev is not None else sig
    steppers = units.steppers(src, sig, spec.step, prev is not None)
    make_loop = getattr(units, "compiled_loop", None)   # the direct engine's (cosim/README.md)
    compiled = (make_loop(sched, sig, prev, data, spec, info)
                if make_loop is not None else None)
    outcome = run_loop(sched, steppers, sig, prev, data, spec, progress, compiled)
    units.finish()
    info["wall_time_s"] = _time.perf_counter() - wall0
    info["steps"] = outcome.rows - 1
    rows = outcome.rows
    return RunResult(spec, outcome.status,
                     outcome.t_stop if outcome.status == "unstable" else None, outcome.message,
                     np.arange(rows) * spec.step, sched.names, data[:rows], calculated, info,
                     units.messages())
