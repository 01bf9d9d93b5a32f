"""Every SSD of the built archives carries OMSimulator's system annotation beside the OSP one.

OMSimulator v3.0.0 (``Model::getSystemType``, ``SystemWC::importFromSSD_SimulationInformation``)
reads, with pugixml and so by the literal element names, ``ssd:System/ssd:Annotations/
ssc:Annotation[@type="org.openmodelica"]/oms:Annotations/oms:SimulationInformation`` and takes a
``oms:FixedStepMaster`` with a ``description`` it knows (``oms-ma``) and a ``stepSize`` as a weakly
coupled system with a fixed-step master; without the annotation its importer aborts
(``[NewSystem] internal error``). The step must be the OSP annotation's (0.01 s).
"""

from __future__ import annotations

import re
import xml.etree.ElementTree as ET
import zipfile

import pytest

import build_fmus

SSD = "{http://ssp-standard.org/SSP1/SystemStructureDescription}"
SSC = "{http://ssp-standard.org/SSP1/SystemStructureCommon}"
OSP = "{http://opensimulationplatform.com/SSP/OSPAnnotations}"


def _descriptions(built_fmus) -> list[tuple[str, bytes]]:
    out = []
    for ssp in sorted(build_fmus.BUILD_DIR.glob("*.ssp")):
        with zipfile.ZipFile(ssp) as z:
            out += [(f"{ssp.name}:{n}", z.read(n)) for n in z.namelist() if n.endswith(".ssd")]
    assert len(out) >= 2 * 19               # two systems: the default SSD and 18 variants each
    return out


def test_every_ssd_has_the_omsimulator_fixed_step_master(built_fmus):
    for name, data in _descriptions(built_fmus):
        text = data.decode()
        # pugixml matches qualified names: the prefixes must be exactly these
        assert re.search(r'<ssc:Annotation type="org.openmodelica">\s*<oms:Annotations>\s*'
                         r'<oms:SimulationInformation>\s*<oms:FixedStepMaster ', text), name
        root = ET.fromstring(data)
        system = root.find(f"{SSD}System")
        assert system is not None, name
        anns = [a for a in system.findall(f"{SSD}Annotations/{SSC}Annotation")
                if a.get("type") == "org.openmodelica"]
        assert len(anns) == 1, name
        master = [e for e in anns[0].iter() if e.tag.endswith("}FixedStepMaster")]
        assert len(master) == 1 and master[0].get("description") == "oms-ma", name
        osp = root.find(f"{SSD}DefaultExperiment/{SSD}Annotations/{SSC}Annotation/"
                        f"{OSP}Algorithm/{OSP}FixedStepAlgorithm")
        assert osp is not None, name
        assert float(master[0].get("stepSize", "nan")) == pytest.approx(
            float(osp.get("baseStepSize", "nan")), abs=0.0) == 0.01, name
