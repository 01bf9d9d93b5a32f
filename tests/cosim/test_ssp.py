"""SSD/SSP parsing, the baseline configuration, malformed input and the scenario file."""

from __future__ import annotations

import zipfile
from pathlib import Path

import pytest

from cosim.engine.schedule import execution_order
from cosim.study.scenarios import ScenarioError, load_scenarios
from cosim.system.ssp import SSPError, load_system, parse_ssd

ROOT = Path(__file__).resolve().parents[2]
PROJECT_SSD = ROOT / "components" / "HypersonicL1.ssd"
L1 = ("L1Velocity", "L1FlightPath", "L1Pitch")

HEAD = ('<ssd:SystemStructureDescription version="1.0" name="S" '
        'xmlns:ssd="http://ssp-standard.org/SSP1/SystemStructureDescription" '
        'xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues">')


def ssd(elements: str, connections: str = "", extra: str = "") -> str:
    return (f'{HEAD}<ssd:System name="S"><ssd:Elements>{elements}</ssd:Elements>'
            f'<ssd:Connections>{connections}</ssd:Connections></ssd:System>{extra}'
            '</ssd:SystemStructureDescription>')


def comp(name: str, connectors: str = "", bindings: str = "") -> str:
    cons = f"<ssd:Connectors>{connectors}</ssd:Connectors>" if connectors else ""
    return (f'<ssd:Component name="{name}" type="application/x-fmu-sharedlibrary" '
            f'source="resources/{name}.fmu">{cons}{bindings}</ssd:Component>')


def conn(a: str, x: str, b: str, y: str) -> str:
    return (f'<ssd:Connection startElement="{a}" startConnector="{x}" endElement="{b}" '
            f'endConnector="{y}"/>')


@pytest.fixture
def fmu_dir(tmp_path: Path) -> Path:
    (tmp_path / "resources").mkdir()
    for n in ("A", "B"):
        (tmp_path / "resources" / f"{n}.fmu").write_bytes(b"")
    return tmp_path


def test_project_ssd_reads_with_six_components_and_baseline_drops_l1():
    system = load_system(PROJECT_SSD, require_fmus=False)
    names = {c.model_name for c in system.components}
    assert names == {"HypersonicVehicle", "BaselineController", "ReferenceGenerator", *L1}
    assert all(c.source == f"resources/{c.model_name}.fmu" for c in system.components)
    base = system.without(L1)
    assert {c.model_name for c in base.components} == names - set(L1)
    kept = {c.name for c in base.components}
    assert base.connections and all(k.start_element in kept and k.end_element in kept
                                    for k in base.connections)
    fed = {(k.end_element, k.end_connector) for k in base.connections}
    assert ("BaselineController", "Phi_a") not in fed           # keeps its start value 0
    timing = {c.name: "continuous" if c.name == "HypersonicVehicle" else "sampled"
              for c in system.components}
    assert execution_order(system, timing)[-1] == "HypersonicVehicle"


def test_parses_connections_bindings_and_default_experiment(fmu_dir: Path):
    binding = ('<ssd:ParameterBindings><ssd:ParameterBinding><ssd:ParameterValues>'
               '<ssv:ParameterSet version="1.0" name="p"><ssv:Parameters>'
               '<ssv:Parameter name="k"><ssv:Real value="2.5"/></ssv:Parameter>'
               '<ssv:Parameter name="on"><ssv:Boolean value="true"/></ssv:Parameter>'
               '<ssv:Parameter name="n"><ssv:Integer value="3"/></ssv:Parameter>'
               '</ssv:Parameters></ssv:ParameterSet></ssd:ParameterValues>'
               '</ssd:ParameterBinding></ssd:ParameterBindings>')
    text = ssd(comp("A", bindings=binding) + comp("B"), conn("A", "y", "B", "u"),
               '<ssd:DefaultExperiment startTime="0" stopTime="300"/>')
    s = parse_ssd(text, root=fmu_dir)
    assert [c.name for c in s.components] == ["A", "B"]
    assert str(s.connections[0]) == "A.y -> B.u"
    assert s.component("A").start_values == {"k": 2.5, "on": True, "n": 3}
    assert s.default_experiment.stop_time == 300.0


def test_reads_ssp_archive(tmp_path: Path, fmu_dir: Path):
    archive = tmp_path / "s.ssp"
    with zipfile.ZipFile(archive, "w") as z:
        z.writestr("SystemStructure.ssd", ssd(comp("A") + comp("B"), conn("A", "y", "B", "u")))
        z.writestr("resources/A.fmu", b"")
        z.writestr("resources/B.fmu", b"")
    s = load_system(archive)
    assert s.component("B").path.is_file() and s.origin == archive


@pytest.mark.parametrize("text, match", [
    ("<not xml", "malformed XML"),
    ("<root/>", "expected ssd:SystemStructureDescription"),
    (ssd(""), "no components"),
    (ssd(comp("A") + comp("A")), "duplicate component name"),
    (ssd(comp("A") + comp("B"), conn("A", "y", "C", "u")), "unknown end element 'C'"),
    (ssd(comp("A") + comp("B", '<ssd:Connector name="u" kind="input"/>'),
         conn("A", "y", "B", "v")), "declares no connector 'v'"),
    (ssd(comp("A") + comp("B"), conn("A", "y", "B", "u") + conn("A", "z", "B", "u")),
     "fed twice"),
    (ssd(comp("A") + comp("Missing")), "FMU of component 'Missing' not found"),
    (ssd('<ssd:Component name="A"/>'), "has no source"),
    (ssd(comp("A") + comp("B"), '<ssd:Connection startConnector="x" endElement="B" '
         'endConnector="u"/>'), "system-level connector"),
    (ssd('<ssd:System name="inner"/>'), "nested systems"),
    (ssd(comp("A"), extra='<ssd:DefaultExperiment stopTime="soon"/>'), "not a number"),
])
def test_malformed_ssd_raises_one_line_error(fmu_dir: Path, text: str, match: str):
    with pytest.raises(SSPError, match=match) as info:
        parse_ssd(text, root=fmu_dir)
    assert "\n" not in str(info.value)


def test_missing_and_non_zip_files(tmp_path: Path):
    with pytest.raises(SSPError, match="no such"):
        load_system(tmp_path / "nope.ssp")
    bad = tmp_path / "bad.ssp"
    bad.write_text("<xml")
    with pytest.raises(SSPError, match="malformed XML"):
        load_system(bad)
    empty = tmp_path / "empty.ssp"
    with zipfile.ZipFile(empty, "w") as z:
        z.writestr("readme.txt", "x")
    with pytest.raises(SSPError, match="contains no SystemStructure.ssd"):
        load_system(empty)


def test_scenario_file_defines_six_scenarios_vi_is_the_union():
    book = load_scenarios()
    assert list(book.scenarios) == ["I", "II", "III", "IV", "V", "VI"]
    assert dict(book.scenario("I").start_values) == {}
    union: dict = {}
    for k in ("II", "III", "IV", "V"):
        sv = dict(book.scenario(k).start_values)
        assert len(sv) == 1 and list(sv.values()) == [True]
        union.update(sv)
    assert dict(book.scenario("VI").start_values) == union
    assert book.controller("baseline").drop == L1 and book.controller("augmented").drop == ()
    assert book.step == 0.01 and book.t_end == 300.0
    with pytest.raises(ScenarioError, match="unknown scenario 'VII'"):
        book.scenario("VII")
