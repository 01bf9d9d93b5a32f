"""Parse, validate and discover the ``components/<Model>/unit.toml`` declarations.

Format (all keys required unless marked optional; unknown keys are refused)::

    model = "L1Pitch"                      # FMI model name = folder name = FMU stem = slave class
    core = "hsvl1.l1_blocks:L1Pitch"       # "package.module:Class" of the core Block
    script = "hsvl1_slave_l1_pitch.py"     # the PythonFMU slave script in this folder
    timing = "sampled"                     # or "continuous"
    variable_step = false                  # accepts communication steps other than its design step
    summary = "..."                        # README paragraph
    equations = ["...", "..."]             # README bullets (seed equations / docs pages)

    [[sections]]                           # optional, repeatable: a further README section
    title = "..."                          # its heading
    text = "..."                           # its Markdown body

    [crosscheck]                           # optional: the FMI cross-check files of the unit
    stop_time = 5.0                        # simulated horizon [s] (default 5.0)
    amplitude = 1e-3                       # relative amplitude of the input excitation

    [host]                                 # optional: what the unit needs of the host's Python
    packages = ["numpy"]                   # importable when the FMU is instantiated
    solver_packages = ["scipy"]            # imported only for a design or trim the solver cache
                                           # does not hold (hsvl1/solver_cache.py)

The versions of the ``[host]`` packages and the Python range are the project's
(``pyproject.toml``: ``unitdecl.host``); the build writes them into the FMU, which checks them
(``hsvl1.host``).

``timing`` tells a master how the unit behaves over a communication step: ``"sampled"`` units read
their inputs at ``t_k`` and hold their outputs over ``[t_k, t_k+1)``; ``"continuous"`` units
integrate over the step with the inputs held. The build writes it into the model description
(:func:`unitdecl.fmu_stage.vendor_annotation`).

The format is ONE declared schema, :class:`UnitTable` (pydantic models: TOML's own types, strictly;
unknown keys refused; the folder-dependent checks of ``model`` and ``script`` read the folder from
the validation context). :func:`load_unit` turns a validation failure into a one-line
:class:`UnitDeclError` naming the file and the key.
"""

from __future__ import annotations

import importlib
import re
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any

from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    StringConstraints,
    ValidationError,
    ValidationInfo,
    field_validator,
)
from pydantic_core import ErrorDetails, PydanticCustomError

from .checkout import checkout_root

#: File name of a unit declaration.
DECL_FILE = "unit.toml"
#: Allowed values of ``timing``.
TIMINGS = ("sampled", "continuous")

_CORE_RE = re.compile(r"^[A-Za-z_]\w*(\.[A-Za-z_]\w*)+:[A-Za-z_]\w*$")
_MODEL_RE = re.compile(r"^[A-Za-z_]\w*$")


class UnitDeclError(ValueError):
    """A ``unit.toml`` is missing, unreadable or invalid; the one-line message names the file and
    the key."""


@dataclass(frozen=True)
class UnitDecl:
    """One unit as declared in its ``unit.toml``.

    Attributes
    ----------
    model : str
        FMI model name (= folder name = FMU file stem = slave class name).
    core : str
        ``"package.module:Class"`` of the core Block.
    script : str
        Slave script file name inside :attr:`folder`.
    timing : str
        ``"sampled"`` or ``"continuous"``.
    variable_step : bool
        Whether the unit accepts communication steps other than its design step.
    summary : str
        README paragraph.
    equations : tuple of str
        README bullets naming the seed equations / docs/spec.md sections.
    folder : pathlib.Path
        The unit's folder.
    crosscheck_stop_time : float
        Horizon of the FMI cross-check files [s].
    crosscheck_amplitude : float
        Relative amplitude of the cross-check input excitation.
    """

    model: str
    core: str
    script: str
    timing: str
    variable_step: bool
    summary: str
    equations: tuple[str, ...]
    folder: Path
    crosscheck_stop_time: float = 5.0
    crosscheck_amplitude: float = 1e-3
    #: Further README sections ``(title, text)`` after the equations (optional ``[[sections]]``).
    sections: tuple[tuple[str, str], ...] = ()
    #: Packages the host's Python must import at instantiation (``[host] packages``).
    host_packages: tuple[str, ...] = ()
    #: Packages imported only when the solver cache misses (``[host] solver_packages``).
    solver_packages: tuple[str, ...] = ()

    @property
    def script_path(self) -> Path:
        """Absolute path of the slave script."""
        return self.folder / self.script

    @property
    def readme_path(self) -> Path:
        """The unit's generated ``README.md``."""
        return self.folder / "README.md"

    @property
    def core_module(self) -> str:
        """Dotted module name of the core block (``hsvl1.l1_blocks``)."""
        return self.core.split(":")[0]

    @property
    def core_class(self) -> str:
        """Class name of the core block (``L1Pitch``)."""
        return self.core.split(":")[1]

    def fmu_fields(self) -> dict[str, Any]:
        """The declared values that go into the FMU (hashed by the build; not the README prose)."""
        return {"model": self.model, "core": self.core, "script": self.script,
                "timing": self.timing, "variable_step": self.variable_step,
                "host_packages": list(self.host_packages),
                "solver_packages": list(self.solver_packages)}

    def block_class(self) -> type:
        """Import and return the core Block class.

        Raises
        ------
        UnitDeclError
            When the module cannot be imported or has no such class.
        """
        where = self.folder / DECL_FILE
        try:
            module = importlib.import_module(self.core_module)
        except ImportError as exc:
            raise UnitDeclError(f"{where}: core {self.core!r}: cannot import "
                                f"{self.core_module} ({exc})") from None
        try:
            return getattr(module, self.core_class)
        except AttributeError:
            raise UnitDeclError(f"{where}: core {self.core!r}: {self.core_module} has no "
                                f"{self.core_class}") from None


# -- the schema ------------------------------------------------------------------------------------

#: Error type of the schema's own checks: their message is the schema's wording.
_OWN = "unit_declaration"
#: A string with something else than blanks.
_Text = Annotated[str, StringConstraints(pattern=r"\S")]


def _folder(info: ValidationInfo) -> Path:
    return Path((info.context or {})["folder"])


class _Table(BaseModel):
    """A TOML table of ``unit.toml``: strict types (TOML's own), unknown keys refused."""

    model_config = ConfigDict(extra="forbid", strict=True, frozen=True)


class CrosscheckTable(_Table):
    """``[crosscheck]``: the FMI cross-check files of the unit."""

    stop_time: float = Field(default=5.0, gt=0, description="a number")
    amplitude: float = Field(default=1e-3, gt=0, description="a number")


_Package = Annotated[str, StringConstraints(pattern=r"^[A-Za-z0-9_][A-Za-z0-9_.-]*$")]


class HostTable(_Table):
    """``[host]``: what the unit needs of the host's Python (versions: ``pyproject.toml``)."""

    packages: list[_Package] = Field(default=[], description="an array of package names")
    solver_packages: list[_Package] = Field(default=[], description="an array of package names")


class SectionTable(_Table):
    """One ``[[sections]]`` entry: a further README section."""

    title: _Text
    text: _Text


class UnitTable(_Table):
    """The whole ``unit.toml`` (format in the module docstring). Validated with the context
    ``{"folder": <the unit folder>}``: ``model`` is its name, ``script`` a file in it."""

    model: str = Field(description="a string")
    core: str = Field(description="a string")
    script: str = Field(description="a string")
    timing: str = Field(description="a string")
    variable_step: bool = Field(description="a boolean (true/false)")
    summary: str = Field(description="a string")
    equations: list[_Text] = Field(min_length=1, description="an array of strings (non-empty)")
    crosscheck: CrosscheckTable = Field(default=CrosscheckTable(), description="a table")
    host: HostTable = Field(default=HostTable(), description="a table")
    sections: list[SectionTable] = Field(default=[], description="an array of tables")

    @field_validator("model")
    @classmethod
    def _model_is_the_folder(cls, model: str, info: ValidationInfo) -> str:
        folder = _folder(info)
        if not _MODEL_RE.match(model) or model != folder.name:
            raise PydanticCustomError(_OWN, "is {model} but the folder is {folder} (they must "
                                      "be equal identifiers)",
                                      {"model": repr(model), "folder": repr(folder.name)})
        return model

    @field_validator("core")
    @classmethod
    def _core_is_module_class(cls, core: str) -> str:
        if not _CORE_RE.match(core):
            raise PydanticCustomError(_OWN, "must be 'package.module:Class', got {core}",
                                      {"core": repr(core)})
        return core

    @field_validator("timing")
    @classmethod
    def _timing_is_known(cls, timing: str) -> str:
        if timing not in TIMINGS:
            raise PydanticCustomError(_OWN, "must be one of {known}, got {timing}",
                                      {"known": ", ".join(TIMINGS), "timing": repr(timing)})
        return timing

    @field_validator("script")
    @classmethod
    def _script_is_in_the_folder(cls, script: str, info: ValidationInfo) -> str:
        if Path(script).name != script or not script.endswith(".py"):
            raise PydanticCustomError(_OWN, "must be a .py file name in the unit folder, got "
                                      "{script}", {"script": repr(script)})
        path = _folder(info) / script
        if not path.is_file():
            raise PydanticCustomError(_OWN, ": {path} does not exist", {"path": str(path)})
        return script


def _key_message(table: type[_Table], loc: tuple[int | str, ...], error: ErrorDetails,
                 raw: dict[str, Any]) -> str:
    """The message of an error on the key ``loc`` (``table``: the table holding its last part)."""
    key = ".".join(map(str, loc))
    if error["type"] == _OWN:  # "must be ..." or ": <why>"
        return f"key {key!r}{'' if error['msg'].startswith(':') else ' '}{error['msg']}"
    if error["type"] == "greater_than":
        return f"key {key!r} must be > {error['ctx']['gt']}, got {error['input']!r}"
    value: Any = raw
    for part in loc:
        value = value.get(part) if isinstance(value, dict) else None
    return f"key {key!r} must be {table.model_fields[str(loc[-1])].description}, got {value!r}"


def schema_message(exc: ValidationError, raw: dict[str, Any]) -> str:
    """One line for the first error of ``exc`` (``raw``: the file's table), naming the key."""
    errors = exc.errors()
    error = errors[0]
    loc = tuple(error["loc"])
    if loc[0] == "sections" and len(loc) > 1:
        return (f"sections[{loc[1]}] must be a table with the non-empty strings 'title' and "
                "'text' only")
    sub: dict[str | int, type[_Table]] = {"crosscheck": CrosscheckTable, "host": HostTable}
    table: type[_Table] = sub[loc[0]] if loc[0] in sub and len(loc) > 1 else UnitTable
    if error["type"] == "extra_forbidden":
        inside = tuple(loc[:-1])
        unknown = [repr(e["loc"][-1]) for e in errors
                   if e["type"] == "extra_forbidden" and tuple(e["loc"][:-1]) == inside]
        where = f" in [{inside[0]}]" if inside else ""
        return (f"unknown key(s) {', '.join(sorted(unknown))}{where} (allowed: "
                f"{', '.join(table.model_fields)})")
    if error["type"] == "missing":
        return f"missing key {'.'.join(map(str, loc))!r}"
    return _key_message(table, loc[:2] if table is not UnitTable else loc[:1], error, raw)


def read_table(path: Path) -> dict[str, Any]:
    """The TOML table of the unit declaration ``path``, not yet validated.

    The one place a ``unit.toml`` is read: :func:`load_unit` validates the whole declaration, the
    master's direct engine (``cosim.system.declarations``) the keys it uses.

    Raises
    ------
    OSError, UnicodeDecodeError, tomllib.TOMLDecodeError
        When the file cannot be read, is not UTF-8 or is not valid TOML.
    """
    return tomllib.loads(path.read_text(encoding="utf-8"))


def load_unit(folder: str | Path) -> UnitDecl:
    """Read and validate ``<folder>/unit.toml`` against :class:`UnitTable`.

    Parameters
    ----------
    folder : path-like
        The unit folder.

    Returns
    -------
    UnitDecl

    Raises
    ------
    UnitDeclError
        Missing file, invalid TOML, missing/unknown key, wrong type, ``model`` differing from the
        folder name, a ``core`` not of the form ``package.module:Class``, an unknown ``timing``, a
        missing slave script, a non-positive cross-check horizon or amplitude; the one-line
        message names the file and the key.
    """
    folder = Path(folder)
    where = folder / DECL_FILE
    try:
        raw = read_table(where)
    except FileNotFoundError:
        raise UnitDeclError(f"{where}: no such unit declaration") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise UnitDeclError(f"{where}: cannot read: {exc}") from None
    except tomllib.TOMLDecodeError as exc:
        raise UnitDeclError(f"{where}: not valid TOML: {exc}") from None
    try:
        table = UnitTable.model_validate(raw, context={"folder": folder})
    except ValidationError as exc:
        raise UnitDeclError(f"{where}: {schema_message(exc, raw)}") from None
    cross = table.crosscheck
    return UnitDecl(model=table.model, core=table.core, script=table.script,
                    timing=table.timing, variable_step=table.variable_step,
                    summary=table.summary.strip(),
                    equations=tuple(e.strip() for e in table.equations), folder=folder,
                    crosscheck_stop_time=float(cross.stop_time),
                    crosscheck_amplitude=float(cross.amplitude),
                    sections=tuple((s.title.strip(), s.text.strip()) for s in table.sections),
                    host_packages=tuple(table.host.packages),
                    solver_packages=tuple(table.host.solver_packages))


def components_dir() -> Path:
    """The checkout's ``components/`` folder, whose sub-folders are the units
    (:func:`unitdecl.checkout.checkout_root`)."""
    return checkout_root() / "components"


def discover_units(components: str | Path | None = None) -> tuple[UnitDecl, ...]:
    """All units: every sub-folder of ``components`` holding a ``unit.toml``, sorted by name.

    Parameters
    ----------
    components : path-like, optional
        The components folder (default :func:`components_dir`).

    Returns
    -------
    tuple of UnitDecl

    Raises
    ------
    UnitDeclError
        When a declaration is invalid, or when there is none at all.
    """
    base = Path(components) if components is not None else components_dir()
    units = tuple(load_unit(d) for d in sorted(base.iterdir(), key=lambda p: p.name)
                  if d.is_dir() and (d / DECL_FILE).is_file()) if base.is_dir() else ()
    if not units:
        raise UnitDeclError(f"{base}: no unit folders (sub-folders with a {DECL_FILE})")
    return units


def unit_by_name(components: str | Path | None = None) -> dict[str, UnitDecl]:
    """Model name -> :class:`UnitDecl` of :func:`discover_units`."""
    return {u.model: u for u in discover_units(components)}
