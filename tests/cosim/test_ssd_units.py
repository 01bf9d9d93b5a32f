"""Units on the packed SSD's connectors (cosim/system/ssd_units.py, called by build_fmus.py's pack
step): every Real connector carries the unit its FMU declares, every unit used is defined with its
SI base units, the SSD stays valid SSP 1.0, and FMPy still runs the system."""

from __future__ import annotations

import io
import zipfile

import pytest
from lxml import etree

from cosim.system.ssd_units import SSC_NS, SSD_NS, UnitError, decompose, variable_units

NS = {"ssd": SSD_NS, "ssc": SSC_NS}


def _packed(ssp):
    with zipfile.ZipFile(ssp) as z:
        root = etree.parse(io.BytesIO(z.read("SystemStructure.ssd"))).getroot()
        fmus = {}
        for name in z.namelist():
            if name.startswith("resources/") and name.endswith(".fmu"):
                fmus[name] = z.read(name)
    return root, fmus


def test_every_connector_has_its_fmus_unit_and_every_unit_is_defined(build_dir, tmp_path):
    for ssp in ("HypersonicL1.ssp", "HypersonicL1Delay.ssp"):
        root, fmus = _packed(build_dir / ssp)
        defined = {u.get("name"): u.find("ssc:BaseUnit", NS)
                   for u in root.iterfind("ssd:Units/ssc:Unit", NS)}
        checked = 0
        for comp in root.iterfind(".//ssd:Component", NS):
            path = tmp_path / comp.get("source").rpartition("/")[2]
            path.write_bytes(fmus[comp.get("source")])
            declared = variable_units(path)
            for conn in comp.iterfind("ssd:Connectors/ssd:Connector", NS):
                real = conn.find("ssc:Real", NS)
                assert real.get("unit") == declared.get(conn.get("name")), \
                    (ssp, comp.get("name"), conn.get("name"))
                if real.get("unit"):
                    assert real.get("unit") in defined
                    checked += 1
        assert checked > 20 and defined["ft/s"].get("m") == "1"
        assert defined["ft/s"].get("s") == "-1" and float(defined["ft/s"].get("factor")) == 0.3048
        from fmpy.ssp.ssd import validate_tree

        validate_tree(root, "SystemStructureDescription.xsd")  # raises when invalid


def test_decompose_reads_the_projects_unit_names():
    assert decompose("rad/s") == ({"rad": 1, "s": -1}, 1.0)
    assert decompose("per rad") == ({"rad": -1}, 1.0)
    exps, factor = decompose("lbf/ft/rad^2")
    assert exps == {"kg": 1, "s": -2, "rad": -2} and factor == pytest.approx(14.593902937)
    with pytest.raises(UnitError, match="unknown symbol 'furlong'"):
        decompose("furlong/s")
    with pytest.raises(UnitError, match="not an integer"):
        decompose("slug^0.5 ft")


def test_fmpy_runs_the_system_with_units(build_dir):
    from fmpy.ssp.simulation import simulate_ssp

    result = simulate_ssp(str(build_dir / "HypersonicL1.ssp"), stop_time=0.05, step_size=0.01)
    assert len(result) >= 5
