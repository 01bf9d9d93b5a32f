"""The build's SSD checks and packing (``build_fmus.check_ssd``, ``build_fmus.pack_systems``):
every SSD under ``components/`` is packed, and each kind of wrong SSD is reported, not packed."""

from __future__ import annotations

import re
import shutil
import zipfile
from pathlib import Path

import pytest

import build_fmus

SSD = build_fmus.SSD_SOURCE.read_text()


def _write(tmp_path: Path, name: str, text: str) -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


BROKEN = [
    ("fed twice", lambda t: t.replace(
        'endElement="HypersonicVehicle" endConnector="Phi_c"',
        'endElement="HypersonicVehicle" endConnector="delta_e_c"', 1), "is fed twice"),
    ("unknown connector", lambda t: t.replace('name="delta_e_a" kind="input"',
                                              'name="delta_e_x" kind="input"', 1),
     "declares no connector 'delta_e_a'"),
    ("wrong kind", lambda t: t.replace('name="V_ref" kind="output"',
                                       'name="V_ref" kind="input"', 1),
     "has kind 'input' but causality 'output'"),
    ("no default experiment", lambda t: re.sub(
        r"<ssd:DefaultExperiment.*</ssd:DefaultExperiment>", "", t, flags=re.S),
     "no ssd:DefaultExperiment"),
    ("system-level connectors", lambda t: re.sub(
        r"(<ssd:System [^>]*>)", r'\1<ssd:Connectors><ssd:Connector name="x" kind="input"/>'
        r"</ssd:Connectors>", t, count=1), "system-level connectors present"),
    ("not xml", lambda t: t[: len(t) // 2], "cannot parse"),
]


@pytest.mark.parametrize("case,edit,message", BROKEN, ids=[b[0] for b in BROKEN])
def test_check_ssd_reports_each_fault(built_fmus, tmp_path, case, edit, message):
    broken = edit(SSD)
    assert broken != SSD, "the edit did not apply"
    problems = build_fmus.check_ssd(_write(tmp_path, "Broken.ssd", broken), built_fmus)
    assert any(message in p for p in problems), problems


def test_every_ssd_is_packed_and_a_foreign_component_refused(built_fmus, tmp_path, monkeypatch,
                                                             capsys):
    comps = tmp_path / "components"
    comps.mkdir()
    shutil.copy2(build_fmus.SSD_SOURCE, comps / "HypersonicL1.ssd")
    _write(comps, "Second.ssd", SSD.replace('name="HypersonicL1"', 'name="Second"'))
    _write(comps, "Foreign.ssd", SSD.replace("resources/L1Pitch.fmu", "resources/NoSuchUnit.fmu"))
    _write(comps, "Garbage.ssd", "<not-an-ssd/>")
    monkeypatch.setattr(build_fmus, "COMPONENTS", comps)
    monkeypatch.setattr(build_fmus, "BUILD_DIR", tmp_path / "build")
    monkeypatch.setattr(build_fmus, "ROOT", tmp_path)
    problems = build_fmus.pack_systems(dict(built_fmus))
    assert sorted(p.name for p in (tmp_path / "build").glob("*.ssp")) == ["HypersonicL1.ssp",
                                                                         "Second.ssp"]
    assert len(problems) == 2, problems
    assert "Foreign.ssd: components of no declared unit: NoSuchUnit" in problems
    assert any("Garbage.ssd" in p and "root element" in p for p in problems), problems
    with zipfile.ZipFile(tmp_path / "build" / "Second.ssp") as z:
        # the SSD as packed: described and with the connectors' units (build_fmus.packed_ssd)
        assert z.read("SystemStructure.ssd") == build_fmus.packed_ssd(
            (comps / "Second.ssd").read_bytes(), dict(built_fmus))
        assert sorted(z.namelist())[0] == "SystemStructure.ssd"
