"""What a user can choose from: the scenarios and configurations of the experiment file, and the
settable parameters of a system (``hsvl1-cosim scenarios``, ``hsvl1-cosim parameters``, or the
flags ``--list-scenarios`` / ``--list-parameters``; ``cosim/README.md``, "Command line").

Both print plain text tables to stdout: the scenarios read from ``scenarios.toml``
(:func:`cosim.study.scenarios.load_scenarios`), the parameters from the model descriptions of the
FMUs in the SSP (or the core blocks' declarations for ``--engine direct``), with the start value,
unit, allowed range and description each declares, i.e. every target ``--set C.v=X`` accepts.
"""

from __future__ import annotations

import os
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

from cosim.cli import validation as check
from cosim.common.types import ENGINES
from cosim.study.scenarios import SCENARIO_FILE, is_random, load_scenarios


def _table(header: Sequence[str], rows: Iterable[Sequence[str]]) -> str:
    """Left-aligned columns separated by two spaces (the last column not padded)."""
    rows = [list(header), *[list(r) for r in rows]]
    widths = [max(len(r[i]) for r in rows) for i in range(len(header) - 1)]
    lines = ["  ".join([*(c.ljust(w) for c, w in zip(r[:-1], widths, strict=True)), r[-1]])
             .rstrip() for r in rows]
    return "\n".join(lines) + "\n"


def scenarios_text(experiment: str | os.PathLike[str] = SCENARIO_FILE) -> str:
    """The scenarios (key, random or not, name, start values) and the controller configurations
    (key, paper or beyond, what they drop, description) of ``experiment``."""
    book = load_scenarios(experiment)
    scen = _table(("scenario", "random", "name / start values"),
                  ((s.key, "yes" if is_random(dict(s.start_values), book.random_switches)
                    else "no",
                    ": ".join([s.name, *([", ".join(f"{k}={check.value_text(v)}"
                                                    for k, v in s.start_values.items())]
                                         if s.start_values else [])]))
                   for s in book.scenarios.values()))
    ctrl = _table(("controller", "paper", "drops", "description"),
                  ((c.key, "beyond" if c.beyond_paper else "yes", ",".join(c.drop) or "-",
                    c.description) for c in book.controllers.values()))
    return (f"{scen}\n{ctrl}\ndefaults: t_end = {book.t_end:g} s, step = {book.step:g} s, "
            f"seed = {book.seed} ({Path(experiment)})\n")


def _text(value: Any) -> str:
    return "" if value is None else str(value)


def parameters_text(ssp: str | os.PathLike[str] | None = None, engine: str = "fmi") -> str:
    """Every settable variable of the system ``ssp`` (default: :func:`cosim.study.api.default_ssp`):
    ``Component.variable``, type, causality, start value, unit, allowed range, description.

    Raises
    ------
    ConfigError, SSPError
        A bad engine name or an unusable SSP (one line).
    """
    from cosim.engine import direct, fmi
    from cosim.study.api import resolve_ssp

    engine = check.as_choice(engine, ENGINES, "--engine")
    path = resolve_ssp(ssp)
    system, infos = (direct if engine == "direct" else fmi).describe(str(path))
    rows = []
    for c in system.components:
        info = infos[c.name]
        declared = _declared(c, engine)
        for var, kind in info.parameters.items():
            d = declared.get(var, {})
            lo, hi = info.bounds.get(var, (None, None))
            rows.append((f"{c.name}.{var}", kind, d.get("causality", ""), _text(d.get("start")),
                         d.get("unit", ""), check.format_range(kind, lo, hi)
                         if kind != "boolean" else "true/false", d.get("description", "")))
    return _table(("target", "type", "causality", "start", "unit", "range", "description"),
                  rows) + f"\n{len(rows)} settable variables of {path} (--set TARGET=VALUE)\n"


def _declared(component: Any, engine: str) -> dict[str, dict[str, Any]]:
    """Causality, start, unit and description of each variable of one component."""
    from cosim.engine import fmi
    from cosim.system import declarations

    out: dict[str, dict[str, Any]] = {}
    if engine == "direct":
        block = declarations.import_core(declarations.core_target(component.model_name),
                                         component.model_name)
        for attr, causality in (("INPUTS", "input"), ("PARAMETERS", "parameter")):
            for v in getattr(block, attr, ()):
                out[v.name] = {"causality": causality, "start": getattr(v, "start", None),
                               "unit": getattr(v, "unit", "") or "",
                               "description": getattr(v, "description", "") or ""}
        return out
    md = fmi.extract_fmu(component.path)[1]
    units = {t.name: t.unit for t in getattr(md, "typeDefinitions", ()) if getattr(t, "unit", None)}
    for v in md.modelVariables:
        unit = v.unit or units.get(getattr(v, "declaredType", None) and v.declaredType.name, "")
        out[v.name] = {"causality": v.causality, "start": v.start, "unit": unit or "",
                       "description": v.description or ""}
    return out
