"""What the master learns about a unit without knowing it: its timing and (direct engine) its core.

The master names no model. Everything it needs about a unit comes from data:

Timing (``"sampled"`` | ``"continuous"``, see :data:`unitdecl.TIMINGS`)
    * FMI engine: the FMU's ``modelDescription.xml``,
      ``<VendorAnnotations><Tool name="hypersonic-l1-cosim"><Unit timing="..."/></Tool>``, which the
      project's build writes into every FMU; for an FMU without it, the SSD component's annotation
      ``<ssc:Annotation type="hypersonic-l1-cosim"><Unit timing="..."/></ssc:Annotation>``; with
      neither, ``"sampled"`` (the FMI reading of a unit whose outputs are computed from the inputs
      at the start of the step). Both given and different: refused.
    * direct engine: the ``timing`` of the unit's ``unit.toml``, else the SSD annotation, else
      ``"sampled"``; the same conflict rule. A core block given by ``RunSpec.blocks`` replaces
      the unit, so its timing comes from the SSD (else ``"sampled"``).

Core block (direct engine only)
    ``core = "module:Class"`` of ``<dir>/<ModelName>/unit.toml`` for the first ``dir`` of
    :func:`unit_dirs` that has one (the folders listed in the environment variable
    :data:`UNIT_PATH_ENV`, then the checkout's ``components/``); a module that is not importable as
    written is looked up inside the core package ``hsvl1``. ``RunSpec.blocks`` overrides it, with a
    module name or a file (``"/path/blocks.py:Class"``, imported without touching ``sys.path``).
"""

from __future__ import annotations

import hashlib
import importlib
import importlib.util
import os
import sys
import tomllib
import xml.etree.ElementTree as ET
from collections.abc import Mapping
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from types import ModuleType
from typing import Any

from cosim.common.types import ConfigError
from cosim.system.ssp import TOOL_ANNOTATION, Component
from unitdecl import TIMINGS, components_dir
from unitdecl.checkout import ENV as CHECKOUT_ENV
from unitdecl.checkout import CheckoutNotFound
from unitdecl.declaration import read_table

#: Environment variable: extra folders (``os.pathsep``-separated) holding ``<ModelName>/unit.toml``.
UNIT_PATH_ENV = "HSVL1_UNIT_PATH"
#: The package a bare core module name (``"vehicle:Vehicle"``) is looked up in.
CORE_PACKAGE = "hsvl1"


@dataclass(frozen=True)
class UnitDeclaration:
    """The part of a ``unit.toml`` the master uses.

    Attributes
    ----------
    model : str
        FMI model name (= folder name).
    core : str
        ``"module:Class"`` of the core block.
    timing : str
        ``"sampled"`` or ``"continuous"``.
    path : Path
        The ``unit.toml`` read.
    """

    model: str
    core: str
    timing: str
    path: Path


def unit_dirs() -> list[Path]:
    """Folders searched for ``<ModelName>/unit.toml``: :data:`UNIT_PATH_ENV`, then the
    checkout's ``components/`` (:func:`unitdecl.components_dir`; none outside a checkout)."""
    extra = [Path(p) for p in os.environ.get(UNIT_PATH_ENV, "").split(os.pathsep) if p]
    try:
        return [*extra, components_dir()]
    except CheckoutNotFound:
        return extra


@lru_cache(maxsize=64)
def _read_declaration(path: Path) -> UnitDeclaration:
    try:
        raw = read_table(path)
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
        raise ConfigError(f"{path}: cannot read the unit declaration ({exc})") from None
    model, core, timing = raw.get("model"), raw.get("core"), raw.get("timing", "sampled")
    if model != path.parent.name:
        raise ConfigError(f"{path}: model {model!r} differs from the folder name "
                          f"{path.parent.name!r}")
    if not isinstance(core, str) or core.count(":") != 1:
        raise ConfigError(f"{path}: core must be \"module:Class\", got {core!r}")
    if timing not in TIMINGS:
        raise ConfigError(f"{path}: timing must be sampled or continuous, got {timing!r}")
    return UnitDeclaration(model, core, timing, path)


#: Declarations found, by model name and what decides where they are looked for (the
#: environment's folders, the named checkout, the working directory): a run looks its units up
#: several times, and every search resolves the checkout on the file system (about 10 ms of each
#: campaign run before this was kept). A model not found is not kept: a ``unit.toml`` added
#: later is found then.
_FOUND: dict[tuple[str, str, str, str], UnitDeclaration] = {}


def find_declaration(model_name: str) -> UnitDeclaration | None:
    """The ``unit.toml`` of ``model_name`` in the first of :func:`unit_dirs` that has one (found
    once per model, :envvar:`HSVL1_UNIT_PATH`, :envvar:`HSVL1_CHECKOUT` and working directory)."""
    key = (model_name, os.environ.get(UNIT_PATH_ENV, ""), os.environ.get(CHECKOUT_ENV, ""),
           os.getcwd())
    found = _FOUND.get(key)
    if found is not None:
        return found
    for d in unit_dirs():
        path = d / model_name / "unit.toml"
        if path.is_file():
            found = _FOUND[key] = _read_declaration(path.resolve())
            return found
    return None


def _module_from_file(path: Path) -> ModuleType:
    """Import a core module given as a file (``"/path/to/blocks.py:Class"``), once per path;
    no ``sys.path`` change, so it works the same in a worker process."""
    path = path.resolve()
    name = f"_hsvl1_unit_{hashlib.sha256(str(path).encode()).hexdigest()[:12]}_{path.stem}"
    if name in sys.modules:
        return sys.modules[name]
    spec = importlib.util.spec_from_file_location(name, path)
    if spec is None or spec.loader is None or not path.is_file():
        raise ImportError(f"no such file {path}")
    mod = importlib.util.module_from_spec(spec)
    sys.modules[name] = mod
    try:
        spec.loader.exec_module(mod)
    except BaseException:
        del sys.modules[name]
        raise
    return mod


def import_core(target: str, model_name: str) -> type[Any]:
    """Import the class ``"module:Class"`` (a module not importable as written is looked up in
    :data:`CORE_PACKAGE`; a module ending in ``.py`` is a file) and check its ``MODEL_NAME``.

    Raises
    ------
    ConfigError
        If it cannot be imported or declares another model name.
    """
    module, _, cls = target.rpartition(":")
    try:
        try:
            mod = _module_from_file(Path(module)) if module.endswith(".py") else \
                importlib.import_module(module)
        except ModuleNotFoundError as first:
            if first.name != module.split(".")[0] or module.startswith(CORE_PACKAGE + "."):
                raise
            mod = importlib.import_module(f"{CORE_PACKAGE}.{module}")
        obj = getattr(mod, cls)
    except (ImportError, AttributeError) as exc:
        raise ConfigError(f"direct engine: cannot load {target} for {model_name} ({exc})") from None
    if getattr(obj, "MODEL_NAME", model_name) != model_name:
        raise ConfigError(f"direct engine: {target} has MODEL_NAME {obj.MODEL_NAME!r}, "
                          f"expected {model_name!r}")
    return obj


def core_target(model_name: str, overrides: Mapping[str, str] | None = None) -> str:
    """``"module:Class"`` of the core block of ``model_name``: ``overrides``, else its
    ``unit.toml``.

    Raises
    ------
    ConfigError
        If neither declares one.
    """
    target = (overrides or {}).get(model_name)
    if target:
        return target
    decl = find_declaration(model_name)
    if decl is None:
        where = ", ".join(str(d) for d in unit_dirs())
        raise ConfigError(f"direct engine: no unit.toml for model {model_name!r} (looked in "
                          f"{where}; add folders with {UNIT_PATH_ENV})")
    return decl.core


def fmu_timing(model_description: Path) -> str:
    """The timing of the FMU's vendor annotation (``""`` if it has none).

    Raises
    ------
    ConfigError
        If the annotation is there but names no valid timing.
    """
    try:
        root = ET.parse(model_description).getroot()
    except (OSError, ET.ParseError) as exc:
        raise ConfigError(f"{model_description}: cannot read ({exc})") from None
    for tool in root.findall("VendorAnnotations/Tool"):
        if tool.get("name") != TOOL_ANNOTATION:
            continue
        unit = tool.find("Unit")
        timing = unit.get("timing", "") if unit is not None else ""
        if timing not in TIMINGS:
            raise ConfigError(f"{model_description}: VendorAnnotations Tool {TOOL_ANNOTATION} has "
                              f"no Unit timing=\"sampled\" or \"continuous\" (got {timing!r})")
        return timing
    return ""


def resolve_timing(component: Component, declared: str, where: str) -> str:
    """A component's timing: ``declared`` by the unit (FMU or ``unit.toml``; ``""``: none), else
    the SSD's annotation, else ``"sampled"``.

    Raises
    ------
    ConfigError
        If the unit and the SSD declare different timings.
    """
    if declared and component.timing and declared != component.timing:
        raise ConfigError(f"{where}: component {component.name} is {declared} by its unit but "
                          f"{component.timing} by the SSD annotation")
    return declared or component.timing or "sampled"
