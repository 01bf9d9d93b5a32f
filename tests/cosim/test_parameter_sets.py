"""``cosim.study.parameter_sets``: scenarios.toml as SSV parameter sets and SSD variants, without
a build (the variables' types from the core blocks' declarations)."""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path

import pytest
from fmpy.ssp.ssd import validate_tree
from lxml import etree

from cosim.study import parameter_sets as ps
from cosim.study.scenarios import load_scenarios

ROOT = Path(__file__).resolve().parents[2]
SSD_FILE = ROOT / "components" / "HypersonicL1.ssd"
NS = {"ssd": ps.SSD_NS, "ssv": ps.SSV_NS, "ssc": ps.SSC_NS}


def _types(component: str, variable: str) -> str:
    """FMI types from the core blocks (what the FMUs declare; ``KeyError`` if unknown)."""
    from hsvl1.baseline import BaselineController
    from hsvl1.l1_blocks import L1FlightPath, L1Pitch, L1Velocity
    from hsvl1.reference import ReferenceGenerator
    from hsvl1.vehicle import Vehicle

    blocks = {"HypersonicVehicle": Vehicle, "ReferenceGenerator": ReferenceGenerator,
              "BaselineController": BaselineController, "L1Velocity": L1Velocity,
              "L1FlightPath": L1FlightPath, "L1Pitch": L1Pitch}
    for var in blocks[component].PARAMETERS:
        if var.name == variable:
            return var.kind.capitalize()
    raise KeyError(variable)


@pytest.fixture(scope="module")
def members() -> dict[str, bytes]:
    return ps.archive_members(SSD_FILE, _types)


def test_one_set_per_scenario_and_component_and_one_variant_per_pair(members):
    book = load_scenarios()
    ssv = {n for n in members if n.endswith(".ssv")}
    want = {f"resources/parameters/scenario_{s}/{t.partition('.')[0]}.ssv"
            for s in book.scenarios for t in book.scenario(s).start_values}
    want |= {f"resources/parameters/controller_{c}/{t.partition('.')[0]}.ssv"
             for c in book.controllers for t in book.controller(c).start_values}
    assert ssv == want and "resources/parameters/scenario_V/HypersonicVehicle.ssv" in ssv
    variants = {n for n in members if n.endswith(".ssd")}
    assert variants == {ps.variant_name(c, s) for c in book.controllers for s in book.scenarios}
    for name, data in members.items():
        validate_tree(etree.fromstring(data), "SystemStructureParameterValues.xsd"
                      if name.endswith(".ssv") else "SystemStructureDescription.xsd")


def test_the_sets_hold_the_start_values_of_scenarios_toml_typed(members):
    book = load_scenarios()
    for c, cfg in book.controllers.items():
        for target, value in cfg.start_values.items():
            comp, _, var = target.partition(".")
            root = ET.fromstring(members[f"resources/parameters/controller_{c}/{comp}.ssv"])
            assert root.get("name") == c
            p = root.find(f"ssv:Parameters/ssv:Parameter[@name='{var}']", NS)
            assert p is not None and len(p) == 1
            kind = p[0].tag.rpartition("}")[2]
            assert kind == _types(comp, var)
            text = p[0].get("value")
            if kind == "Boolean":
                assert text == ("true" if value else "false")
            else:
                assert float(text) == value
    v = ET.fromstring(members["resources/parameters/scenario_V/HypersonicVehicle.ssv"])
    assert [(p.get("name"), p[0].tag.rpartition("}")[2], p[0].get("value"))
            for p in v.find("ssv:Parameters", NS)] == [("reduced_control", "Boolean", "true")]


def test_a_variant_binds_scenario_then_configuration_and_drops_what_it_drops(members):
    sat = ET.fromstring(members["augmented-sat_V.ssd"])
    comps = {c.get("name"): c for c in sat.iter(f"{{{ps.SSD_NS}}}Component")}
    sources = {n: [b.get("source") for b in c.findall("ssd:ParameterBindings/"
                                                       "ssd:ParameterBinding", NS)]
               for n, c in comps.items()}
    assert sources["HypersonicVehicle"] == ["resources/parameters/scenario_V/HypersonicVehicle.ssv"]
    assert sources["L1Velocity"] == ["resources/parameters/controller_augmented-sat/L1Velocity.ssv"]
    assert all(not s for n, s in sources.items() if n not in ("HypersonicVehicle", "L1Velocity"))
    kinds = {c.get("name"): c.get("kind") for c in comps["L1Velocity"].find("ssd:Connectors", NS)}
    assert kinds["saturation_aware"] == kinds["allocation_gain"] == "parameter"
    base = ET.fromstring(members["baseline_V.ssd"])
    names = {c.get("name") for c in base.iter(f"{{{ps.SSD_NS}}}Component")}
    assert names == {"HypersonicVehicle", "ReferenceGenerator", "BaselineController"}
    for conn in base.iter(f"{{{ps.SSD_NS}}}Connection"):
        assert {conn.get("startElement"), conn.get("endElement")} <= names
    plain = ET.fromstring(members["augmented_I.ssd"])
    assert plain.find(".//ssd:ParameterBindings", NS) is None
    assert b"<oms:FixedStepMaster" in members["augmented_I.ssd"]


def _book(tmp_path: Path, extra: str):
    text = (ROOT / "cosim" / "study" / "scenarios.toml").read_text() + extra
    path = tmp_path / "experiment.toml"
    path.write_text(text)
    return load_scenarios(path)


@pytest.mark.parametrize("extra, words", [
    ('\n[scenarios.VII]\nname = "x"\n[scenarios.VII.start_values]\n"Nobody.x" = 1.0\n',
     "scenario VII: Nobody.x: the system has no component 'Nobody'"),
    ('\n[scenarios.VII]\nname = "x"\n[scenarios.VII.start_values]\n'
     '"HypersonicVehicle.no_such" = 1.0\n',
     "scenario VII: HypersonicVehicle.no_such is not a variable of HypersonicVehicle"),
    ('\n[scenarios.VII]\nname = "x"\n[scenarios.VII.start_values]\n'
     '"HypersonicVehicle.m" = true\n',
     "scenario VII: HypersonicVehicle.m: True is a Boolean, the variable a Real"),
    ('\n[scenarios.VII]\nname = "x"\n[scenarios.VII.start_values]\n'
     '"HypersonicVehicle.substeps" = 2.5\n',
     "scenario VII: HypersonicVehicle.substeps: 2.5 is not an Integer"),
])
def test_a_start_value_the_system_cannot_take_is_refused_by_name(tmp_path, extra, words):
    with pytest.raises(ps.ParameterSetError) as info:
        ps.archive_members(SSD_FILE, _types, _book(tmp_path, extra))
    assert str(info.value) == words


def test_an_integer_and_a_real_are_written_exactly(tmp_path):
    book = _book(tmp_path, '\n[scenarios.VII]\nname = "x"\n[scenarios.VII.start_values]\n'
                           '"HypersonicVehicle.substeps" = 4\n"HypersonicVehicle.m" = 0.1\n')
    members = ps.archive_members(SSD_FILE, _types, book)
    root = ET.fromstring(members["resources/parameters/scenario_VII/HypersonicVehicle.ssv"])
    got = {p.get("name"): (p[0].tag.rpartition("}")[2], p[0].get("value"))
           for p in root.find("ssv:Parameters", NS)}
    assert got == {"substeps": ("Integer", "4"), "m": ("Real", "0.1")}
