"""What a unit needs of the host's Python: the unit's ``[host]`` packages (``unit.toml``) with the
project's version bounds and ``requires-python`` (``pyproject.toml``, the one place they are
declared).

The result, :func:`host_requirements`, is what the build writes into the FMU's copy of the core
(``resources/hsvl1_<hash>/host_requirements.json``, checked there by ``hsvl1.host`` when the core is
imported), what the unit's documentation and model description state, and what the SSD's
component descriptions summarize (:mod:`unitdecl.documentation`).
"""

from __future__ import annotations

import json
import re
import tomllib
from functools import cache
from pathlib import Path
from typing import Any

from .checkout import checkout_root
from .declaration import UnitDecl

__all__ = ["HostSpecError", "dependency_bounds", "host_requirements", "python_range",
           "requirements_json", "requirement_text"]

_RANGE_RE = re.compile(r"^\s*>=\s*(\d+)\.(\d+)\s*,\s*<\s*(\d+)\.(\d+)\s*$")
_DEP_RE = re.compile(r"^\s*([A-Za-z0-9_.-]+)(\[[^\]]*\])?\s*([^;]*)")


class HostSpecError(ValueError):
    """``pyproject.toml`` does not state what a unit's ``[host]`` names; the message says which."""


@cache
def _project(path: Path) -> dict[str, Any]:
    with open(path, "rb") as f:
        return dict(tomllib.load(f)["project"])


def _pyproject(pyproject: Path | None) -> dict[str, Any]:
    return _project(pyproject if pyproject is not None else checkout_root() / "pyproject.toml")


def python_range(pyproject: Path | None = None) -> tuple[str, tuple[int, int], tuple[int, int]]:
    """``(spec, lowest, first untested)`` of ``requires-python`` (``">=3.11,<3.14"``,
    ``(3, 11)``, ``(3, 14)``).

    Raises
    ------
    HostSpecError
        When ``requires-python`` is not of the form ``>=X.Y,<X.Z``.
    """
    spec = str(_pyproject(pyproject).get("requires-python", ""))
    match = _RANGE_RE.match(spec)
    if match is None:
        raise HostSpecError(f"pyproject.toml: requires-python must be '>=X.Y,<X.Z', got {spec!r}")
    a, b, c, d = (int(g) for g in match.groups())
    return spec.replace(" ", ""), (a, b), (c, d)


def dependency_bounds(pyproject: Path | None = None) -> dict[str, str]:
    """Package name (lower case) -> its version specifier in ``[project] dependencies``
    (``{"numpy": ">=1.26", ...}``)."""
    out = {}
    for dep in _pyproject(pyproject).get("dependencies", []):
        match = _DEP_RE.match(dep)
        if match:
            out[match.group(1).lower()] = match.group(3).strip().replace(" ", "")
    return out


def host_requirements(unit: UnitDecl, pyproject: Path | None = None) -> dict[str, Any]:
    """The unit's requirements of its host (the format of ``hsvl1.host``).

    Raises
    ------
    HostSpecError
        When a package of the unit's ``[host]`` is not a dependency in ``pyproject.toml``.
    """
    spec, lo, below = python_range(pyproject)
    bounds = dependency_bounds(pyproject)

    def specs(names: tuple[str, ...], key: str) -> dict[str, str]:
        unknown = [n for n in names if n.lower() not in bounds]
        if unknown:
            raise HostSpecError(f"{unit.folder / 'unit.toml'}: [host] {key} {unknown} are not "
                                "dependencies in pyproject.toml (their versions are declared "
                                "there)")
        return {n: bounds[n.lower()] for n in names}

    return {"model": unit.model, "python": spec, "python_min": list(lo),
            "python_below": list(below),
            "packages": specs(unit.host_packages, "packages"),
            "solver_packages": specs(unit.solver_packages, "solver_packages")}


def requirements_json(unit: UnitDecl, pyproject: Path | None = None) -> str:
    """:func:`host_requirements` as the JSON text the build bundles (sorted keys, one line)."""
    return json.dumps(host_requirements(unit, pyproject), sort_keys=True) + "\n"


def _python_words(req: dict[str, Any]) -> str:
    lo, below = req["python_min"], req["python_below"]
    return f"CPython {lo[0]}.{lo[1]} to {below[0]}.{below[1] - 1}"


def requirement_text(req: dict[str, Any]) -> str:
    """One sentence: what the host needs (``CPython 3.11 to 3.13 with numpy>=1.26; scipy>=1.11
    only for a design or trim the solver cache does not hold``)."""
    pkgs = ", ".join(f"{n}{s}" for n, s in req["packages"].items())
    text = _python_words(req) + (f" with {pkgs}" if pkgs else " (no packages)")
    solver = ", ".join(f"{n}{s}" for n, s in req["solver_packages"].items())
    if solver:
        text += f"; {solver} only for a design or trim the solver cache does not hold"
    return text
