"""Plain data passed between the CLI, the execution layer and the engines."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Mapping

import numpy as np

#: Default Gauss-Seidel execution order (SPEC section 6), by model name.
DEFAULT_ORDER: tuple[str, ...] = (
    "ReferenceGenerator", "L1Velocity", "L1FlightPath", "L1Pitch", "BaselineController",
    "HypersonicVehicle",
)

#: Model names of units whose outputs after a step are valid at the *end* of the step (continuous
#: units, see ``hsvl1.block``); all other units are sampled and hold their outputs over the step.
CONTINUOUS_MODELS: frozenset[str] = frozenset({"HypersonicVehicle"})

SCHEMES = ("gauss-seidel", "jacobi")
ENGINES = ("fmi", "direct")

StartValue = bool | int | float


class ConfigError(ValueError):
    """A run cannot be set up (unknown ``--set`` target, bad connection, bad step); one line."""


@dataclass(frozen=True)
class Envelope:
    """Divergence limits of SPEC section 6: the run stops as *unstable* outside them."""

    alpha_max_deg: float = 20.0
    dV_max: float = 2000.0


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
        Execution order by model (or component) name; others follow in SSD order.
    envelope : Envelope
    label : str
        File stem for outputs, ``"<scenario>_<controller>"`` by default.
    blocks : mapping
        Direct engine only: ``{model name: "module:Class"}`` overriding
        :data:`cosim.direct.BLOCK_REGISTRY` (used by tests).
    keep_data : bool
        ``False``: the worker reduces the result to its metrics (``info["metrics"]``) and drops the
        time series (Monte-Carlo campaigns, :mod:`cosim.montecarlo`).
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
    order: tuple[str, ...] = DEFAULT_ORDER
    envelope: Envelope = Envelope()
    label: str = ""
    blocks: Mapping[str, str] = field(default_factory=dict)
    keep_data: bool = True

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
        Logged outputs, one row per ``t_k`` (see :mod:`cosim.schedule` for the timing).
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
