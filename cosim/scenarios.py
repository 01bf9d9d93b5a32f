"""Loader of ``scenarios.toml``: the six scenarios and the two controller configurations."""

from __future__ import annotations

import tomllib
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from types import MappingProxyType
from typing import Mapping

SCENARIO_FILE = Path(__file__).resolve().parent / "scenarios.toml"

StartValue = bool | int | float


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
    """A controller configuration: the components dropped from the full system."""

    key: str
    description: str
    drop: tuple[str, ...]


@dataclass(frozen=True)
class ScenarioBook:
    """Everything ``scenarios.toml`` defines."""

    scenarios: Mapping[str, Scenario]
    controllers: Mapping[str, ControllerConfig]
    seed: int
    step: float
    t_end: float

    def scenario(self, key: str) -> Scenario:
        """Scenario by roman numeral (``"I"`` .. ``"VI"``)."""
        try:
            return self.scenarios[key]
        except KeyError:
            raise ScenarioError(f"unknown scenario {key!r} (known: "
                                f"{', '.join(self.scenarios)})") from None

    def controller(self, key: str) -> ControllerConfig:
        """Controller configuration by key (``baseline`` or ``augmented``)."""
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
        ctrl = {k: ControllerConfig(k, str(v.get("description", "")), tuple(v.get("drop", ())))
                for k, v in raw["controllers"].items()}
        d = raw.get("defaults", {})
        return ScenarioBook(MappingProxyType(scen), MappingProxyType(ctrl), int(d.get("seed", 1)),
                            float(d.get("step", 0.01)), float(d.get("t_end", 300.0)))
    except (KeyError, TypeError, AttributeError) as exc:
        raise ScenarioError(f"{path}: malformed scenario file ({exc!r})") from None
