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

``timing`` tells a master how the unit behaves over a communication step: ``"sampled"`` units read
their inputs at ``t_k`` and hold their outputs over ``[t_k, t_k+1)``; ``"continuous"`` units
integrate over the step with the inputs held. The build writes it into the model description
(:func:`unitdecl.fmu_stage.vendor_annotation`).
"""

from __future__ import annotations

import importlib
import re
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

#: The folder whose sub-folders are the units (this package lives in it).
COMPONENTS_DIR = Path(__file__).resolve().parents[1]
#: File name of a unit declaration.
DECL_FILE = "unit.toml"
#: Allowed values of ``timing``.
TIMINGS = ("sampled", "continuous")

_CORE_RE = re.compile(r"^[A-Za-z_]\w*(\.[A-Za-z_]\w*)+:[A-Za-z_]\w*$")
_MODEL_RE = re.compile(r"^[A-Za-z_]\w*$")
_REQUIRED: dict[str, type | tuple[type, ...]] = {
    "model": str, "core": str, "script": str, "timing": str, "variable_step": bool,
    "summary": str, "equations": list}
_CROSSCHECK: dict[str, type | tuple[type, ...]] = {"stop_time": (int, float),
                                                   "amplitude": (int, float)}
_TYPE_NAMES = {str: "a string", bool: "a boolean (true/false)", list: "an array of strings",
               (int, float): "a number"}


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
                "timing": self.timing, "variable_step": self.variable_step}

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


def _check_type(where: Path, key: str, value: Any, typ: type | tuple[type, ...]) -> None:
    ok = isinstance(value, typ) and not (typ != bool and isinstance(value, bool))
    if typ is list and ok:
        ok = all(isinstance(e, str) and e.strip() for e in value) and bool(value)
    if not ok:
        raise UnitDeclError(f"{where}: key {key!r} must be {_TYPE_NAMES[typ]}"
                            f"{' (non-empty)' if typ is list else ''}, got {value!r}")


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
    """Read and validate ``<folder>/unit.toml``.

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
        missing slave script, a non-positive cross-check horizon or amplitude.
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
    unknown = sorted(set(raw) - set(_REQUIRED) - {"crosscheck", "sections"})
    if unknown:
        raise UnitDeclError(f"{where}: unknown key(s) {', '.join(map(repr, unknown))} (allowed: "
                            f"{', '.join(list(_REQUIRED) + ['crosscheck', 'sections'])})")
    sections = []
    for i, sec in enumerate(raw.get("sections", [])):
        if (not isinstance(sec, dict) or set(sec) != {"title", "text"}
                or not all(isinstance(sec[k], str) and sec[k].strip() for k in sec)):
            raise UnitDeclError(f"{where}: sections[{i}] must be a table with the non-empty "
                                "strings 'title' and 'text' only")
        sections.append((sec["title"].strip(), sec["text"].strip()))
    for key, typ in _REQUIRED.items():
        if key not in raw:
            raise UnitDeclError(f"{where}: missing key {key!r}")
        _check_type(where, key, raw[key], typ)
    model = raw["model"]
    if not _MODEL_RE.match(model) or model != folder.name:
        raise UnitDeclError(f"{where}: key 'model' is {model!r} but the folder is "
                            f"{folder.name!r} (they must be equal identifiers)")
    if not _CORE_RE.match(raw["core"]):
        raise UnitDeclError(f"{where}: key 'core' must be 'package.module:Class', got "
                            f"{raw['core']!r}")
    if raw["timing"] not in TIMINGS:
        raise UnitDeclError(f"{where}: key 'timing' must be one of {', '.join(TIMINGS)}, got "
                            f"{raw['timing']!r}")
    script = raw["script"]
    if Path(script).name != script or not script.endswith(".py"):
        raise UnitDeclError(f"{where}: key 'script' must be a .py file name in the unit folder, "
                            f"got {script!r}")
    if not (folder / script).is_file():
        raise UnitDeclError(f"{where}: key 'script': {folder / script} does not exist")
    cross = raw.get("crosscheck", {})
    if not isinstance(cross, dict):
        raise UnitDeclError(f"{where}: 'crosscheck' must be a table, got {cross!r}")
    bad = sorted(set(cross) - set(_CROSSCHECK))
    if bad:
        raise UnitDeclError(f"{where}: unknown key(s) {', '.join(map(repr, bad))} in "
                            f"[crosscheck] (allowed: {', '.join(_CROSSCHECK)})")
    for key, typ in _CROSSCHECK.items():
        if key in cross:
            _check_type(where, f"crosscheck.{key}", cross[key], typ)
            if not cross[key] > 0:
                raise UnitDeclError(f"{where}: key 'crosscheck.{key}' must be > 0, got "
                                    f"{cross[key]!r}")
    return UnitDecl(model=model, core=raw["core"], script=script, timing=raw["timing"],
                    variable_step=raw["variable_step"], summary=raw["summary"].strip(),
                    equations=tuple(e.strip() for e in raw["equations"]), folder=folder,
                    crosscheck_stop_time=float(cross.get("stop_time", 5.0)),
                    crosscheck_amplitude=float(cross.get("amplitude", 1e-3)),
                    sections=tuple(sections))


def discover_units(components: str | Path | None = None) -> tuple[UnitDecl, ...]:
    """All units: every sub-folder of ``components`` holding a ``unit.toml``, sorted by name.

    Parameters
    ----------
    components : path-like, optional
        The components folder (default :data:`COMPONENTS_DIR`).

    Returns
    -------
    tuple of UnitDecl

    Raises
    ------
    UnitDeclError
        When a declaration is invalid, or when there is none at all.
    """
    base = Path(components) if components is not None else COMPONENTS_DIR
    units = tuple(load_unit(d) for d in sorted(base.iterdir(), key=lambda p: p.name)
                  if d.is_dir() and (d / DECL_FILE).is_file()) if base.is_dir() else ()
    if not units:
        raise UnitDeclError(f"{base}: no unit folders (sub-folders with a {DECL_FILE})")
    return units


def unit_by_name(components: str | Path | None = None) -> dict[str, UnitDecl]:
    """Model name -> :class:`UnitDecl` of :func:`discover_units`."""
    return {u.model: u for u in discover_units(components)}
