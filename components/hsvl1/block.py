"""The one interface every simulation block of the core offers.

Each of the six units of the system (vehicle, baseline, three L1 augmenters, reference generator) is
a :class:`Block` in the core. The FMU adapters (``components/<ModelName>/``) and the master's direct
engine (``cosim``) drive blocks only through this interface, so that a co-simulation through FMI and
an in-process run execute the very same arithmetic.

Timing convention (docs/spec.md, sections 1 and 6)
-----------------------------------------
Time is ``t_k = k h``. :meth:`Block.initialize` is called once with the inputs at ``t_0`` and makes
the outputs valid at ``t_0``. :meth:`Block.do_step` is called with the inputs at ``t_k`` and

* for a *continuous* block (the vehicle) integrates over ``[t_k, t_k + h]`` with the inputs held and
  leaves the outputs valid at ``t_{k+1}`` (ordinary FMI semantics);
* for a *sampled* block (reference generator, controllers) samples its inputs at ``t_k`` and leaves
  the outputs it holds over ``[t_k, t_{k+1})``, then advances its internal state to ``t_{k+1}``.

With the Gauss-Seidel order reference, augmenters, baseline, vehicle this gives the commands
computed from the measurements at ``t_k`` applied over the same step; Jacobi adds one step of delay.
"""

from __future__ import annotations

import math
import sys
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, ClassVar

_isfinite = math.isfinite
#: This package's name (``hsvl1``, or an FMU's per-build name).
_PACKAGE = __name__.rpartition(".")[0]

#: Smallest positive normal double: the ``min`` that stands for "> 0" on a Real (FMI 2 bounds are
#: inclusive, see :class:`Variable`).
POSITIVE: float = sys.float_info.min
#: Largest double below 1: the ``max`` that stands for "< 1".
BELOW_ONE: float = math.nextafter(1.0, 0.0)
#: Range of an FMI 2 Integer (``fmi2Integer`` is a C ``int``, 32 bits).
INT32_MIN, INT32_MAX = -2**31, 2**31 - 1


class BlockInputError(ValueError):
    """An input of :meth:`Block.do_step` was refused (non-finite value, wrong step size).

    The block's state is left as it was before the call.
    """


class BlockDivergedError(BlockInputError):
    """A step was refused because the block's own state would become non-finite.

    The simulated system has diverged (not a wrong input): the FMU adapter logs it under the log
    category :data:`DIVERGED_LOG_CATEGORY` and returns ``fmi2Discard``; masters that know the
    category (the project's) stop the run as ``unstable`` (non-finite state: the envelope of
    docs/spec.md, section 6)
    instead of ``error``. The block's state is left as it was before the call.

    The class attribute ``log_category`` carries that category, so that a master driving the
    block in-process without FMI (the project's direct engine) recognises the refusal by it,
    without importing this package.
    """

    log_category = "logStateDiverged"  # = DIVERGED_LOG_CATEGORY, defined below


#: FMI log category of a :class:`BlockDivergedError` refusal (declared in every unit's
#: ``LogCategories``): a host can tell a diverged system from a failed unit.
DIVERGED_LOG_CATEGORY = BlockDivergedError.log_category


class BlockParameterError(ValueError):
    """A parameter value was refused when the block was built; the message names the parameter."""


@dataclass(frozen=True)
class Variable:
    """Declaration of one block variable, shared by the FMU adapters and the documentation.

    Attributes
    ----------
    name : str
        Exact variable name (also the FMI name).
    unit : str
        Unit, ``"-"`` when dimensionless, ``"rad"`` for angles.
    description : str
        One line for the model description.
    start : float
        Start value (parameters: default; outputs: value before initialization).
    kind : str
        ``"real"``, ``"integer"`` or ``"boolean"``.
    depends_on : tuple of str or None
        Outputs only: names of the inputs the output depends on *directly* within a step (FMI
        ``dependencies``); ``()`` when it depends on state only. ``None`` for inputs and parameters.
    min, max : float or None
        Inclusive physical bounds (FMI ``min``/``max`` attributes), ``None`` where unbounded. FMI 2
        cannot express an exclusive bound on a Real; ``> 0`` is declared as ``min=POSITIVE`` (the
        smallest positive normal double) and ``< 0`` as ``max=-POSITIVE``; the core check of the
        block stays the authority.
    """

    name: str
    unit: str
    description: str
    start: float = 0.0
    kind: str = "real"
    depends_on: tuple[str, ...] | None = None
    min: float | None = None
    max: float | None = None

    def __post_init__(self) -> None:
        lo, hi = self.min, self.max
        if lo is not None and hi is not None and not lo <= hi:
            raise ValueError(f"variable {self.name}: min {lo!r} > max {hi!r}")
        if (lo is not None and self.start < lo) or (hi is not None and self.start > hi):
            raise ValueError(f"variable {self.name}: start {self.start!r} outside "
                             f"[{lo!r}, {hi!r}]")


class Block:
    """Base class of the core blocks (see the module docstring for the timing convention).

    Subclasses declare :attr:`INPUTS`, :attr:`OUTPUTS`, :attr:`PARAMETERS` (and optionally
    :attr:`CALCULATED`, parameters computed at initialization) and are built from a mapping of
    parameter values; missing names take their declared start value.
    """

    MODEL_NAME: ClassVar[str] = ""
    DESCRIPTION: ClassVar[str] = ""
    INPUTS: ClassVar[tuple[Variable, ...]] = ()
    OUTPUTS: ClassVar[tuple[Variable, ...]] = ()
    PARAMETERS: ClassVar[tuple[Variable, ...]] = ()
    CALCULATED: ClassVar[tuple[Variable, ...]] = ()
    #: The compiled modules of this package the block's step runs where they are built
    #: (:mod:`hsvl1.kernels`); an FMU of the block bundles these and no others (build_fmus.py).
    KERNELS: ClassVar[tuple[str, ...]] = ()
    #: Sample period ``T_s`` [s] a *sampled* block is discretized for (its :meth:`do_step` takes
    #: ``h = T_s`` only); ``None`` for a continuous block, which integrates any ``h``. The FMU
    #: adapter steps a sampled block at its sample instants and holds its outputs in between, so
    #: that a master may use any communication step ``T_s / n`` (:mod:`hsvl1.sampling`).
    sample_period: float | None = None

    def __init__(self, parameters: Mapping[str, float] | None = None) -> None:
        values = {p.name: p.start for p in self.PARAMETERS}
        for name, value in (parameters or {}).items():
            if name not in values:
                raise BlockParameterError(f"{self.MODEL_NAME}: unknown parameter {name!r}")
            values[name] = value
        for p in self.PARAMETERS:
            v = values[p.name]
            if p.kind == "real":
                v = float(v)
                if not math.isfinite(v):
                    raise BlockParameterError(
                        f"{self.MODEL_NAME}: parameter {p.name} must be finite, got {v!r}")
            elif p.kind == "integer":
                if float(v) != int(v):
                    raise BlockParameterError(
                        f"{self.MODEL_NAME}: parameter {p.name} must be an integer, got {v!r}")
                v = int(v)
            else:
                v = bool(v)
            values[p.name] = v
        self.parameters: dict[str, Any] = values

    # -- interface -------------------------------------------------------------------------------
    def initialize(self, inputs: Sequence[float]) -> None:
        """Make the outputs valid at ``t_0`` given the inputs at ``t_0`` (in :attr:`INPUTS`
        order)."""
        raise NotImplementedError

    def do_step(self, t: float, h: float, inputs: Sequence[float]) -> None:
        """Advance one communication step (see the module docstring).

        Raises
        ------
        BlockInputError
            On a non-finite input or a refused step size; the state is then unchanged.
        """
        raise NotImplementedError

    def outputs(self) -> list[float]:
        """Current output values in :attr:`OUTPUTS` order."""
        raise NotImplementedError

    def calculated(self) -> list[float]:
        """Values of :attr:`CALCULATED` (valid after :meth:`initialize`)."""
        return []

    def get_state(self) -> dict[str, Any]:
        """Everything needed to resume bit-identically, as JSON-serializable plain values."""
        raise NotImplementedError

    def set_state(self, state: Mapping[str, Any]) -> None:
        """Restore what :meth:`get_state` returned."""
        raise NotImplementedError

    def unit_kernel(self) -> Any:
        """The C step of the block's compiled kernel for a compiled master loop: a ``PyCapsule``
        named ``hsvl1.unit_kernel.v1`` (``hsvl1/_unit_kernel.pxi``, :mod:`hsvl1.kernels`), valid
        while the block lives; ``None`` where the block runs its Python step (no kernel built,
        ``HSVL1_PURE_PYTHON``, a mode the kernel does not cover, or a subclass from outside this
        package that overrides :meth:`do_step` or :meth:`outputs`, which the loop would not
        call)."""
        cls = type(self)
        for name in ("do_step", "outputs"):
            owner = next(c for c in cls.__mro__ if name in c.__dict__)
            if not owner.__module__.startswith(_PACKAGE + "."):
                return None
        capsule = getattr(getattr(self, "_kernel", None), "capsule", None)
        return None if capsule is None else capsule()

    # -- helpers for subclasses ------------------------------------------------------------------
    @classmethod
    def input_names(cls) -> tuple[str, ...]:
        """Names of :attr:`INPUTS` in order."""
        return tuple(v.name for v in cls.INPUTS)

    @classmethod
    def output_names(cls) -> tuple[str, ...]:
        """Names of :attr:`OUTPUTS` in order."""
        return tuple(v.name for v in cls.OUTPUTS)

    def check_inputs(self, inputs: Sequence[float]) -> None:
        """Raise :class:`BlockInputError` naming the first non-finite input.

        Fast path: the sum of the inputs is finite only if every input is finite (a NaN or an
        infinity propagates through the additions), so a finite sum accepts the inputs with one C
        loop. A non-finite sum (a bad input, or an overflow of finite inputs) and any value ``sum``
        refuses fall back to the checking loop, which names the first non-finite input exactly as
        before (and accepts the overflow case).
        """
        try:
            if _isfinite(sum(inputs)):
                return
        except (TypeError, OverflowError):
            pass
        # not strict: a direct caller may leave out trailing inputs a law never reads (the L1
        # units' deficit inputs without saturation_aware)
        for var, value in zip(self.INPUTS, inputs, strict=False):
            if not math.isfinite(value):
                raise BlockInputError(
                    f"{self.MODEL_NAME}: input {var.name} is not finite ({value!r}); step refused")

    def require_positive(self, *names: str) -> None:
        """Raise :class:`BlockParameterError` unless every named parameter is > 0."""
        for name in names:
            if not self.parameters[name] > 0:
                raise BlockParameterError(
                    f"{self.MODEL_NAME}: parameter {name} must be > 0, "
                    f"got {self.parameters[name]!r}")
