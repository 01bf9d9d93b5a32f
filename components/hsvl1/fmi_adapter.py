"""Generic, thin FMI 2.0 co-simulation adapter turning any core :class:`~hsvl1.block.Block` into a
PythonFMU slave.

A unit's slave script (``components/<ModelName>/hsvl1_slave_<model>.py``) is just::

    from hsvl1.fmi_adapter import BlockSlave
    from hsvl1.vehicle import Vehicle

    class HypersonicVehicle(BlockSlave):
        BLOCK = Vehicle

:class:`BlockSlave` is abstract (its :attr:`BlockSlave.BLOCK` is an abstract property), so
PythonFMU's builder, which collects every non-abstract ``Fmi2Slave`` subclass of the script's module
namespace and takes the one with the longest MRO, always picks the concrete unit class.

Variables
---------
Value references are assigned in the order inputs, outputs, parameters, calculated parameters, each
in the Block's declaration order, so that inputs and outputs are contiguous slices of one value list
(:attr:`BlockSlave._v`) and a step costs two slice operations besides the core's own work.

* inputs: ``causality="input"``, ``variability="continuous"`` (start from ``Variable.start``);
* outputs: ``causality="output"``, ``variability="continuous"``, ``initial="calculated"`` (they are
  computed from parameters and inputs when initialization ends, so ``exact`` would be false for any
  non-default parameter set; they are listed in ``ModelStructure/InitialUnknowns``);
* parameters: ``causality="parameter"``, ``variability="fixed"`` (the core block is built from them
  once, when initialization ends; setting one afterwards is refused);
* calculated: ``causality="calculatedParameter"``, ``variability="fixed"``,
  ``initial="calculated"``.

The model description written by :meth:`BlockSlave.to_xml` is complete: units
(``UnitDefinitions``), the physical bounds ``Variable.min``/``Variable.max`` as FMI ``min``/``max``,
output ``dependencies`` from ``Variable.depends_on`` (``""`` for outputs that depend on state only),
``InitialUnknowns`` (outputs and calculated parameters, with their dependencies on inputs and
parameters) and a ``DefaultExperiment``; ``fmpy.validation.validate_fmu`` finds no problem in it.

Initialization
--------------
Outputs and calculated parameters read between ``fmi2EnterInitializationMode`` and
``fmi2ExitInitializationMode`` are computed on demand (the block is built and initialized with the
current parameter and input values, again after any later set), so a master that propagates initial
values sees the true ones. ``fmi2ExitInitializationMode`` builds the block if needed; a refused
parameter (:class:`~hsvl1.block.BlockParameterError`) is logged with status ``error`` naming the
parameter and the call fails (PythonFMU turns the exception into a non-OK status).

Stepping, errors
----------------
``fmi2DoStep`` hands the inputs to :meth:`Block.do_step`; a :class:`~hsvl1.block.BlockInputError`
(non-finite input, refused step size, an airspeed outside a controller's envelope, a vehicle step
that would leave the floating-point range: :class:`~hsvl1.vehicle.VehicleStateError`) is logged
with status ``error`` and the step returns ``fmi2Discard`` with the state and the outputs untouched
(those of the last successful time). A diverged state (:class:`~hsvl1.block.BlockDivergedError`)
is logged under the category ``logStateDiverged`` (declared in ``LogCategories``), so that a host
can tell a diverged system from a failed unit; the project's master stops such a run as
``unstable``. No logging, no allocation beyond the output copy per step.

Communication step of a sampled block (one with a ``sample_period`` ``T_s``: the reference
generator, the baseline, the L1 augmenters, the transport delay). Any step ``h = T_s / n``, ``n``
an integer ``>= 1`` (relative tolerance :data:`hsvl1.sampling.STEP_TOL`), is accepted: at the
sample instants (the first step after initialization and every ``T_s`` after it) the block's
``do_step(t, T_s, inputs)`` runs and its outputs are copied; over the ``n - 1`` steps in between the
block is not called and the outputs hold (a non-finite input is still refused). Every other step
(``h > T_s``, ``T_s / h`` not an integer, a step past the next sample instant) is refused with one
``error`` message naming ``T_s`` and ``h`` and ``fmi2Discard``. Where the unit stands in its sample
period is part of the FMU state. See :mod:`hsvl1.sampling`.

Start-up hold (for masters without initial-value propagation). Some hosts start every connector
at 0.0 and propagate nothing during initialization (FMPy's own SSP runner ``fmpy.ssp.simulate_ssp``;
cofmupy, which also sets every input to 0 before initializing), or initialize a unit before the
one that feeds it (an fmucontainer whose SSD lists a controller before the vehicle). A controller's
*first* ``fmi2DoStep`` may then receive a measured airspeed ``V = 0``, which every controller
refuses (outside the model's envelope), and which would stop such a master at ``t = 0``. Therefore,
when the first step after initialization is refused and the block says its measurements are not
physical yet (its ``unphysical_start(inputs)``: the baseline and the L1 units, measured ``V``
finite and ``<= 0``), all inputs are finite and the step size is valid, the step is skipped instead:
state and outputs stay as initialization left them (trim commands, zero augmentation), a warning is
logged and the call returns ``fmi2OK``. Only that first step is ever held; any other refusal,
including every later one, every non-finite input and a wrong step size, still gives
``fmi2Discard``. A master that propagates initial values (the project's own, libcosim) never
triggers the hold.

State
-----
``fmi2GetFMUstate``/``fmi2SetFMUstate`` and (de)serialization carry the value list, the mode and
``Block.get_state()``; restoring into an instance that has no block yet (or a block built from other
parameters) rebuilds it first. ``fmi2Reset`` makes PythonFMU re-create the slave object:
``__init__`` only registers variables.
"""

from __future__ import annotations

import ctypes
import json
import math
from abc import abstractmethod
from collections.abc import Sequence
from functools import cache
from typing import Any, NoReturn
from xml.etree.ElementTree import Element, SubElement

from pythonfmu import Fmi2Slave
from pythonfmu.default_experiment import DefaultExperiment
from pythonfmu.enums import Fmi2Causality, Fmi2Initial, Fmi2Status, Fmi2Variability
from pythonfmu.variables import Boolean, Integer, Real, ScalarVariable

from . import kernels
from .block import (
    DIVERGED_LOG_CATEGORY,
    Block,
    BlockDivergedError,
    BlockInputError,
    BlockParameterError,
    Variable,
)
from .fmi_exit import register_clean_exit
from .host import WARNINGS as HOST_WARNINGS
from .host import MissingRequirementError
from .sampling import SampleClock

__all__ = ["BlockSlave", "DEFAULT_EXPERIMENT", "VariableLayout", "layout_of", "pin_script_globals"]

#: ``DefaultExperiment`` of every unit (docs/spec.md, section 4: T_sim 300 s, step 0.01 s).
DEFAULT_EXPERIMENT = {"startTime": 0.0, "stopTime": 300.0, "stepSize": 0.01}

_INSTANTIATED, _INITIALIZING, _STEPPING = 0, 1, 2

_KIND_CLASS = {"real": Real, "integer": Integer, "boolean": Boolean}


_py_incref = ctypes.pythonapi.Py_IncRef
_py_incref.argtypes = [ctypes.py_object]
_py_incref.restype = None


def _pin_for_fatal(slave: Fmi2Slave) -> None:
    """Take one permanent extra reference to what PythonFMU over-releases after an exception.

    See :meth:`BlockSlave._fail`. The objects are leaked on purpose; without this, a master that
    frees (or resets) an instance after a failed call corrupts the interpreter's memory.
    """
    for obj in (slave, slave.log_queue, type(slave)):
        _py_incref(obj)


def pin_script_globals(namespace: dict) -> None:
    """Compensate PythonFMU 0.7.0's release of a borrowed reference to the slave module's globals.

    Every ``fmi2Instantiate`` of a PythonFMU FMU re-executes the slave script's source in the
    module's globals and then releases one reference to that dictionary that it never took
    (``Py_DECREF(PyModule_GetDict(...))``). A script without enough module-level functions then has
    its globals freed under it and the host crashes, typically at the next garbage collection. Each
    slave script calls this once at top level, so every execution of its body takes the one extra,
    never-released reference that the following release consumes.

    Parameters
    ----------
    namespace : dict
        ``globals()`` of the slave script.
    """
    _py_incref(namespace)


def _typed(kind: str, value: Any) -> Any:
    """Convert a declared start value to the Python type of its FMI kind."""
    if kind == "real":
        return float(value)
    if kind == "integer":
        return int(value)
    if kind == "boolean":
        return bool(value)
    raise ValueError(f"unknown variable kind {kind!r}")


class VariableLayout:
    """Value-reference layout of one Block class (computed once per class).

    Parameters
    ----------
    block : type of Block
        The core block class.

    Attributes
    ----------
    variables : tuple of (Variable, str)
        Every FMI variable in value-reference order with its role: ``"input"``, ``"output"``,
        ``"parameter"`` or ``"calculated"``.
    inputs, outputs, parameters, calculated : slice
        Value-reference ranges of each role.
    real, integer, boolean : frozenset of int
        Value references of each kind.
    settable_init : frozenset of int
        References that may be set before initialization ends (inputs and parameters).
    settable_step : frozenset of int
        References that may be set while stepping (inputs).
    lazy : frozenset of int
        References computed at initialization (outputs and calculated parameters).
    """

    def __init__(self, block: type[Block]) -> None:
        for group_name in ("INPUTS", "OUTPUTS", "PARAMETERS", "CALCULATED"):
            for var in getattr(block, group_name):
                if var.kind not in _KIND_CLASS:
                    raise TypeError(f"{block.__name__}.{group_name}: variable {var.name} has "
                                    f"unsupported kind {var.kind!r}")
        roles = (("input", block.INPUTS), ("output", block.OUTPUTS),
                 ("parameter", block.PARAMETERS), ("calculated", block.CALCULATED))
        variables: list[tuple[Variable, str]] = []
        ranges: dict[str, slice] = {}
        for role, group in roles:
            start = len(variables)
            variables.extend((v, role) for v in group)
            ranges[role] = slice(start, len(variables))
        names = [v.name for v, _ in variables]
        if len(set(names)) != len(names):
            dupes = sorted({n for n in names if names.count(n) > 1})
            raise ValueError(f"{block.__name__}: duplicate variable names {dupes}")
        self.block = block
        self.variables: tuple[tuple[Variable, str], ...] = tuple(variables)
        self.inputs, self.outputs = ranges["input"], ranges["output"]
        self.parameters, self.calculated = ranges["parameter"], ranges["calculated"]
        self.real = frozenset(i for i, (v, _) in enumerate(variables) if v.kind == "real")
        self.integer = frozenset(i for i, (v, _) in enumerate(variables) if v.kind == "integer")
        self.boolean = frozenset(i for i, (v, _) in enumerate(variables) if v.kind == "boolean")
        self.settable_init = frozenset(range(self.inputs.start, self.inputs.stop)) | frozenset(
            range(self.parameters.start, self.parameters.stop))
        self.settable_step = frozenset(range(self.inputs.start, self.inputs.stop))
        self.lazy = frozenset(range(self.outputs.start, self.outputs.stop)) | frozenset(
            range(self.calculated.start, self.calculated.stop))
        #: the whole input / output range as a list when every variable in it is Real (else
        #: None): the requests a master makes every step, served without per-reference checks
        self.real_input_refs: list[int] | None = _all_real(self.inputs, self.real)
        self.real_output_refs: list[int] | None = _all_real(self.outputs, self.real)
        self.parameter_names: tuple[str, ...] = tuple(v.name for v in block.PARAMETERS)
        self.start_values: tuple[Any, ...] = tuple(_typed(v.kind, v.start) for v, _ in variables)
        index = {v.name: i for i, (v, _) in enumerate(variables)}
        input_names = set(block.input_names())
        deps: dict[str, tuple[int, ...]] = {}
        for var in block.OUTPUTS:
            if var.depends_on is None:
                raise ValueError(f"{block.__name__}: output {var.name} declares no depends_on")
            unknown = [n for n in var.depends_on if n not in input_names]
            if unknown:
                raise ValueError(f"{block.__name__}: output {var.name} depends on {unknown}, "
                                 "which are not inputs")
            deps[var.name] = tuple(sorted(index[n] for n in var.depends_on))
        #: output name -> value references of the inputs it depends on directly
        self.output_dependencies: dict[str, tuple[int, ...]] = deps


def _all_real(refs: slice, real: frozenset) -> list[int] | None:
    out = list(range(refs.start, refs.stop))
    return out if out and real.issuperset(out) else None


@cache
def layout_of(block: type[Block]) -> VariableLayout:
    """The (cached) :class:`VariableLayout` of a Block class."""
    return VariableLayout(block)


class BlockSlave(Fmi2Slave):
    """Abstract PythonFMU slave wrapping the core block named by :attr:`BLOCK`.

    Subclasses set the class attribute ``BLOCK`` to a :class:`~hsvl1.block.Block` subclass and
    nothing else; the subclass name becomes the FMI model name (it should equal
    ``BLOCK.MODEL_NAME``).
    """

    author = "hypersonic-l1-cosim"
    #: PythonFMU's categories plus the one of a diverged state (:class:`BlockDivergedError`)
    log_categories = {**Fmi2Slave.log_categories, DIVERGED_LOG_CATEGORY: (
        "A step refused because the unit's state would become non-finite: the simulated system "
        "diverged (logged with status error; the step returns fmi2Discard).")}
    version = "0.1.0"
    default_experiment = DefaultExperiment(start_time=DEFAULT_EXPERIMENT["startTime"],
                                           stop_time=DEFAULT_EXPERIMENT["stopTime"],
                                           step_size=DEFAULT_EXPERIMENT["stepSize"])

    @property
    @abstractmethod
    def BLOCK(self) -> type[Block]:  # noqa: N802  (class attribute in subclasses)
        """The core Block class this slave wraps (a class attribute in concrete subclasses)."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        # PythonFMU 0.7.0's binary corrupts the heap at process exit unless its finalizer runs
        # before the C++ static destructors; once per binary (fmi_exit docstring; docs/hosts.md,
        # "What a host needs").
        reason = register_clean_exit(self.resources, type(self).__name__)
        if reason is not None:
            self.log(reason, Fmi2Status.warning)
        block_cls = self.BLOCK
        # a kernel missing for this host's Python (an FMU carries kernels for the CPython
        # versions of its build machine, build_fmus.py) is said once per instance
        missing = kernels.missing_warning(type(self).__name__, block_cls.KERNELS)
        if missing is not None:
            self.log(missing, Fmi2Status.warning)
        for warning in HOST_WARNINGS:  # a host Python newer than tested (hsvl1.host)
            self.log(warning, Fmi2Status.warning)
        # (ignore: a class object is hashable; mypy checks the Block instances' __hash__ instead)
        lay = layout_of(block_cls)  # type: ignore[arg-type]
        self._layout = lay
        self.description = block_cls.DESCRIPTION or None
        self._v: list[Any] = list(lay.start_values)
        self._mode = _INSTANTIATED
        self._block: Block | None = None
        self._built_from: tuple[Any, ...] | None = None
        self._lazy_valid = False
        self._stepped = False  # a step has succeeded since initialization (start-up hold)
        #: where a sampled block stands in its sample period (None: continuous, or not stepping)
        self._clock: SampleClock | None = None
        self._in = lay.inputs
        self._out = lay.outputs
        v = self._v
        for i, (var, role) in enumerate(lay.variables):
            self.register_variable(self._make_variable(var, role, i, v), nested=False)

    # -- registration ----------------------------------------------------------------------------
    @staticmethod
    def _make_variable(var: Variable, role: str, i: int, v: list[Any]) -> ScalarVariable:
        cls = _KIND_CLASS[var.kind]
        if role == "input":
            kw = dict(causality=Fmi2Causality.input, variability=Fmi2Variability.continuous
                      if var.kind == "real" else Fmi2Variability.discrete)
        elif role == "output":
            kw = dict(causality=Fmi2Causality.output, variability=Fmi2Variability.continuous
                      if var.kind == "real" else Fmi2Variability.discrete,
                      initial=Fmi2Initial.calculated)
        elif role == "parameter":
            kw = dict(causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed,
                      initial=Fmi2Initial.exact)
        else:
            kw = dict(causality=Fmi2Causality.calculatedParameter,
                      variability=Fmi2Variability.fixed, initial=Fmi2Initial.calculated)
        desc = var.description or None

        def getter() -> Any:
            return v[i]

        def setter(x: Any) -> None:
            v[i] = x

        return cls(var.name, description=desc, getter=getter, setter=setter, **kw)

    # -- model description -------------------------------------------------------------------------
    def to_xml(self, model_options: dict[str, str] = dict()) -> Element:  # noqa: B006 (upstream)
        """Model description with units, dependencies, InitialUnknowns and DefaultExperiment."""
        root = super().to_xml(model_options)
        lay = self._layout
        variables = root.find("ModelVariables")
        assert variables is not None
        units = _annotate_variables(variables, lay)
        if units:
            unit_defs = Element("UnitDefinitions")
            for u in units:
                SubElement(unit_defs, "Unit", name=u)
            children = list(root)
            pos = next(i for i, c in enumerate(children) if c.tag == "CoSimulation") + 1
            root.insert(pos, unit_defs)
        exp = root.find("DefaultExperiment")
        if exp is None:
            exp = Element("DefaultExperiment")
            root.insert(list(root).index(variables), exp)
        for key, value in DEFAULT_EXPERIMENT.items():
            exp.set(key, repr(float(value)))
        for old in root.findall("ModelStructure"):
            root.remove(old)
        _add_model_structure(SubElement(root, "ModelStructure"), lay)
        return root

    # -- FMI life cycle ----------------------------------------------------------------------------
    def enter_initialization_mode(self) -> None:
        """Enter initialization mode (outputs become computed on demand)."""
        self._mode = _INITIALIZING
        self._lazy_valid = False

    def exit_initialization_mode(self) -> None:
        """Build and initialize the core block from the current parameters and inputs; a sampled
        block's first step is a sample instant."""
        if not (self._lazy_valid and self._block is not None):
            self._initialize_block()
        self._mode = _STEPPING
        self._stepped = False
        self._clock = _clock_of(self._block)

    def do_step(self, current_time: float, step_size: float) -> bool:
        """One communication step; ``False`` (fmi2Discard) when the block refuses its inputs.

        A sampled block (one with a :attr:`~hsvl1.block.Block.sample_period` ``T_s``) accepts
        every ``h = T_s / n`` (:mod:`hsvl1.sampling`): at a sample instant it runs the block's
        ``do_step(t, T_s, inputs)``, in between its outputs hold; any other step is refused with
        one message naming ``T_s`` and ``h``.
        """
        v = self._v
        block = self._block
        clock = self._clock
        h = step_size
        if clock is not None:
            # h = T_s at a sample instant (every step of a master at T_s): nothing to check
            e = clock.elapsed
            if not (step_size == clock.period and (e is None or e >= clock.due_after)):
                why = clock.refusal(self.modelName, step_size)
                if why is not None:
                    self._stepped = True
                    self.log(why, Fmi2Status.error)
                    return False
                if not clock.due():
                    return self._hold(clock, step_size)
            h = clock.period
        try:
            block.do_step(current_time, h, v[self._in])  # type: ignore[union-attr]
        except BlockInputError as exc:
            if not self._stepped and self._startup_hold(h, v[self._in]):
                self._stepped = True  # only the first step after initialization is held
                self.log(f"{self.modelName}: first step at t={current_time!r} with measurements "
                         "that are not physical yet (connectors not initialized by the master?) "
                         f"refused ({exc}); step skipped, outputs held at their initialized "
                         "values", Fmi2Status.warning)
                if clock is not None:
                    clock.elapsed = step_size  # the step started at a sample instant
                return True
            self._stepped = True
            self.log(str(exc), Fmi2Status.error, DIVERGED_LOG_CATEGORY
                     if isinstance(exc, BlockDivergedError) else None)
            return False
        except Exception as exc:
            if block is None:
                self._fail(f"{self.modelName}: fmi2DoStep called before initialization",
                           Fmi2Status.fatal, exc)
            self._fail(f"{self.modelName}: step at t={current_time!r} failed: "
                       f"{type(exc).__name__}: {exc}", Fmi2Status.fatal, exc)
        v[self._out] = block.outputs()  # type: ignore[union-attr]
        if clock is not None:
            clock.elapsed = step_size  # the step started at a sample instant (SampleClock.advance)
        self._stepped = True
        return True

    def _hold(self, clock: SampleClock, step_size: float) -> bool:
        """A step between two sample instants: the outputs hold, the block is not called.

        The inputs are not sampled, but a non-finite one is still refused (fmi2Discard, the
        message naming it), as at a sample instant.
        """
        try:
            self._block.check_inputs(self._v[self._in])  # type: ignore[union-attr]
        except BlockInputError as exc:
            self._stepped = True
            self.log(str(exc), Fmi2Status.error)
            return False
        clock.advance(step_size)
        return True

    def _startup_hold(self, step_size: float, inputs: Sequence[Any]) -> bool:
        """Whether a refused first step is the start of a master that propagated nothing.

        True if the block declares ``unphysical_start(inputs)`` (the controllers: measured
        airspeed finite and ``<= 0``) and it holds, every input is finite, and the step size is
        finite and ``> 0`` (a sampled block's step was checked against its sample period before:
        :meth:`do_step`). So a non-finite input or a wrong step is still refused on the first step
        too.
        """
        unphysical = getattr(self._block, "unphysical_start", None)
        if unphysical is None or not inputs or not unphysical(inputs):
            return False
        if not all(math.isfinite(x) for x in inputs):
            return False
        return math.isfinite(step_size) and step_size > 0.0

    # -- failure path --------------------------------------------------------------------------
    def _fail(self, message: str, status: Fmi2Status = Fmi2Status.error,
              exc: BaseException | None = None) -> NoReturn:
        """Log ``message`` and raise, so that the FMI call returns a non-OK status.

        PythonFMU 0.7.0 turns any exception into ``fmi2Fatal`` and then releases its references to
        the slave object, its log queue and the slave class, and releases them a second time in
        ``fmi2FreeInstance`` or ``fmi2Reset``. That second release would free live objects and crash
        the host later; :func:`_pin_for_fatal` takes one extra, never-released reference to each
        beforehand (a few hundred bytes leaked per failed call, only on the failure path).
        """
        self.log(message, status)
        _pin_for_fatal(self)
        if exc is None:
            exc = ValueError(message)
        raise exc

    # -- block construction ------------------------------------------------------------------------
    def _parameter_values(self) -> tuple[Any, ...]:
        return tuple(self._v[self._layout.parameters])

    def _build_block(self) -> Block:
        """Construct the core block from the current parameter values (logging refusals)."""
        lay = self._layout
        values = self._parameter_values()
        try:
            block = lay.block(dict(zip(lay.parameter_names, values, strict=True)))
        except BlockParameterError as exc:
            self._fail(str(exc), Fmi2Status.error, exc)
        except MissingRequirementError as exc:  # a solver the cache cannot replace (hsvl1.host)
            self._fail(f"{self.modelName}: {exc}", Fmi2Status.error, exc)
        except Exception as exc:
            self._fail(f"{self.modelName}: building the block failed: {type(exc).__name__}: "
                       f"{exc}", Fmi2Status.fatal, exc)
        self._built_from = values
        return block

    def _initialize_block(self) -> None:
        """Build the block, initialize it with the current inputs, copy outputs and calculated."""
        lay = self._layout
        self._block = None
        self._lazy_valid = False
        block = self._build_block()
        try:
            block.initialize(self._v[lay.inputs])
        except (BlockParameterError, BlockInputError) as exc:
            self._fail(str(exc), Fmi2Status.error, exc)
        except MissingRequirementError as exc:  # a solver the cache cannot replace (hsvl1.host)
            self._fail(f"{self.modelName}: {exc}", Fmi2Status.error, exc)
        except Exception as exc:
            self._fail(f"{self.modelName}: initialization failed: {type(exc).__name__}: {exc}",
                       Fmi2Status.fatal, exc)
        self._copy_results(block)
        self._block = block
        self._lazy_valid = True

    def _copy_results(self, block: Block) -> None:
        lay = self._layout
        v = self._v
        v[lay.outputs] = list(block.outputs())
        calc = list(block.calculated())
        if len(calc) != lay.calculated.stop - lay.calculated.start:
            self._fail(f"{self.modelName}: calculated() returned {len(calc)} values, "
                       f"{lay.calculated.stop - lay.calculated.start} declared", Fmi2Status.fatal)
        v[lay.calculated] = calc

    # -- getters and setters (batched, type-checked) ----------------------------------------------
    def _check_get(self, vrs: Sequence[int], kind: frozenset, kind_name: str) -> None:
        if not kind.issuperset(vrs):
            bad = next(vr for vr in vrs if vr not in kind)
            self._fail(f"{self.modelName}: variable with valueReference={bad} is not of type "
                       f"{kind_name}", Fmi2Status.error, TypeError(bad))
        if (self._mode == _INITIALIZING and not self._lazy_valid
                and not self._layout.lazy.isdisjoint(vrs)):
            self._initialize_block()

    def _check_set(self, vrs: Sequence[int], kind: frozenset, kind_name: str) -> None:
        if not kind.issuperset(vrs):
            bad = next(vr for vr in vrs if vr not in kind)
            self._fail(f"{self.modelName}: variable with valueReference={bad} is not of type "
                       f"{kind_name}", Fmi2Status.error, TypeError(bad))
        lay = self._layout
        if self._mode == _STEPPING:
            if not lay.settable_step.issuperset(vrs):
                bad = next(vr for vr in vrs if vr not in lay.settable_step)
                msg = (f"{self.modelName}: variable {lay.variables[bad][0].name} cannot be set "
                       "after initialization (only inputs can)")
                self._fail(msg)
        else:
            if not lay.settable_init.issuperset(vrs):
                bad = next(vr for vr in vrs if vr not in lay.settable_init)
                msg = (f"{self.modelName}: variable {lay.variables[bad][0].name} "
                       f"({lay.variables[bad][1]}) cannot be set")
                self._fail(msg)
            self._lazy_valid = False

    def get_real(self, vrs: list[int]) -> list[float]:
        """Batched ``fmi2GetReal``."""
        if self._mode == _STEPPING and vrs == self._layout.real_output_refs:
            return self._v[self._out]  # every output, in order: nothing to check
        self._check_get(vrs, self._layout.real, "Real")
        v = self._v
        return [v[vr] for vr in vrs]  # numbers; PythonFMU converts with PyFloat_AsDouble

    def get_integer(self, vrs: list[int]) -> list[int]:
        """Batched ``fmi2GetInteger``."""
        self._check_get(vrs, self._layout.integer, "Integer")
        v = self._v
        return [int(v[vr]) for vr in vrs]

    def get_boolean(self, vrs: list[int]) -> list[bool]:
        """Batched ``fmi2GetBoolean``."""
        self._check_get(vrs, self._layout.boolean, "Boolean")
        v = self._v
        return [bool(v[vr]) for vr in vrs]

    def set_real(self, vrs: list[int], values: list[float]) -> None:
        """Batched ``fmi2SetReal``."""
        if self._mode == _STEPPING and vrs == self._layout.real_input_refs:
            self._v[self._in] = values  # every input, in order: nothing to check
            return
        self._check_set(vrs, self._layout.real, "Real")
        v = self._v
        for vr, x in zip(vrs, values, strict=True):
            v[vr] = x

    def set_integer(self, vrs: list[int], values: list[int]) -> None:
        """Batched ``fmi2SetInteger``."""
        self._check_set(vrs, self._layout.integer, "Integer")
        v = self._v
        for vr, x in zip(vrs, values, strict=True):
            v[vr] = int(x)

    def set_boolean(self, vrs: list[int], values: list[bool]) -> None:
        """Batched ``fmi2SetBoolean``."""
        self._check_set(vrs, self._layout.boolean, "Boolean")
        v = self._v
        for vr, x in zip(vrs, values, strict=True):
            v[vr] = bool(x)

    # -- FMU state -------------------------------------------------------------------------------
    def _get_fmu_state(self) -> dict[str, Any]:
        """Values, mode and core block state, as plain JSON-compatible data (a deep copy)."""
        state = {
            "model": self.modelName,
            "mode": self._mode,
            "values": list(self._v),
            "lazy_valid": self._lazy_valid,
            "stepped": self._stepped,
            "clock": None if self._clock is None else self._clock.get_state(),
            "block": None if self._block is None else self._block.get_state(),
        }
        # A JSON round trip makes the snapshot independent of the live objects and makes
        # get/set behave exactly like serialize/deserialize (floats round-trip bit for bit).
        return json.loads(json.dumps(state, allow_nan=True))

    def _set_fmu_state(self, state: dict[str, Any]) -> None:
        """Restore :meth:`_get_fmu_state`, rebuilding the core block if needed."""
        if state.get("model") != self.modelName:
            self._fail(f"{self.modelName}: FMU state belongs to model {state.get('model')!r}")
        lay = self._layout
        values = list(state["values"])
        if len(values) != len(self._v):
            self._fail(f"{self.modelName}: FMU state has {len(values)} values, "
                       f"expected {len(self._v)}")
        self._v[:] = [_typed(var.kind, x)
                      for x, (var, _) in zip(values, lay.variables, strict=True)]
        block_state = state["block"]
        if block_state is None:
            self._block = None
            self._built_from = None
        else:
            if self._block is None or self._built_from != self._parameter_values():
                block = self._build_block()
                try:
                    block.initialize(self._v[lay.inputs])
                except Exception as exc:
                    self._fail(f"{self.modelName}: rebuilding the block for the FMU state "
                               f"failed: {type(exc).__name__}: {exc}", Fmi2Status.error, exc)
                self._block = block
            self._block.set_state(block_state)
        self._mode = int(state["mode"])
        self._lazy_valid = bool(state["lazy_valid"]) and self._block is not None
        self._stepped = bool(state.get("stepped", True))
        self._clock = _clock_of(self._block) if self._mode == _STEPPING else None
        if self._clock is not None:
            self._clock.set_state(state.get("clock"))


def _clock_of(block: Block | None) -> SampleClock | None:
    """A fresh :class:`~hsvl1.sampling.SampleClock` of a sampled block (None: continuous)."""
    period = None if block is None else block.sample_period
    return None if period is None else SampleClock(period)


def _annotate_variables(variables: Element, lay: VariableLayout) -> list[str]:
    """Set each ScalarVariable's ``unit`` and ``min``/``max``; the units used, in order."""
    units: list[str] = []
    for elem, (var, _role) in zip(variables, lay.variables, strict=True):
        if var.unit and var.unit != "-" and var.kind == "real":
            typ = elem.find("Real")
            assert typ is not None
            typ.set("unit", var.unit)
            if var.unit not in units:
                units.append(var.unit)
        if var.kind in ("real", "integer") and (var.min is not None or var.max is not None):
            typ = elem.find("Real" if var.kind == "real" else "Integer")
            assert typ is not None
            for attr, bound in (("min", var.min), ("max", var.max)):
                if bound is not None:  # repr: exact round trip; FMI bounds are inclusive
                    typ.set(attr, repr(float(bound)) if var.kind == "real"
                            else str(int(bound)))
    return units


def _add_model_structure(structure: Element, lay: VariableLayout) -> None:
    """``Outputs`` with their dependencies and the ``InitialUnknowns`` under ``structure``."""
    param_idx = [i + 1 for i in range(lay.parameters.start, lay.parameters.stop)]
    if lay.outputs.stop > lay.outputs.start:
        outs = SubElement(structure, "Outputs")
        for i in range(lay.outputs.start, lay.outputs.stop):
            name = lay.variables[i][0].name
            deps = [j + 1 for j in lay.output_dependencies[name]]
            SubElement(outs, "Unknown", index=str(i + 1),
                       dependencies=" ".join(map(str, deps)))
    lazy = sorted(lay.lazy)
    if lazy:
        init = SubElement(structure, "InitialUnknowns")
        for i in lazy:
            var, role = lay.variables[i]
            if role == "output":
                deps = sorted(set(j + 1 for j in lay.output_dependencies[var.name])
                              | set(param_idx))
            else:
                deps = param_idx
            SubElement(init, "Unknown", index=str(i + 1),
                       dependencies=" ".join(map(str, deps)))
