"""The unit of every logged signal, as the units declare it (docs/running.md, "Units").

One policy for angles: the time series (CSV, ``.mat``, ``.parquet``, :class:`Simulation
<cosim.study.api.Simulation>`) keep what the units compute, angles in ``rad`` and angular rates
in ``rad/s``; the metrics tables and the figures show degrees, and every file says which unit
each column is in (the CSV's second header row, the binary formats' unit metadata, the figures'
axis labels).

The units come from the system the run used: for the FMI engine the model descriptions of the
FMUs in the SSP (each variable's ``unit``, or that of its declared type), for the direct engine the
core blocks' declarations (``hsvl1.block.Variable.unit``), both written from the same
declarations. A column named ``Component.name`` is that component's variable; a plain ``name`` the
output of that name (the master logs every output once, qualifying only the ambiguous ones).
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from functools import lru_cache

from cosim.common.types import RunResult, RunSpec

#: The unit of the time column.
TIME_UNIT = "s"


@lru_cache(maxsize=16)
def _system_units(ssp: str, engine: str) -> tuple[tuple[str, str, str, str], ...]:
    """``(component, variable, causality, unit)`` of every variable of the system ``ssp``."""
    from cosim.system import declarations
    from cosim.system.ssp import load_system

    system = load_system(ssp)
    rows: list[tuple[str, str, str, str]] = []
    for c in system.components:
        if engine == "direct":
            block = declarations.import_core(declarations.core_target(c.model_name), c.model_name)
            for attr, causality in (("INPUTS", "input"), ("OUTPUTS", "output"),
                                    ("PARAMETERS", "parameter"),
                                    ("CALCULATED", "calculatedParameter")):
                rows += [(c.name, v.name, causality, getattr(v, "unit", "") or "")
                         for v in getattr(block, attr, ())]
            continue
        from cosim.engine import fmi

        md = fmi.extract_fmu(c.path)[1]
        rows += [(c.name, v.name, v.causality, variable_unit(v)) for v in md.modelVariables]
    return tuple(rows)


def variable_unit(variable: object) -> str:
    """The unit of an fmpy ``ScalarVariable``: its own ``unit``, else its declared type's."""
    unit = getattr(variable, "unit", None)
    if not unit:
        declared = getattr(variable, "declaredType", None)
        unit = getattr(declared, "unit", None) if declared is not None else None
    return str(unit or "")


def units_of(spec: RunSpec, names: Iterable[str]) -> dict[str, str]:
    """The unit of each column name of a run of ``spec`` (``""`` where none is declared), with
    ``time`` first.

    Parameters
    ----------
    spec : RunSpec
        The run (its SSP and engine say where the declarations are).
    names : iterable of str
        Column names (plain ``name`` or ``Component.name``).
    """
    try:
        rows = _system_units(str(spec.ssp), spec.engine)
    except Exception:  # a system that cannot be read again (gone): no units, never a failure
        rows = ()
    qualified = {f"{comp}.{var}": unit for comp, var, _c, unit in rows}
    outputs: dict[str, str] = {}
    for _comp, var, causality, unit in rows:
        if causality in ("output", "calculatedParameter"):
            outputs.setdefault(var, unit)
    out = {"time": TIME_UNIT}
    for n in names:
        out[n] = qualified.get(n, outputs.get(n, ""))
    return out


def result_units(result: RunResult) -> dict[str, str]:
    """:func:`units_of` the columns of ``result``."""
    return units_of(result.spec, result.names)


def axis_label(symbol: str, unit: str) -> str:
    """``symbol [unit]`` (``[-]`` for a dimensionless or undeclared unit)."""
    return f"{symbol} [{unit or '-'}]"


def with_units(columns: Iterable[str], units: Mapping[str, str]) -> list[str]:
    """The unit of each of ``columns`` (``""`` where unknown), in order."""
    return [units.get(c, "") for c in columns]
