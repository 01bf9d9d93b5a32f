"""Plain data passed between the CLI, the execution layer and the engines."""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

__all__ = ["ConfigError", "Envelope", "EnvelopeCheck", "RunResult", "RunSpec", "StartValue",
           "ENGINES", "SCHEMES", "INT32_MIN", "INT32_MAX", "DIVERGED_LOG_CATEGORY"]

SCHEMES = ("gauss-seidel", "jacobi")
ENGINES = ("fmi", "direct")

StartValue = bool | int | float

#: Range of an FMI 2.0 Integer (a C ``int``, 32 bits).
INT32_MIN, INT32_MAX = -2**31, 2**31 - 1

#: FMI log category under which a unit reports that its state would become non-finite (the
#: system diverged; ``hsvl1.block.DIVERGED_LOG_CATEGORY`` for the project's units, declared in
#: their ``LogCategories``). A doStep Discard with such a message is the envelope's "non-finite
#: state" (cosim/README.md, "How a run is executed"), i.e. ``unstable``, not an ``error``; any
#: FMU may use the category.
DIVERGED_LOG_CATEGORY = "logStateDiverged"


class ConfigError(ValueError):
    """A run cannot be set up (unknown ``--set`` target, bad connection, bad step); one line."""


@dataclass(frozen=True)
class EnvelopeCheck:
    """One divergence limit (``[[envelope]]`` of ``cosim/study/scenarios.toml``): the run stops as
    *unstable* once ``|signal - minus| > limit`` (``|signal| > limit`` without ``minus``).

    Attributes
    ----------
    signal : str
        ``"Component.variable"`` (output or calculated parameter); the check is skipped when the
        component is not part of the run (dropped), refused when it lacks the variable.
    limit : float
        In the signal's unit, or in degrees when ``unit == "deg"`` (the signal then is in rad).
    minus : str
        Optional second ``"Component.variable"`` subtracted from ``signal``.
    unit : str
        Unit shown in the message.
    digits : int
        Minimum significant digits of the message (:func:`cosim.engine.schedule.exceeds`).
    """

    signal: str
    limit: float
    minus: str = ""
    unit: str = ""
    digits: int = 4

    @property
    def label(self) -> str:
        """``"|alpha|"`` or ``"|V - V_ref|"``: how the message names the checked quantity."""
        a = self.signal.partition(".")[2]
        return f"|{a} - {self.minus.partition('.')[2]}|" if self.minus else f"|{a}|"

    @property
    def threshold(self) -> float:
        """The limit in the signal's unit."""
        return math.radians(self.limit) if self.unit == "deg" else self.limit

    def shown(self, value: float) -> float:
        """``value`` (signal unit) in the unit of the message."""
        return math.degrees(value) if self.unit == "deg" else value


@dataclass(frozen=True)
class Envelope:
    """The divergence envelope (``[[envelope]]`` of ``cosim/study/scenarios.toml``): a tuple of
    :class:`EnvelopeCheck` (empty: none)."""

    checks: tuple[EnvelopeCheck, ...] = ()

    def limit(self, signal: str) -> float:
        """The limit of the check on ``signal`` (``KeyError`` if none)."""
        for c in self.checks:
            if c.signal == signal:
                return c.limit
        raise KeyError(signal)


@dataclass(frozen=True)
class RunSpec:
    """Everything that defines one run; picklable, so it can be sent to a worker process.

    Attributes
    ----------
    ssp : str
        Path of the ``.ssp`` (or ``.ssd``) describing the full (augmented) system.
    scenario, controller : str
        Labels (``"I"`` .. ``"VI"``, ``"baseline"`` | ``"augmented"``).
    drop : tuple of str
        Components removed from the full system for this run (the controller configuration).
    start_values : mapping
        ``{"Component.variable": value}``: scenario values, then ``--set`` overrides. Targets in
        dropped components are ignored.
    seed : int
        Given to every component with a ``seed`` variable unless ``start_values`` sets it.
    t_end, step : float
        Horizon and communication step [s]; ``t_end`` must be a multiple of ``step``.
    scheme : str
        ``"gauss-seidel"`` or ``"jacobi"``.
    engine : str
        ``"fmi"`` or ``"direct"``.
    order : tuple of str
        Explicit execution order by component (or model) name; empty (default): derived from the
        SSD's connections and the units' timing (:func:`cosim.engine.schedule.execution_order`).
    envelope : Envelope
        Divergence checks; default: none (:func:`cosim.study.api.plan` gives those of the experiment
        file, ``scenarios.toml``).
    label : str
        File stem for outputs, ``"<scenario>_<controller>"`` by default.
    blocks : mapping
        Direct engine only: ``{model name: "module:Class"}`` overriding the core block declared
        in the unit's ``unit.toml`` (used by tests; see :mod:`cosim.system.declarations`).
    reduce : str
        ``"package.module:function"`` applied to the result in the worker before it travels back
        (:func:`cosim.engine.dispatch.run_one`), e.g. to keep metrics and drop the time series;
        empty (default): the whole result.
    run_timeout : float or None
        Wall-clock limit of the run [s] (``--run-timeout``); ``None`` (default): derived from the
        horizon (:func:`cosim.runner.isolation.run_time_limit`). A run past it is killed and ends in
        ``error`` naming the call, the unit and the time it was in.
    """

    ssp: str
    scenario: str
    controller: str
    drop: tuple[str, ...] = ()
    start_values: Mapping[str, StartValue] = field(default_factory=dict)
    seed: int = 1
    t_end: float = 300.0
    step: float = 0.01
    scheme: str = "gauss-seidel"
    engine: str = "fmi"
    order: tuple[str, ...] = ()
    envelope: Envelope = Envelope()
    label: str = ""
    blocks: Mapping[str, str] = field(default_factory=dict)
    reduce: str = ""
    run_timeout: float | None = None

    @property
    def name(self) -> str:
        """Output file stem."""
        return self.label or f"{self.scenario}_{self.controller}"

    def n_steps(self) -> int:
        """Number of communication steps; raises :class:`ConfigError` if not integral."""
        if not self.step > 0:
            raise ConfigError(f"step must be > 0, got {self.step!r}")
        if not self.t_end > 0:
            raise ConfigError(f"t-end must be > 0, got {self.t_end!r}")
        n = int(round(self.t_end / self.step))
        if abs(n * self.step - self.t_end) > 1e-9 * max(1.0, self.t_end):
            raise ConfigError(f"t-end {self.t_end!r} s is not a multiple of the step {self.step} s")
        return n


@dataclass
class RunResult:
    """Outcome of one run.

    Attributes
    ----------
    spec : RunSpec
    status : str
        ``"ok"``, ``"unstable"`` (left the envelope; data up to then) or ``"error"``.
    t_unstable : float or None
        Time at which the envelope was left.
    message : str
        Reason for ``unstable``/``error``; empty when ok.
    time : numpy.ndarray
        ``t_k = k h`` for the rows of ``data``.
    names : tuple of str
        Column names of ``data`` (plain output names, ``Component.name`` where ambiguous).
    data : numpy.ndarray
        Logged outputs, one row per ``t_k`` (see :mod:`cosim.engine.schedule` for the timing).
    calculated : dict
        ``{component: {name: value}}`` calculated parameters after initialization (e.g. the trim).
    info : dict
        Metadata: engine, scheme, seed, FMU GUIDs, start values applied, wall time, ...
    fmu_messages : list of str
        Warnings and errors the units logged.
    """

    spec: RunSpec
    status: str
    t_unstable: float | None = None
    message: str = ""
    time: np.ndarray = field(default_factory=lambda: np.zeros(0))
    names: tuple[str, ...] = ()
    data: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))
    calculated: dict[str, dict[str, float]] = field(default_factory=dict)
    info: dict[str, Any] = field(default_factory=dict)
    fmu_messages: list[str] = field(default_factory=list)

    def signal(self, name: str) -> np.ndarray:
        """Column ``name`` of :attr:`data` (``KeyError`` if absent)."""
        try:
            return self.data[:, self.names.index(name)]
        except ValueError:
            raise KeyError(name) from None

    def has(self, name: str) -> bool:
        """True if :attr:`names` contains ``name``."""
        return name in self.names
