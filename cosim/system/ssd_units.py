"""Units on the connectors of a packed SSD, generated from the units' own declarations.

The hand-written ``components/<System>.ssd`` names connectors and their types only; the unit of
each variable is declared once, on the core block (``hsvl1.block.Variable.unit``), and written by
PythonFMU into every FMU's model description. When ``build_fmus.py`` packs an SSP it calls
:func:`ssd_with_units`, which gives every ``ssc:Real`` connector the ``unit`` of its FMU variable
and adds the SSP unit definitions (``ssd:Units``, SSP 1.0 ``ssc:TUnit`` with its
``ssc:BaseUnit``: SI exponents and factor) for the units used; a dimensionless variable (no unit
in the model description) gets none.

The SI decomposition of a unit name is computed from :data:`BASE_UNITS` (the symbols the project's
declarations use: ``ft``, ``s``, ``rad``, ``slug``, ``lbf``) by reading the name as a product of
symbols with integer exponents: ``ft/s``, ``rad/s``, ``1/s``, ``lbf/ft/rad^2``, ``rad s/ft``,
``per rad``. A unit with another symbol or a non-integer exponent on a connector is refused
(:class:`UnitError`), so a new unit cannot slip into the SSP without its definition.
"""

from __future__ import annotations

import io
import math
import re
from collections.abc import Mapping
from pathlib import Path

from lxml import etree

SSC_NS = "http://ssp-standard.org/SSP1/SystemStructureCommon"
SSD_NS = "http://ssp-standard.org/SSP1/SystemStructureDescription"
#: SI base-unit exponents (SSP ``ssc:BaseUnit`` attributes) and factor of each symbol.
BASE_UNITS: Mapping[str, tuple[Mapping[str, int], float]] = {
    "ft": ({"m": 1}, 0.3048),
    "s": ({"s": 1}, 1.0),
    "rad": ({"rad": 1}, 1.0),
    "slug": ({"kg": 1}, 14.593902937206364),  # lbf s^2/ft
    "lbf": ({"kg": 1, "m": 1, "s": -2}, 4.4482216152605),
}
_ORDER = ("kg", "m", "s", "A", "K", "mol", "cd", "rad")
_FACTOR = re.compile(r"^(?P<sym>[A-Za-z]+|1)(?:\^(?P<exp>-?[0-9.]+))?$")


class UnitError(ValueError):
    """A unit name that cannot be written as an SSP unit definition."""


def decompose(name: str) -> tuple[dict[str, int], float]:
    """SI exponents and factor of the unit ``name`` (module docstring).

    Raises
    ------
    UnitError
        An unknown symbol or a non-integer exponent.
    """
    text = name.strip()
    if text.startswith("per "):
        text = "1/" + text[4:]
    exps: dict[str, int] = {}
    factor = 1.0
    for i, part in enumerate(text.split("/")):
        sign = 1 if i == 0 else -1
        for token in part.split():
            m = _FACTOR.match(token)
            if m is None:
                raise UnitError(f"unit {name!r}: cannot read {token!r}")
            if m["sym"] == "1":
                continue
            if m["sym"] not in BASE_UNITS:
                raise UnitError(f"unit {name!r}: unknown symbol {m['sym']!r} (known: "
                                f"{', '.join(BASE_UNITS)})")
            raw = float(m["exp"] or 1)
            if raw != int(raw):
                raise UnitError(f"unit {name!r}: exponent {m['exp']} is not an integer (SSP "
                                "base units have integer exponents)")
            base, f = BASE_UNITS[m["sym"]]
            for k, e in base.items():
                exps[k] = exps.get(k, 0) + sign * int(raw) * e
            factor *= f ** (sign * int(raw))
    return {k: v for k, v in exps.items() if v}, factor


def unit_element(name: str) -> etree._Element:
    """The ``ssc:Unit`` definition of ``name``."""
    exps, factor = decompose(name)
    unit = etree.Element(f"{{{SSC_NS}}}Unit", name=name)
    base = etree.SubElement(unit, f"{{{SSC_NS}}}BaseUnit")
    for k in _ORDER:
        if exps.get(k):
            base.set(k, str(exps[k]))
    if not math.isclose(factor, 1.0, rel_tol=0, abs_tol=0):
        base.set("factor", repr(factor))
    return unit


def variable_units(fmu: Path) -> dict[str, str]:
    """The unit of each variable of an FMU that declares one (its own or its declared type's)."""
    from fmpy import read_model_description

    md = read_model_description(str(fmu))
    out = {}
    for v in md.modelVariables:
        unit = v.unit or (v.declaredType.unit if v.declaredType is not None else None)
        if unit:
            out[v.name] = str(unit)
    return out


def ssd_with_units(ssd: bytes, fmus: Mapping[str, Path]) -> bytes:
    """``ssd`` with the unit of every Real connector and the unit definitions (module docstring).

    Parameters
    ----------
    ssd : bytes
        The SSD as written by hand.
    fmus : mapping
        Model name (the FMU file's stem in a component's ``source``) to the built FMU.

    Raises
    ------
    UnitError
        A connector's unit cannot be defined; the message names the component and connector.
    """
    tree = etree.parse(io.BytesIO(ssd))  # the document: the comment before the root is kept
    root = tree.getroot()
    ns = {"ssd": SSD_NS, "ssc": SSC_NS}
    used: dict[str, None] = {}
    for comp in root.iterfind(".//ssd:Component", ns):
        model = Path(comp.get("source", "")).stem
        if model not in fmus:
            continue
        units = variable_units(fmus[model])
        for conn in comp.iterfind("ssd:Connectors/ssd:Connector", ns):
            real = conn.find("ssc:Real", ns)
            unit = units.get(conn.get("name", ""))
            if real is None or not unit or real.get("unit"):
                continue
            try:
                decompose(unit)
            except UnitError as exc:
                raise UnitError(f"{comp.get('name')}.{conn.get('name')}: {exc}") from None
            real.set("unit", unit)
            used[unit] = None
    for old in root.findall("ssd:Units", ns):
        root.remove(old)
    if used:
        units_el = etree.Element(f"{{{SSD_NS}}}Units")
        for name in sorted(used):
            units_el.append(unit_element(name))
        system = root.find("ssd:System", ns)
        anchor = root.find("ssd:Enumerations", ns)
        (anchor if anchor is not None else system).addnext(units_el)
    return etree.tostring(tree, xml_declaration=True, encoding="UTF-8") + b"\n"
