"""What a unit needs of the host's Python, checked when its bundled core is imported, and the one
sentence a unit says when a requirement is missing (docs/hosts.md, "What a host needs").

An FMU carries no Python: PythonFMU runs the slave script inside the host's interpreter. The build
writes the unit's requirements next to this module in the FMU's copy of the core,
``resources/hsvl1_<hash>/host_requirements.json`` (from the unit's ``unit.toml`` ``[host]`` and the
project's ``requires-python`` and dependency bounds: ``unitdecl.host``)::

    {"model": "L1Pitch", "python": ">=3.11,<3.14", "python_min": [3, 11], "python_below": [3, 14],
     "packages": {"numpy": ">=1.26"}, "solver_packages": {"scipy": ">=1.11"}}

The package's ``__init__`` calls :func:`check_import`, the first code of the core any slave script
runs, before anything needs ``tomllib`` (Python 3.11) or numpy: a Python older than
``python_min`` or a missing package of ``packages`` raises :class:`MissingRequirementError` with one
sentence naming it (PythonFMU's ``fmi2Instantiate`` then logs it as fmi2Fatal, with logging on,
and returns NULL). A Python at or above ``python_below`` (not tested) is a warning, logged by the
adapter at instantiation (:data:`WARNINGS`). ``solver_packages`` are imported only for a design or
trim the solver cache does not hold (:func:`import_solver`). Without the file (the installed
development package) nothing is checked.

This module uses the standard library only, in syntax every Python 3 reads, so that an old host
gets the sentence rather than a ``SyntaxError`` or ``No module named 'tomllib'``.
"""

from __future__ import annotations

import importlib
import importlib.util
import json
import os
import sys

#: File name of the requirements the build writes into the FMU's copy of the core.
REQUIREMENTS_FILE = "host_requirements.json"

#: Warnings found at import (a Python newer than tested), logged by the adapter once per instance.
WARNINGS: list = []

_cache: list = []


class MissingRequirementError(ImportError):
    """A requirement of the unit is missing in the host's Python; the message is one sentence
    naming it (and what the host runs)."""


def requirements() -> dict:
    """The unit's requirements (the bundled :data:`REQUIREMENTS_FILE`), ``{}`` without one."""
    if not _cache:
        path = os.path.join(os.path.dirname(os.path.abspath(__file__)), REQUIREMENTS_FILE)
        try:
            with open(path, encoding="utf-8") as f:
                _cache.append(json.load(f))
        except (OSError, ValueError):
            _cache.append({})
    return _cache[0]


def host_python() -> str:
    """``CPython 3.11.7 (/usr/bin/python3.11)``: what the host runs, for the messages."""
    version = ".".join(str(n) for n in sys.version_info[:3])
    where = sys.executable or "embedded interpreter"
    name = {"cpython": "CPython", "pypy": "PyPy"}.get(sys.implementation.name,
                                                       sys.implementation.name)
    return f"{name} {version} ({where})"


def _who(req: dict) -> str:
    return str(req.get("model") or "this unit")


def check_import() -> None:
    """Refuse, with one sentence, a host Python the unit cannot run in (see the module docstring).

    Raises
    ------
    MissingRequirementError
        Python older than ``python_min``, or a package of ``packages`` not importable.
    """
    req = requirements()
    if not req:
        return
    lo = tuple(req.get("python_min") or (0,))
    below = tuple(req.get("python_below") or (99,))
    if sys.version_info[:len(lo)] < lo:
        raise MissingRequirementError(
            f"{_who(req)} needs CPython {req.get('python')} in the host, which runs "
            f"{host_python()}.")
    for name, spec in sorted((req.get("packages") or {}).items()):
        if importlib.util.find_spec(name) is None:
            raise MissingRequirementError(
                f"{_who(req)} needs {name}{spec} importable in the host's Python, and "
                f"{host_python()} cannot find it.")
    if sys.version_info[:len(below)] >= below and not WARNINGS:
        WARNINGS.append(f"{_who(req)} is tested with CPython {req.get('python')}; the host runs "
                        f"{host_python()}.")


def import_solver(module: str, what: str):
    """``importlib.import_module(module)`` of a solver package, for ``what`` (a problem the solver
    cache does not hold); a missing package is :class:`MissingRequirementError` in one sentence.

    Parameters
    ----------
    module : str
        The module (``"scipy.optimize"``).
    what : str
        The problem, for the message (``"the trim at V=..."``).
    """
    try:
        return importlib.import_module(module)
    except ImportError as exc:
        package = module.split(".")[0]
        spec = (requirements().get("solver_packages") or {}).get(package, "")
        raise MissingRequirementError(
            f"{what} is not in the solver cache (hsvl1/data/solver_cache.toml) for this host and "
            f"needs {package}{spec}, which {host_python()} cannot import ({exc}).") from exc
