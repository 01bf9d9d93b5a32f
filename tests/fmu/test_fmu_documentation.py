"""Every FMU documents itself (unitdecl.documentation): ``documentation/index.html`` agrees with its
model description (every variable's causality, type, unit, start and bounds; the description;
the default experiment; the host requirements the FMU checks), the SSP's components carry the same
description, and the standalone command of each unit's documentation runs its whole default
horizon (the vehicle's inputs start at its trim)."""

from __future__ import annotations

import csv
import json
import subprocess
import sys
import zipfile
from html.parser import HTMLParser
from pathlib import Path

import pytest
from fmpy.ssp.ssd import validate_tree
from fmu_harness import MODELS, ROOT
from lxml import etree

from unitdecl import unit_by_name
from unitdecl.documentation import (
    DOC_MEMBER,
    check_documentation,
    default_command,
    description,
    index_html,
)
from unitdecl.host import host_requirements, python_range, requirements_json

UNITS = unit_by_name(ROOT / "components")
SSD_NS = "{http://ssp-standard.org/SSP1/SystemStructureDescription}"


class _Page(HTMLParser):
    """The variable rows (``tr.variable`` -> {cell class: text}) and the texts by element id."""

    def __init__(self) -> None:
        super().__init__()
        self.rows: dict[str, dict[str, str]] = {}
        self.ids: dict[str, str] = {}
        self._row: dict[str, str] | None = None
        self._cell: str | None = None
        self._id: str | None = None

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        if tag == "tr" and a.get("class") == "variable":
            self._row = {}
            self.rows[a["id"].removeprefix("var-")] = self._row
        elif tag == "td" and self._row is not None:
            self._cell = a.get("class")
            self._row[self._cell] = ""
        if a.get("id") and tag != "tr":
            self._id = a["id"]
            self.ids[self._id] = ""

    def handle_endtag(self, tag):
        if tag == "td":
            self._cell = None
        elif tag == "tr":
            self._row = None
        elif tag in ("p", "pre", "h2"):
            self._id = None

    def handle_data(self, data):
        if self._row is not None and self._cell is not None:
            self._row[self._cell] += data
        if self._id is not None:
            self.ids[self._id] += data


def _archive(fmu: Path) -> tuple[etree._Element, _Page, dict]:
    with zipfile.ZipFile(fmu) as z:
        md = etree.fromstring(z.read("modelDescription.xml"))
        page = _Page()
        page.feed(z.read(DOC_MEMBER).decode("utf-8"))
        req = next(json.loads(z.read(n)) for n in z.namelist()
                   if n.endswith("/host_requirements.json"))
    return md, page, req


def _same_number(html_text: str, xml_text: str | None) -> bool:
    """The page shows the declared value exactly (repr), as the model description does for the
    bounds; PythonFMU writes real start values with 16 significant digits (``f"{value:.16g}"``),
    which may be one unit of the last place off."""
    if xml_text is None:
        return html_text == ""
    if xml_text in ("true", "false"):
        return html_text == xml_text
    value = float(html_text)
    return value == float(xml_text) or float(f"{value:.16g}") == float(xml_text)


@pytest.mark.parametrize("model", MODELS)
def test_documentation_agrees_with_the_model_description(built_fmus, model):
    unit = UNITS[model]
    md, page, req = _archive(built_fmus[model])
    assert check_documentation(unit, built_fmus[model]) == []
    assert md.get("description") == description(unit) == page.ids["description"]
    svs = md.findall("ModelVariables/ScalarVariable")
    assert sorted(page.rows) == sorted(sv.get("name") for sv in svs)
    for sv in svs:
        row = page.rows[sv.get("name")]
        typ = sv[0]
        assert row["causality"] == sv.get("causality"), sv.get("name")
        assert row["type"] == typ.tag.lower(), sv.get("name")
        assert row["unit"] == (typ.get("unit") or "-"), sv.get("name")
        for attr in ("start", "min", "max"):
            if attr == "start" and sv.get("initial") == "calculated":
                assert typ.get("start") is None  # computed at initialization: none in the XML
                continue
            assert _same_number(row[attr], typ.get(attr)), (sv.get("name"), attr)
    exp = md.find("DefaultExperiment")
    assert float(exp.get("stopTime")) == 300.0 and float(exp.get("stepSize")) == 0.01
    assert " ".join(default_command(unit)) == page.ids["default-command"]
    # what the FMU checks at import (hsvl1.host) is what the page and the description state
    assert json.dumps(req, sort_keys=True) + "\n" == requirements_json(unit)
    assert req == host_requirements(unit) and req["python"] == python_range()[0]
    summary = page.ids["host-summary"]
    for name, spec in {**req["packages"], **req["solver_packages"]}.items():
        assert f"{name}{spec}" in summary and f"{name}{spec}" in md.get("description")
    assert "CPython 3.11 to 3.13" in summary


def test_the_packed_ssd_describes_each_component_as_its_fmu(built_fmus):
    for ssp in sorted((ROOT / "build").glob("*.ssp")):
        with zipfile.ZipFile(ssp) as z:
            tree = etree.fromstring(z.read("SystemStructure.ssd"))
            fmus = {n: z.read(n) for n in z.namelist() if n.endswith(".fmu")}
        validate_tree(tree, "SystemStructureDescription.xsd")  # still SSP 1.0
        comps = tree.findall(f".//{SSD_NS}Component")
        assert comps
        for comp in comps:
            model = Path(comp.get("source")).stem
            assert comp.get("description") == description(UNITS[model]), (ssp.name, model)
            assert fmus[comp.get("source")] == built_fmus[model].read_bytes()


@pytest.mark.parametrize("model", MODELS)
def test_the_documented_standalone_command_runs_the_whole_default_horizon(built_fmus, model,
                                                                          tmp_path):
    """``fmpy simulate`` as the documentation shows it (defaults: every start value, 0 to 300 s):
    exit 0, a row every 0.01 s up to 300 s, finite outputs (for the vehicle: it starts at its
    trim; with the commands at 0 it left the floating-point range at 6.06 s)."""
    cmd = default_command(UNITS[model])
    out = tmp_path / "out.csv"
    cmd[cmd.index("--output-file") + 1] = str(out)
    cmd[0] = str(Path(sys.executable).with_name("fmpy"))
    proc = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    with out.open(newline="") as f:
        rows = [[float(x) for x in r] for r in list(csv.reader(f))[1:]]
    assert len(rows) == 30001 and rows[-1][0] == pytest.approx(300.0)
    assert all(abs(x) < 1e300 for r in rows for x in r)
    if model == "HypersonicVehicle":
        md, _, _ = _archive(built_fmus[model])
        starts = {sv.get("name"): float(sv[0].get("start"))
                  for sv in md.findall("ModelVariables/ScalarVariable")
                  if sv.get("causality") == "input"}
        from hsvl1.vehicle import NOMINAL_TRIM

        assert starts == {"Phi_c": float(f"{NOMINAL_TRIM.Phi:.16g}"),
                          "delta_e_c": float(f"{NOMINAL_TRIM.delta_e:.16g}")}


def test_the_vehicle_starts_at_the_trim_it_solves(trim_point):
    """The inputs' start values are the trim the vehicle solves at its default initial condition,
    exactly (so a standalone run starts at equilibrium)."""
    from hsvl1.vehicle import Vehicle

    starts = {v.name: v.start for v in Vehicle.INPUTS}
    assert starts == {"Phi_c": trim_point["Phi_trim"], "delta_e_c": trim_point["delta_e_trim"]}


def test_documentation_is_staged_without_a_rebuild(built_fmus, tmp_path):
    """Edited prose reaches a built FMU through stage_documentation alone, and a second staging
    leaves the archive untouched."""
    from dataclasses import replace

    from unitdecl.documentation import stage_documentation

    unit = UNITS["L1Pitch"]
    fmu = tmp_path / "L1Pitch.fmu"
    fmu.write_bytes(built_fmus["L1Pitch"].read_bytes())
    assert not stage_documentation(unit, fmu)
    edited = replace(unit, summary="Edited <prose> & `code`.")
    assert stage_documentation(edited, fmu)
    with zipfile.ZipFile(fmu) as z:
        page = z.read(DOC_MEMBER).decode()
        assert z.testzip() is None
        assert sorted(z.namelist()) == sorted(zipfile.ZipFile(built_fmus["L1Pitch"]).namelist())
    assert "Edited &lt;prose&gt; &amp; <code>code</code>." in page and page == index_html(edited)
    before = fmu.read_bytes()
    assert not stage_documentation(edited, fmu) and fmu.read_bytes() == before
    assert check_documentation(unit, fmu) == [f"L1Pitch: {DOC_MEMBER} is not the generated one"]
