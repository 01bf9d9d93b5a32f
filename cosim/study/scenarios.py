"""Loader of ``scenarios.toml``: the scenarios, the controller configurations, the divergence
envelope, the Monte-Carlo switches and the loss-of-control criterion; the master itself names
no model.

The file's format is ONE declared schema (:class:`ScenarioFile`, pydantic models, strict types,
unknown keys refused); :func:`load_scenarios` turns a validation failure into a one-line
:class:`ScenarioError` naming the file, the table and the key. The packaged experiment file
(:data:`SCENARIO_FILE`) is package data of ``cosim.study``, located through
:mod:`importlib.resources`.
"""

from __future__ import annotations

import os
import tomllib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from functools import lru_cache
from importlib import resources
from pathlib import Path
from types import MappingProxyType
from typing import Annotated, Any, ClassVar, TypeGuard, get_args, get_origin

from pydantic import (
    AfterValidator,
    BaseModel,
    ConfigDict,
    Field,
    PlainValidator,
    ValidationError,
    model_validator,
)
from pydantic_core import ErrorDetails, PydanticCustomError

from cosim.common.types import Envelope, EnvelopeCheck, StartValue
from cosim.study.judgment import Criterion, Floor

#: The packaged experiment file (package data of ``cosim.study``; installed as a file).
SCENARIO_FILE = Path(str(resources.files("cosim.study").joinpath("scenarios.toml")))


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

    ``beyond_paper`` marks a configuration that is not one of the paper's (reports label it);
    ``tuned_on`` names the seeds, by scenario, it was tuned on.
    """

    key: str
    description: str
    drop: tuple[str, ...]
    start_values: Mapping[str, StartValue] = field(default_factory=lambda: MappingProxyType({}))
    beyond_paper: bool = False
    #: Seeds the configuration was tuned on, by scenario (kept out of a campaign's evaluation).
    tuned_on: Mapping[str, tuple[int, ...]] = field(
        default_factory=lambda: MappingProxyType({}))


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
    #: The loss-of-control criterion (``[judgment]``; :mod:`cosim.study.judgment`).
    criterion: Criterion = Criterion()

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


# -- the schema ------------------------------------------------------------------------------------

#: Error types raised by the schema's own validators: their message is the schema's wording.
_OWN_ERRORS = frozenset({"component_variable", "start_value", "dropped"})


def _component_variable(text: str) -> str:
    comp, dot, var = text.partition(".")
    if not (comp and dot and var):
        raise PydanticCustomError("component_variable", "{value} is not Component.variable",
                                  {"value": repr(text)})
    return text


def _optional_component_variable(text: str) -> str:
    return _component_variable(text) if text else text


def _start_value(value: object) -> StartValue:
    if isinstance(value, bool | int | float):
        return value
    raise PydanticCustomError("start_value", "must be a number or boolean, got {value}",
                              {"value": repr(value)})


#: ``"Component.variable"``.
Target = Annotated[str, AfterValidator(_component_variable)]
#: A start value: a boolean, an integer or a real number (TOML's own types, kept as read).
Value = Annotated[StartValue, PlainValidator(_start_value)]
_STARTS = 'a table of "Component.variable" = value'


class _Table(BaseModel):
    """A TOML table of the file: strict types (TOML's own), unknown keys refused."""

    model_config = ConfigDict(extra="forbid", strict=True, frozen=True)
    #: How a message names the table (``{key}``: its name in the parent table, ``{n}``: its
    #: 1-based place in an array of tables).
    WHERE: ClassVar[str] = ""


class DefaultsTable(_Table):
    """``[defaults]``: seed, communication step and horizon of every run."""

    WHERE = "[defaults]"
    seed: int = Field(default=1, description="an integer")
    step: float = Field(default=0.01, gt=0, description="a number > 0")
    t_end: float = Field(default=300.0, gt=0, description="a number > 0")


class EnvelopeEntry(_Table):
    """One ``[[envelope]]`` entry (:class:`cosim.common.types.EnvelopeCheck`)."""

    WHERE = "envelope entry {n}"
    signal: Target = Field(description='a string "Component.variable"')
    limit: float = Field(gt=0, description="a number > 0")
    minus: Annotated[str, AfterValidator(_optional_component_variable)] = Field(
        default="", description='a string "Component.variable"')
    unit: str = Field(default="", description="a string")
    digits: int = Field(default=4, ge=1, description="an integer >= 1")


class MonteCarloTable(_Table):
    """``[montecarlo]``: the start values that switch on a seeded process."""

    WHERE = "[montecarlo]"
    random_switches: list[Target] = Field(default=[],
                                          description='a list of "Component.variable"')


class FloorEntry(_Table):
    """One watched signal of ``[judgment]`` (:class:`cosim.study.judgment.Floor`)."""

    WHERE = "judgment entry {n}"
    signal: str = Field(min_length=1, description="a logged signal name")
    limit: float = Field(gt=0, description="a number > 0")
    unit: str = Field(default="", description="a string")
    reference: str = Field(default="", description="a logged signal name")
    reason: str = Field(min_length=1, description="a string saying why this value")


class JudgmentTable(_Table):
    """``[judgment]``: the thresholds of the loss-of-control criterion, each with its reason."""

    WHERE = "[judgment]"
    window: float = Field(default=5.0, gt=0, description="a number > 0 [s]")
    detrend: float = Field(default=2.0, gt=0, description="a number > 0 [s]")
    sustain: float = Field(default=20.0, gt=0, description="a number > 0 [s]")
    windup_time: float = Field(default=5.0, gt=0, description="a number > 0 [s]")
    tracking_time: float = Field(default=10.0, gt=0, description="a number > 0 [s]")
    reasons: dict[str, str] = Field(default={}, description="a table of strings")
    oscillation: list[FloorEntry] = Field(default=[], description="an array of tables")
    tracking: list[FloorEntry] = Field(default=[], description="an array of tables")

    def criterion(self) -> Criterion:
        """The :class:`~cosim.study.judgment.Criterion` of this table."""
        def floors(entries: list[FloorEntry]) -> tuple[Floor, ...]:
            return tuple(Floor(e.signal, float(e.limit), e.unit, e.reference) for e in entries)

        return Criterion(float(self.window), float(self.detrend), float(self.sustain),
                         floors(self.oscillation), float(self.windup_time),
                         float(self.tracking_time), floors(self.tracking))


class ControllerTable(_Table):
    """One ``[controllers.NAME]`` table."""

    WHERE = "controller {key}"
    description: str = Field(default="", description="a string")
    drop: list[str] = Field(default=[], description="a list of component names")
    start_values: dict[Target, Value] = Field(default={}, description=_STARTS)
    beyond_paper: bool = Field(default=False, description="true or false")
    tuned_on: dict[str, list[int]] = Field(
        default={}, description="a table of scenario = [seeds]")

    @model_validator(mode="after")
    def _sets_no_dropped_component(self) -> ControllerTable:
        for target in self.start_values:
            if target.partition(".")[0] in self.drop:
                raise PydanticCustomError(
                    "dropped", "start value {target} sets a component the configuration drops",
                    {"target": repr(target)})
        return self


class ScenarioTable(_Table):
    """One ``[scenarios.NUMERAL]`` table."""

    WHERE = "scenario {key}"
    name: str = Field(description="a string")
    start_values: dict[Target, Value] = Field(default={}, description=_STARTS)


class ScenarioFile(_Table):
    """The whole ``scenarios.toml``. ``[linear_margins]``, ``[severity_map]`` and
    ``[generalization]`` are read by :mod:`cosim.study.envelope.linear`,
    :mod:`cosim.study.envelope.severity` and :mod:`cosim.study.generalization`, ``[study]`` by
    :mod:`cosim.study.design_study`."""

    defaults: DefaultsTable = DefaultsTable()
    envelope: list[EnvelopeEntry] = Field(default=[],
                                          description="an array of [[envelope]] tables")
    montecarlo: MonteCarloTable = MonteCarloTable()
    judgment: JudgmentTable = JudgmentTable()
    controllers: dict[str, ControllerTable] = Field(description="a table of controller tables")
    scenarios: dict[str, ScenarioTable] = Field(description="a table of scenario tables")
    linear_margins: dict[str, Any] = Field(default={}, description="a table")
    severity_map: dict[str, Any] = Field(default={}, description="a table")
    generalization: dict[str, Any] = Field(default={}, description="a table")
    study: dict[str, Any] = Field(default={}, description="a table")


# -- one-line messages of a validation failure -----------------------------------------------------

def _is_table(annotation: Any) -> TypeGuard[type[_Table]]:
    return isinstance(annotation, type) and issubclass(annotation, _Table)


def _locate(loc: tuple[int | str, ...]) -> tuple[type[_Table], str, int]:
    """The innermost table of ``loc``, how messages name it, and where its part of ``loc``
    starts."""
    table: type[_Table] = ScenarioFile
    where, i = "", 0
    while i < len(loc):
        info = table.model_fields.get(str(loc[i]))
        if info is None:
            break
        annotation, args = info.annotation, get_args(info.annotation)
        if _is_table(annotation):  # a sub-table
            table, i, where = annotation, i + 1, annotation.WHERE
        elif (get_origin(annotation) in (dict, list) and args and _is_table(args[-1])
              and i + 1 < len(loc)):  # one of a table of tables / an array of tables
            key = loc[i + 1]
            table, i = args[-1], i + 2
            where = table.WHERE.format(key=key, n=key + 1 if isinstance(key, int) else key)
        else:
            break
    return table, where, i


def _raw(raw: Any, loc: Sequence[int | str]) -> Any:
    """The value read from the file at ``loc``."""
    for part in loc:
        try:
            raw = raw[part]
        except (KeyError, IndexError, TypeError):
            return None
    return raw


def _subject(table: type[_Table], rest: tuple[int | str, ...]) -> str:
    """How a message names the key ``rest`` (relative to its table) an own error is about."""
    name = str(rest[0])
    if get_origin(table.model_fields[name].annotation) is dict and len(rest) > 1:
        noun = name.removesuffix("s").replace("_", " ")  # start_values -> start value
        return noun if rest[-1] == "[key]" else f"{noun} {rest[1]!r}"
    return f"{name} entry" if len(rest) > 1 else name


def _what(error: ErrorDetails, errors: Sequence[ErrorDetails], raw: Any) -> tuple[str, str]:
    """``(where, what)`` of the first error."""
    loc = tuple(error["loc"])
    table, where, i = _locate(loc)
    rest = loc[i:]
    if error["type"] == "extra_forbidden":
        unknown = sorted(str(e["loc"][-1]) for e in errors
                         if e["type"] == "extra_forbidden" and tuple(e["loc"][:-1]) == loc[:-1])
        return where, (f"unknown key(s) {', '.join(unknown)} (allowed: "
                       f"{', '.join(sorted(table.model_fields))})")
    if error["type"] == "missing":
        return where, f"missing key {str(rest[0])!r}"
    if not rest:  # the table itself
        if error["type"] in _OWN_ERRORS:
            return where, error["msg"]
        return "", f"{where} must be a table, got {_raw(raw, loc)!r}"
    if error["type"] in _OWN_ERRORS:
        return where, f"{_subject(table, rest)} {error['msg']}"
    name = str(rest[0])
    return where, (f"{name} must be {table.model_fields[name].description}, got "
                   f"{_raw(raw, loc[:i + 1])!r}")


def schema_message(exc: ValidationError, raw: Mapping[str, Any]) -> str:
    """One line ``"[where: ]what"`` for the first error of ``exc`` (``raw``: the file's table)."""
    errors = exc.errors()
    where, what = _what(errors[0], errors, raw)
    return f"{where}: {what}" if where else what


# -- the book --------------------------------------------------------------------------------------

def _book(doc: ScenarioFile) -> ScenarioBook:
    scenarios = {k: Scenario(k, t.name, MappingProxyType(dict(t.start_values)))
                 for k, t in doc.scenarios.items()}
    controllers = {k: ControllerConfig(k, t.description, tuple(t.drop),
                                       MappingProxyType(dict(t.start_values)), t.beyond_paper,
                                       MappingProxyType({s: tuple(v)
                                                         for s, v in t.tuned_on.items()}))
                   for k, t in doc.controllers.items()}
    envelope = Envelope(tuple(EnvelopeCheck(e.signal, float(e.limit), e.minus, e.unit, e.digits)
                              for e in doc.envelope))
    d = doc.defaults
    return ScenarioBook(MappingProxyType(scenarios), MappingProxyType(controllers), d.seed,
                        float(d.step), float(d.t_end), envelope,
                        tuple(doc.montecarlo.random_switches), doc.judgment.criterion())


def load_scenarios(path: str | os.PathLike[str] = SCENARIO_FILE) -> ScenarioBook:
    """Read and check an experiment file (cached per path).

    Parameters
    ----------
    path : path-like
        The file (default: the packaged :data:`SCENARIO_FILE`).

    Raises
    ------
    ScenarioError
        If the file cannot be read or does not follow :class:`ScenarioFile`; the one-line
        message names the file, the table and the key.
    """
    return _load(Path(path))


@lru_cache(maxsize=4)
def _load(path: Path) -> ScenarioBook:
    try:
        with open(path, "rb") as stream:
            raw = tomllib.load(stream)
    except (OSError, tomllib.TOMLDecodeError) as exc:
        raise ScenarioError(f"{path}: {exc}") from None
    try:
        doc = ScenarioFile.model_validate(raw)
    except ValidationError as exc:
        raise ScenarioError(f"{path.name}: {schema_message(exc, raw)}") from None
    return _book(doc)


def is_random(start_values: Mapping[str, Any], switches: Sequence[str] | None = None) -> bool:
    """True if the start values switch on a seeded scenario process.

    ``switches``: the ``"Component.variable"`` switches that do; default: ``random_switches`` of
    the packaged ``scenarios.toml``.
    """
    on = load_scenarios().random_switches if switches is None else switches
    return any(bool(value) for target, value in start_values.items() if target in on)
