"""Loader of ``scenarios.toml``: the scenarios, the controller configurations, the divergence
envelope and the Monte-Carlo switches; the master itself names no model (issue 12)."""

from __future__ import annotations

import tomllib
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from types import MappingProxyType
from typing import Any, Mapping, Sequence

from cosim.common.types import Envelope, EnvelopeCheck, StartValue

SCENARIO_FILE = Path(__file__).resolve().parent / "scenarios.toml"


class ScenarioError(ValueError):
    """Unknown scenario or controller, or a malformed ``scenarios.toml``; one-line message."""


@dataclass(frozen=True)
class Scenario:
    """One scenario: roman numeral, name and start values ``{"Component.variable": value}``."""

    key: str
    name: str
    start_values: Mapping[str, StartValue]


@dataclass(frozen=True)
class ControllerConfig:
    """A controller configuration: the components dropped from the full system and the start
    values ``{"Component.variable": value}`` it sets on the others (applied after the scenario's,
    before ``--set`` overrides; checked against the system by :func:`cosim.study.api.plan`).

    ``beyond_paper`` marks a configuration that is not one of the paper's (reports label it).
    """

    key: str
    description: str
    drop: tuple[str, ...]
    start_values: Mapping[str, StartValue] = field(default_factory=lambda: MappingProxyType({}))
    beyond_paper: bool = False


@dataclass(frozen=True)
class ScenarioBook:
    """Everything ``scenarios.toml`` defines."""

    scenarios: Mapping[str, Scenario]
    controllers: Mapping[str, ControllerConfig]
    seed: int
    step: float
    t_end: float
    envelope: Envelope = Envelope()
    #: ``"Component.variable"`` switches that make a scenario random (a seeded process is on).
    random_switches: tuple[str, ...] = ()

    def scenario(self, key: str) -> Scenario:
        """Scenario by roman numeral (``"I"`` .. ``"VI"``)."""
        try:
            return self.scenarios[key]
        except KeyError:
            raise ScenarioError(f"unknown scenario {key!r} (known: "
                                f"{', '.join(self.scenarios)})") from None

    def controller(self, key: str) -> ControllerConfig:
        """Controller configuration by key (``baseline``, ``augmented``, ``augmented-sat``)."""
        try:
            return self.controllers[key]
        except KeyError:
            raise ScenarioError(f"unknown controller {key!r} (known: "
                                f"{', '.join(self.controllers)})") from None


def _value(key: str, v: object) -> StartValue:
    if isinstance(v, (bool, int, float)):
        return v
    raise ScenarioError(f"{SCENARIO_FILE.name}: start value {key} must be a number or boolean")


@lru_cache(maxsize=4)
def load_scenarios(path: Path = SCENARIO_FILE) -> ScenarioBook:
    """Read and check the scenario file (cached).

    Raises
    ------
    ScenarioError
        If the file is malformed.
    """
    try:
        with open(path, "rb") as stream:
            raw = tomllib.load(stream)
    except (OSError, tomllib.TOMLDecodeError) as exc:
        raise ScenarioError(f"{path}: {exc}") from None
    try:
        scen = {}
        for key, item in raw["scenarios"].items():
            starts = {k: _value(k, v) for k, v in item.get("start_values", {}).items()}
            for k in starts:
                if k.count(".") < 1:
                    raise ScenarioError(f"{path.name}: scenario {key}: start value {k!r} is not "
                                        "Component.variable")
            scen[key] = Scenario(key, str(item["name"]), MappingProxyType(starts))
        ctrl = {k: _controller(path, k, v) for k, v in raw["controllers"].items()}
        d = raw.get("defaults", {})
        envelope = Envelope(tuple(_check(path, item) for item in raw.get("envelope", ())))
        switches = tuple(str(x) for x in raw.get("montecarlo", {}).get("random_switches", ()))
        for x in switches:
            if "." not in x:
                raise ScenarioError(f"{path.name}: montecarlo.random_switches entry {x!r} is not "
                                    "Component.variable")
        return ScenarioBook(MappingProxyType(scen), MappingProxyType(ctrl), int(d.get("seed", 1)),
                            float(d.get("step", 0.01)), float(d.get("t_end", 300.0)), envelope,
                            switches)
    except (KeyError, TypeError, AttributeError, ValueError) as exc:
        raise ScenarioError(f"{path}: malformed scenario file ({exc!r})") from None


_CONTROLLER_KEYS = {"description", "drop", "start_values", "beyond_paper"}


def _controller(path: Path, key: str, item: Mapping[str, object]) -> ControllerConfig:
    """One ``[controllers.X]`` table, checked (one-line :class:`ScenarioError` otherwise)."""
    where = f"{path.name}: controller {key}"
    extra = set(item) - _CONTROLLER_KEYS
    if extra:
        raise ScenarioError(f"{where}: unknown key(s) {', '.join(sorted(extra))} (allowed: "
                            f"{', '.join(sorted(_CONTROLLER_KEYS))})")
    drop = item.get("drop", ())
    if not isinstance(drop, list) or not all(isinstance(d, str) for d in drop):
        raise ScenarioError(f"{where}: drop must be a list of component names")
    raw_starts = item.get("start_values", {})
    if not isinstance(raw_starts, dict):
        raise ScenarioError(f"{where}: start_values must be a table of "
                            "\"Component.variable\" = value")
    starts = {}
    for target, value in raw_starts.items():
        comp, dot, var = target.partition(".")
        if not (comp and dot and var):
            raise ScenarioError(f"{where}: start value {target!r} is not Component.variable")
        if comp in drop:
            raise ScenarioError(f"{where}: start value {target!r} sets a component the "
                                "configuration drops")
        starts[target] = _value(target, value)
    flag = item.get("beyond_paper", False)
    if not isinstance(flag, bool):
        raise ScenarioError(f"{where}: beyond_paper must be true or false")
    return ControllerConfig(key, str(item.get("description", "")), tuple(drop),
                            MappingProxyType(starts), flag)


_CHECK_KEYS = {"signal", "limit", "minus", "unit", "digits"}


def _check(path: Path, item: Mapping[str, object]) -> EnvelopeCheck:
    """One ``[[envelope]]`` entry, checked (one-line :class:`ScenarioError` otherwise)."""
    extra = set(item) - _CHECK_KEYS
    if extra:
        raise ScenarioError(f"{path.name}: envelope entry has unknown key(s) {', '.join(sorted(extra))}")
    signal, minus = str(item["signal"]), str(item.get("minus", ""))
    for target in (signal, minus) if minus else (signal,):
        if "." not in target:
            raise ScenarioError(f"{path.name}: envelope signal {target!r} is not Component.variable")
    limit = item["limit"]
    if isinstance(limit, bool) or not isinstance(limit, (int, float)) or not limit > 0:
        raise ScenarioError(f"{path.name}: envelope limit of {signal} must be a number > 0, "
                            f"got {limit!r}")
    return EnvelopeCheck(signal, float(limit), minus, str(item.get("unit", "")),
                         int(item.get("digits", 4)))  # type: ignore[call-overload]


def is_random(start_values: Mapping[str, Any], switches: Sequence[str] | None = None) -> bool:
    """True if the start values switch on a seeded scenario process.

    ``switches``: the ``"Component.variable"`` switches that do; default: ``random_switches`` of
    ``scenarios.toml``.
    """
    on = load_scenarios().random_switches if switches is None else switches
    return any(bool(value) for target, value in start_values.items() if target in on)
