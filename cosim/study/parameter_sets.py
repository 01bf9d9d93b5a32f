"""The scenarios and controller configurations of ``scenarios.toml`` as SSP parameter sets.

``scenarios.toml`` stays the one place that defines them; the build (``build_fmus.py``, pack
step) writes what this module generates from it into every SSP archive, beside the default
``SystemStructure.ssd`` (the augmented system with the units' own start values, i.e. scenario I):

``resources/parameters/scenario_<S>/<Component>.ssv``
    One SSP 1.0 ``ssv:ParameterSet`` (named ``<S>``) per scenario and per component it sets: the
    scenario's start values ``"Component.variable" = value`` with names relative to the
    component, typed by the FMU's variable (Real, Integer, Boolean). Scenario I sets nothing.
``resources/parameters/controller_<C>/<Component>.ssv``
    The same for each controller configuration that sets start values (``augmented-sat``).
``<C>_<S>.ssd``
    One SSD variant per controller configuration ``C`` and scenario ``S`` (SSP 1.0, section 4:
    the further ``.ssd`` files at the archive's root are variants of the system): the default SSD
    without the components ``C`` drops and the connections that touch them (the baseline-only
    configuration), each remaining component that the scenario or the configuration sets carrying
    ``ssd:ParameterBindings`` to those files (scenario first, then the configuration, the order in
    which the master applies them) and one ``parameter`` connector per bound variable.

So an SSP tool runs scenario V with the augmented controller from ``augmented_V.ssd`` (libcosim:
``CosimExecution.from_ssp_file("<unpacked>/augmented_V.ssd")``, which applies each component's
first parameter binding), while the project's master keeps reading ``scenarios.toml`` itself;
``tests/interop/test_ssv_scenarios.py`` runs both and compares them. A component bound twice (a
scenario and a configuration setting the same component; none does today) gets both bindings;
libcosim applies only the first of them by default.
"""

from __future__ import annotations

import copy
import io
import xml.etree.ElementTree as ET
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path

from cosim.common.types import StartValue
from cosim.study.scenarios import SCENARIO_FILE, ScenarioBook, load_scenarios

__all__ = ["SSC_NS", "SSD_NS", "SSV_NS", "ParameterSetError", "archive_members",
           "parameter_set_xml", "variant_name", "fmu_variable_types"]

SSD_NS = "http://ssp-standard.org/SSP1/SystemStructureDescription"
SSC_NS = "http://ssp-standard.org/SSP1/SystemStructureCommon"
SSV_NS = "http://ssp-standard.org/SSP1/SystemStructureParameterValues"

#: FMI type of a variable -> the element of its value in an SSV (and of its SSD connector type)
_TYPES = {"Real": "Real", "Integer": "Integer", "Boolean": "Boolean"}

#: ``types(component, variable) -> "Real" | "Integer" | "Boolean"`` (``KeyError``: no such variable)
VariableTypes = Callable[[str, str], str]


class ParameterSetError(ValueError):
    """A start value of ``scenarios.toml`` cannot be written as an SSP parameter (the message
    names the scenario or configuration and the target)."""


@dataclass(frozen=True)
class _Binding:
    """The start values one parameter set gives one component."""

    set_name: str          # ssv:ParameterSet name: the scenario or configuration
    folder: str            # resources/parameters/<folder>/
    component: str
    values: tuple[tuple[str, StartValue], ...]

    @property
    def source(self) -> str:
        return f"resources/parameters/{self.folder}/{self.component}.ssv"


def variant_name(controller: str, scenario: str) -> str:
    """File name of the SSD variant of ``controller`` and ``scenario`` (``augmented_V.ssd``)."""
    return f"{controller}_{scenario}.ssd"


def _format(kind: str, value: StartValue, where: str) -> str:
    """An SSV ``value`` attribute of FMI type ``kind`` (refusing a value of another type)."""
    if kind == "Boolean":
        if not isinstance(value, bool):
            raise ParameterSetError(f"{where}: {value!r} is not a Boolean")
        return "true" if value else "false"
    if isinstance(value, bool):
        raise ParameterSetError(f"{where}: {value!r} is a Boolean, the variable a {kind}")
    if kind == "Integer":
        if isinstance(value, float) and not value.is_integer():
            raise ParameterSetError(f"{where}: {value!r} is not an Integer")
        return str(int(value))
    return repr(float(value))


def parameter_set_xml(name: str, values: Mapping[str, tuple[str, StartValue]],
                      where: str = "") -> bytes:
    """One ``ssv:ParameterSet`` document: ``values`` maps a variable name to ``(FMI type,
    value)``."""
    ET.register_namespace("ssv", SSV_NS)
    root = ET.Element(f"{{{SSV_NS}}}ParameterSet", {"version": "1.0", "name": name})
    params = ET.SubElement(root, f"{{{SSV_NS}}}Parameters")
    for var, (kind, value) in values.items():
        p = ET.SubElement(params, f"{{{SSV_NS}}}Parameter", {"name": var})
        ET.SubElement(p, f"{{{SSV_NS}}}{_TYPES[kind]}",
                      {"value": _format(kind, value, f"{where}{var}")})
    return _serialize(root)


def _serialize(root: ET.Element) -> bytes:
    ET.indent(root, "  ")
    buf = io.BytesIO()
    ET.ElementTree(root).write(buf, encoding="UTF-8", xml_declaration=True)
    return buf.getvalue() + b"\n"


def _bindings(label: str, set_name: str, folder: str, start_values: Mapping[str, StartValue],
              components: set[str]) -> list[_Binding]:
    """The start values of one scenario or configuration, grouped by component (SSD order of
    the targets as written)."""
    by_comp: dict[str, list[tuple[str, StartValue]]] = {}
    for target, value in start_values.items():
        comp, _, var = target.partition(".")
        if comp not in components:
            raise ParameterSetError(f"{label}: {target}: the system has no component {comp!r}")
        by_comp.setdefault(comp, []).append((var, value))
    return [_Binding(set_name, folder, c, tuple(v)) for c, v in by_comp.items()]


def _files(binding: _Binding, types: VariableTypes, label: str) -> tuple[str, bytes]:
    typed = {}
    for var, value in binding.values:
        try:
            kind = types(binding.component, var)
        except KeyError:
            raise ParameterSetError(f"{label}: {binding.component}.{var} is not a variable of "
                                    f"{binding.component}") from None
        typed[var] = (kind, value)
    return binding.source, parameter_set_xml(binding.set_name, typed,
                                             f"{label}: {binding.component}.")


def _variant(tree: ET.Element, drop: tuple[str, ...], bindings: list[_Binding],
             types: VariableTypes) -> bytes:
    """The default SSD ``tree`` without ``drop`` and with ``bindings`` (see the module
    docstring)."""
    root = copy.deepcopy(tree)
    ns = {"ssd": SSD_NS}
    system = root.find("ssd:System", ns)
    assert system is not None
    elements = system.find("ssd:Elements", ns)
    connections = system.find("ssd:Connections", ns)
    assert elements is not None
    for comp in list(elements):
        if comp.get("name") in drop:
            elements.remove(comp)
    if connections is not None:
        for conn in list(connections):
            if conn.get("startElement") in drop or conn.get("endElement") in drop:
                connections.remove(conn)
    for comp in elements:
        mine = [b for b in bindings if b.component == comp.get("name")]
        if not mine:
            continue
        connectors = comp.find("ssd:Connectors", ns)
        if connectors is None:
            connectors = ET.Element(f"{{{SSD_NS}}}Connectors")
            comp.insert(0, connectors)
        have = {c.get("name") for c in connectors}
        for b in mine:
            for var, _ in b.values:
                if var not in have:
                    c = ET.SubElement(connectors, f"{{{SSD_NS}}}Connector",
                                      {"name": var, "kind": "parameter"})
                    ET.SubElement(c, f"{{{SSC_NS}}}{_TYPES[types(b.component, var)]}")
                    have.add(var)
        pb = ET.Element(f"{{{SSD_NS}}}ParameterBindings")
        for b in mine:
            ET.SubElement(pb, f"{{{SSD_NS}}}ParameterBinding", {"source": b.source})
        # SSP 1.0 schema order: Connectors, ElementGeometry, ParameterBindings, ...
        after = list(comp).index(connectors) + 1
        geometry = comp.find("ssd:ElementGeometry", ns)
        if geometry is not None:
            after = list(comp).index(geometry) + 1
        comp.insert(after, pb)
    return _serialize(root)


def _register_namespaces(source: bytes) -> None:
    """Keep the source SSD's namespace prefixes (``ssd``, ``ssc``, ``osp``, ``oms``...) on
    output: OMSimulator matches its annotation's elements by the literal prefix ``oms:``."""
    for _, (prefix, uri) in ET.iterparse(io.BytesIO(source), events=("start-ns",)):
        ET.register_namespace(prefix, uri)


def archive_members(ssd: Path, types: VariableTypes,
                    book: ScenarioBook | None = None) -> dict[str, bytes]:
    """``{archive path: content}`` of the parameter sets and SSD variants of ``ssd`` (module
    docstring), from ``book`` (default: ``scenarios.toml``).

    Parameters
    ----------
    ssd : Path
        The default system description (``components/<System>.ssd``).
    types : callable
        ``types(component, variable)``: the FMI type of a variable (:func:`fmu_variable_types`).
    book : ScenarioBook, optional
        The experiment (default: :data:`cosim.study.scenarios.SCENARIO_FILE`).

    Raises
    ------
    ParameterSetError
        For a start value on a component or variable the system lacks, or of the wrong type.
    """
    book = book or load_scenarios(SCENARIO_FILE)
    source = ssd.read_bytes()
    _register_namespaces(source)
    tree = ET.fromstring(source)
    components = {c.get("name") or "" for c in tree.iter(f"{{{SSD_NS}}}Component")}
    members: dict[str, bytes] = {}
    scen = {s: _bindings(f"scenario {s}", s, f"scenario_{s}", book.scenario(s).start_values,
                         components) for s in book.scenarios}
    ctrl = {c: _bindings(f"controller {c}", c, f"controller_{c}",
                         book.controller(c).start_values, components)
            for c in book.controllers}
    for label, groups in (("scenario", scen), ("controller", ctrl)):
        for key, bindings in groups.items():
            for b in bindings:
                path, data = _files(b, types, f"{label} {key}")
                members[path] = data
    for c, cfg in book.controllers.items():
        for s in book.scenarios:
            dropped = set(cfg.drop)
            bound = [b for b in scen[s] + ctrl[c] if b.component not in dropped]
            members[variant_name(c, s)] = _variant(tree, cfg.drop, bound, types)
    return members


def fmu_variable_types(fmus: Mapping[str, Path], model_of: Mapping[str, str]
                       ) -> VariableTypes:
    """``types(component, variable)`` read from the FMUs' model descriptions (fmpy).

    Parameters
    ----------
    fmus : mapping
        Model name -> FMU path.
    model_of : mapping
        Component name -> model name.
    """
    from fmpy import read_model_description

    table = {m: {v.name: v.type for v in read_model_description(str(p)).modelVariables}
             for m, p in fmus.items()}

    def types(component: str, variable: str) -> str:
        return table[model_of[component]][variable]
    return types
