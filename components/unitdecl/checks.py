"""Checks of a built FMU against its unit declaration and core block (the build's "validate"
step; none of this changes an FMU).

The checks of an SSD against the FMUs read the SSD with the master's SSD reader, so they live with
the build (``build_fmus.check_ssd``): this package never imports the master.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path
from typing import Any

from fmpy.validation import validate_fmu

from .declaration import UnitDecl
from .fmu_stage import TOOL_NAME

__all__ = ["check_model_description", "fmu_variables", "read_model_description_xml", "validate"]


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
    for i, (sv, (var, causality)) in enumerate(zip(svs, expected, strict=True)):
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
