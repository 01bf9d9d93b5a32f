"""The component descriptions of a packed SSD: each ``ssd:Component`` gets the ``description`` of
its FMU's model description (the summary of the unit's documentation: what it is, what the host
needs, where the documentation is; :func:`unitdecl.documentation.description`).

The source SSDs (``components/*.ssd``) are hand-written and carry no component descriptions; the
build fills them in the copy it packs (``build_fmus.write_ssp``), so that the text has one source.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
import zipfile
from collections.abc import Mapping
from pathlib import Path

from lxml import etree

__all__ = ["SSD_NS", "described_ssd"]

#: Namespace of the SSP 1.0 system structure description.
SSD_NS = "http://ssp-standard.org/SSP1/SystemStructureDescription"


def _fmu_description(fmu: Path) -> str | None:
    with zipfile.ZipFile(fmu) as z:
        return ET.fromstring(z.read("modelDescription.xml")).get("description")


def described_ssd(ssd: bytes, fmus: Mapping[str, Path]) -> bytes:
    """``ssd`` (the bytes of an SSD) with every component whose ``source`` is
    ``resources/<Model>.fmu`` of ``fmus`` (model name -> FMU) described by that FMU's model
    description ``description``; comments, formatting and every other attribute are kept.

    Components of other sources, and FMUs without a description, are left as they are.
    """
    parser = etree.XMLParser(remove_blank_text=False)
    root = etree.fromstring(ssd, parser)
    for comp in root.iter(f"{{{SSD_NS}}}Component"):
        source = comp.get("source", "")
        model = source.removeprefix("resources/").removesuffix(".fmu")
        if source != f"resources/{model}.fmu" or model not in fmus:
            continue
        text = _fmu_description(fmus[model])
        if text:
            comp.set("description", text)
    return bytes(etree.tostring(root.getroottree(), xml_declaration=True, encoding="UTF-8"))
