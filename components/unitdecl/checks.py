"""Checks of a built FMU against its unit declaration and core block, and of an SSD against the
FMUs (the build's "validate" step; none of this changes an FMU).

The SSD is read with the project's one SSD reader, :func:`cosim.ssp.load_system`; the schema check
is fmpy's ``fmpy.ssp.ssd.validate_tree``.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path
from typing import Any

from fmpy.ssp.ssd import validate_tree
from fmpy.validation import validate_fmu
from lxml import etree

from cosim.ssp import SSD_NS, SSPError, load_system

from .declaration import UnitDecl
from .fmu_stage import TOOL_NAME

__all__ = ["check_model_description", "check_ssd", "fmu_variables", "read_model_description_xml",
           "ssd_models", "validate"]


def read_model_description_xml(fmu: Path) -> ET.Element:
    """Parse ``modelDescription.xml`` of an FMU archive."""
    with zipfile.ZipFile(fmu) as z:
        return ET.fromstring(z.read("modelDescription.xml"))


def check_model_description(unit: UnitDecl, root: ET.Element) -> list[str]:
    """Compare the archive's model description with the core Block declarations.

    Returns
    -------
    list of str
        Problems found (empty when consistent).
    """
    problems: list[str] = []
    block = unit.block_class()
    expected = ([(v, "input") for v in block.INPUTS] + [(v, "output") for v in block.OUTPUTS]
                + [(v, "parameter") for v in block.PARAMETERS]
                + [(v, "calculatedParameter") for v in block.CALCULATED])
    svs = root.findall("ModelVariables/ScalarVariable")
    if root.get("modelName") != unit.model:
        problems.append(f"{unit.model}: modelName is {root.get('modelName')!r}")
    if getattr(block, "MODEL_NAME", unit.model) != unit.model:
        problems.append(f"{unit.model}: core block MODEL_NAME is {block.MODEL_NAME!r}")
    if len(svs) != len(expected):
        problems.append(f"{unit.model}: {len(svs)} variables in the model description, "
                        f"{len(expected)} declared by the core block")
        return problems
    index = {sv.get("name"): i + 1 for i, sv in enumerate(svs)}
    for i, (sv, (var, causality)) in enumerate(zip(svs, expected)):
        if sv.get("name") != var.name or sv.get("causality") != causality:
            problems.append(f"{unit.model}: variable {i + 1} is {sv.get('name')}/"
                            f"{sv.get('causality')}, declared {var.name}/{causality}")
        if sv.get("valueReference") != str(i):
            problems.append(f"{unit.model}: {var.name} has valueReference "
                            f"{sv.get('valueReference')}, expected {i}")
        problems.extend(_check_bounds(unit.model, sv, var))
    outputs = {u.get("index"): u.get("dependencies")
               for u in root.findall("ModelStructure/Outputs/Unknown")}
    for var in block.OUTPUTS:
        want = " ".join(str(index[n]) for n in sorted(var.depends_on or (), key=index.get))
        got = outputs.get(str(index[var.name]))
        if got != want:
            problems.append(f"{unit.model}: output {var.name} dependencies {got!r}, "
                            f"expected {want!r}")
    exp = root.find("DefaultExperiment")
    if exp is None or exp.get("stopTime") != "300.0" or exp.get("stepSize") != "0.01":
        problems.append(f"{unit.model}: DefaultExperiment missing or not 0..300 s step 0.01 s")
    cs = root.find("CoSimulation")
    if cs is None or cs.get("canGetAndSetFMUstate") != "true" \
            or cs.get("canSerializeFMUstate") != "true":
        problems.append(f"{unit.model}: FMU state capabilities not declared")
    return problems + _check_declaration(unit, root)


def _check_bounds(model: str, sv: ET.Element, var: Any) -> list[str]:
    """``min``/``max`` of one ScalarVariable against the Block declaration (``Variable.min/max``).

    Only Real and Integer may carry bounds; each must equal the declared bound exactly.
    """
    problems: list[str] = []
    typ = next(iter(sv), None)
    if typ is None:
        return [f"{model}: {var.name} has no type element"]
    for attr in ("min", "max"):
        declared = getattr(var, attr, None)
        raw = typ.get(attr)
        if declared is None:
            if raw is not None:
                problems.append(f"{model}: {var.name} has {attr}={raw!r}, none declared")
            continue
        if typ.tag not in ("Real", "Integer"):
            problems.append(f"{model}: {var.name} is {typ.tag}, cannot carry {attr}")
            continue
        try:
            ok = raw is not None and (float(raw) == float(declared) if typ.tag == "Real"
                                      else int(raw) == int(declared))
        except ValueError:
            ok = False
        if not ok:
            problems.append(f"{model}: {var.name} {attr}={raw!r}, declared {declared!r}")
    return problems


def validate(fmu: Path) -> list[str]:
    """``fmpy.validation.validate_fmu`` problems of one FMU."""
    return list(validate_fmu(str(fmu)))


def fmu_variables(fmu: Path) -> dict[str, str]:
    """Variable name -> causality of an FMU."""
    root = read_model_description_xml(fmu)
    return {sv.get("name"): sv.get("causality")
            for sv in root.findall("ModelVariables/ScalarVariable")}


_SSD_NS = {"ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
           "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon"}


def _check_declaration(unit: UnitDecl, root: ET.Element) -> list[str]:
    """The declared timing (vendor annotation) and step policy of the unit in its description."""
    problems = []
    ann = root.findall(f"VendorAnnotations/Tool[@name='{TOOL_NAME}']/Unit")
    timing = ann[0].get("timing") if len(ann) == 1 else None
    if timing != unit.timing:
        problems.append(f"{unit.model}: vendor annotation timing is {timing!r}, declared "
                        f"{unit.timing!r} in unit.toml")
    cs = root.find("CoSimulation")
    declared = "true" if unit.variable_step else "false"
    got = None if cs is None else cs.get("canHandleVariableCommunicationStepSize")
    if got != declared:
        problems.append(f"{unit.model}: canHandleVariableCommunicationStepSize is {got!r}, "
                        f"declared variable_step = {declared} in unit.toml")
    return problems


def check_ssd(ssd: Path, fmus: dict[str, Path]) -> list[str]:
    """Check an SSD against the SSP 1.0 schema and the FMUs it references.

    The SSD is parsed by :func:`cosim.ssp.load_system` (which refuses duplicate names, unknown
    elements in connections and inputs fed twice). Then every component's ``source`` must be
    ``resources/<model>.fmu`` of a known FMU; every connector a variable of that FMU with the same
    causality; every connection must run from an output (or calculated parameter) to an input (or
    parameter); the system must have no system-level connectors (libcosim refuses them) and an
    ``ssd:DefaultExperiment``.

    Parameters
    ----------
    ssd : Path
        The ``.ssd`` file to check.
    fmus : dict
        Model name -> FMU path.

    Returns
    -------
    list of str
        Problems found.
    """
    problems: list[str] = []
    try:
        tree = etree.parse(str(ssd)).getroot()
    except (OSError, etree.XMLSyntaxError) as exc:
        return [f"{ssd.name}: cannot parse: {exc}"]
    try:
        validate_tree(tree, "SystemStructureDescription.xsd")
    except Exception as exc:  # fmpy raises a plain Exception with the schema errors
        problems.append(f"{ssd.name}: {exc}")
    ns = {"ssd": SSD_NS}
    if tree.find("ssd:System/ssd:Connectors", ns) is not None:
        problems.append(f"{ssd.name}: system-level connectors present (libcosim refuses them)")
    if tree.find("ssd:DefaultExperiment", ns) is None:
        problems.append(f"{ssd.name}: no ssd:DefaultExperiment")
    try:
        system = load_system(ssd, require_fmus=False)
    except SSPError as exc:
        return problems + [str(exc)]
    kinds: dict[tuple[str, str], str] = {}
    for comp in system.components:
        model = comp.model_name
        if comp.source != f"resources/{model}.fmu" or model not in fmus:
            problems.append(f"{ssd.name}: component {comp.name} has source {comp.source!r}, not "
                            "an FMU of the project")
            continue
        variables = fmu_variables(fmus[model])
        for cname, kind in comp.connectors.items():
            if cname not in variables:
                problems.append(f"{ssd.name}: {comp.name}.{cname} is not a variable of "
                                f"{model}.fmu")
            elif variables[cname] != kind:
                problems.append(f"{ssd.name}: {comp.name}.{cname} has kind {kind!r} but "
                                f"causality {variables[cname]!r} in {model}.fmu")
            kinds[(comp.name, cname)] = kind
    for con in system.connections:
        start = (con.start_element, con.start_connector)
        end = (con.end_element, con.end_connector)
        sk, ek = kinds.get(start), kinds.get(end)
        if sk not in ("output", "calculatedParameter"):
            problems.append(f"{ssd.name}: connection start {start[0]}.{start[1]} is "
                            f"{sk or 'not a declared connector'}, not an output")
        if ek not in ("input", "parameter"):
            problems.append(f"{ssd.name}: connection end {end[0]}.{end[1]} is "
                            f"{ek or 'not a declared connector'}, not an input")
    return problems


def ssd_models(ssd: Path) -> list[str]:
    """Model names of the components of an SSD (from their ``source`` file names), sorted, unique.

    Raises
    ------
    cosim.ssp.SSPError
        When the SSD cannot be read.
    """
    return sorted({c.model_name for c in load_system(ssd, require_fmus=False).components})
