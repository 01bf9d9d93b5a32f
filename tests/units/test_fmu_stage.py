"""What shapes an FMU (:mod:`unitdecl.fmu_stage`): the source hash (README prose excluded) and the
vendor annotation carrying the declared timing."""

from __future__ import annotations

import xml.etree.ElementTree as ET
import zipfile
from dataclasses import replace
from pathlib import Path

import pytest

from unitdecl import discover_units
from unitdecl.fmu_stage import (
    TOOL_NAME,
    annotate_fmu,
    annotate_model_description,
    read_unit_timing,
    source_hash,
    vendor_annotation,
)

ROOT = Path(__file__).resolve().parents[2]
CORE = ROOT / "components" / "hsvl1"

MD = b"""<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="X">
\t<CoSimulation modelIdentifier="X"/>
\t<DefaultExperiment startTime="0.0" stopTime="300.0" stepSize="0.01"/>
\t<ModelVariables>
\t</ModelVariables>
\t<ModelStructure/>
</fmiModelDescription>
"""


def _unit():
    return discover_units()[0]


def test_readme_prose_is_not_hashed_but_the_fmu_fields_are(tmp_path):
    """Editing a unit's summary or equations does not rebuild its FMU; its timing, step policy,
    core, slave script and the core package do."""
    u = _unit()
    h = source_hash(u, CORE)
    assert source_hash(replace(u, summary="other prose", equations=("x",)), CORE) == h
    assert source_hash(replace(u, crosscheck_stop_time=99.0), CORE) == h
    other = "continuous" if u.timing == "sampled" else "sampled"
    for changed in (replace(u, timing=other), replace(u, variable_step=not u.variable_step),
                    replace(u, core=u.core + "X")):
        assert source_hash(changed, CORE) != h
    copy = tmp_path / "components"
    (copy / u.model).mkdir(parents=True)
    import shutil

    shutil.copytree(CORE, copy / "hsvl1", ignore=shutil.ignore_patterns("__pycache__", "*.c"))
    script = copy / u.model / u.script
    script.write_bytes(u.script_path.read_bytes())
    moved = replace(u, folder=copy / u.model)
    assert source_hash(moved, copy / "hsvl1") == h  # paths are hashed relative to components/
    script.write_text(script.read_text() + "\n# changed\n")
    assert source_hash(moved, copy / "hsvl1") != h
    script.write_bytes(u.script_path.read_bytes())
    (copy / "hsvl1" / "design.py").write_text((CORE / "design.py").read_text() + "\n")
    assert source_hash(moved, copy / "hsvl1") != h


def test_annotation_goes_between_default_experiment_and_model_variables():
    out = annotate_model_description(MD, "continuous")
    root = ET.fromstring(out)
    tags = [c.tag for c in root]
    assert tags == ["CoSimulation", "DefaultExperiment", "VendorAnnotations", "ModelVariables",
                    "ModelStructure"]
    tool = root.find("VendorAnnotations/Tool")
    assert tool.get("name") == TOOL_NAME and tool.find("Unit").get("timing") == "continuous"
    assert out.replace(vendor_annotation("continuous").encode() + b"\n\t", b"") == MD


def test_annotation_refusals():
    with pytest.raises(ValueError, match="timing must be one of sampled, continuous"):
        vendor_annotation("fast")
    with pytest.raises(RuntimeError, match="already has VendorAnnotations"):
        annotate_model_description(annotate_model_description(MD, "sampled"), "sampled")
    with pytest.raises(RuntimeError, match="no ModelVariables"):
        annotate_model_description(b"<fmiModelDescription/>", "sampled")


def test_annotate_fmu_rewrites_only_the_model_description(tmp_path):
    fmu = tmp_path / "X.fmu"
    with zipfile.ZipFile(fmu, "w") as z:
        z.writestr("modelDescription.xml", MD)
        z.writestr("binaries/linux64/X.so", b"\x7fELF...")
        z.writestr("resources/a.txt", "a", compress_type=zipfile.ZIP_DEFLATED)
    assert read_unit_timing(fmu) is None
    annotate_fmu(fmu, "sampled")
    assert read_unit_timing(fmu) == "sampled"
    with zipfile.ZipFile(fmu) as z:
        assert z.namelist() == ["modelDescription.xml", "binaries/linux64/X.so", "resources/a.txt"]
        assert z.read("binaries/linux64/X.so") == b"\x7fELF..."
        assert z.read("resources/a.txt") == b"a"
        assert z.getinfo("resources/a.txt").compress_type == zipfile.ZIP_DEFLATED
    assert not list(tmp_path.glob("*.annotating"))


def test_annotate_fmu_adds_hash_checked_bytecode_the_import_system_uses(tmp_path):
    """Each Python source in resources/ gets its __pycache__ bytecode (hash-checked),
    which an unpacked copy imports without compiling; an edited source is compiled instead."""
    import importlib.util
    import subprocess
    import sys

    source = b"VALUE = 6 * 7\n"
    fmu = tmp_path / "X.fmu"
    with zipfile.ZipFile(fmu, "w") as z:
        z.writestr("modelDescription.xml", MD)
        z.writestr("resources/pkg_h9/__init__.py", b"")
        z.writestr("resources/pkg_h9/mod.py", source)
        z.writestr("binaries/x.py", b"not a resource")
    annotate_fmu(fmu, "sampled")
    pyc = importlib.util.cache_from_source("resources/pkg_h9/mod.py")
    with zipfile.ZipFile(fmu) as z:
        names = z.namelist()
        data = z.read(pyc)
    assert names == ["modelDescription.xml", "resources/pkg_h9/__init__.py",
                     importlib.util.cache_from_source("resources/pkg_h9/__init__.py"),
                     "resources/pkg_h9/mod.py", pyc, "binaries/x.py"]
    assert int.from_bytes(data[4:8], "little") == 0b11          # hash-based, checked
    assert data[8:16] == importlib.util.source_hash(source)
    unpacked = tmp_path / "unpacked"
    with zipfile.ZipFile(fmu) as z:
        z.extractall(unpacked)
    # run from the unpacked resources/ (`-c` imports from the working directory), with every
    # compilation from source counted
    probe = ("import importlib.machinery as m; "
             "calls = []; orig = m.SourceFileLoader.source_to_code; "
             "m.SourceFileLoader.source_to_code = lambda *a, **k: calls.append(a[1]) or "
             "orig(*a, **k); import pkg_h9.mod as x; print(x.VALUE, len(calls))")
    run = [sys.executable, "-B", "-c", probe]
    where = unpacked / "resources"
    assert subprocess.run(run, capture_output=True, text=True, cwd=where).stdout.split() == \
        ["42", "0"]
    (where / "pkg_h9" / "mod.py").write_bytes(b"VALUE = 1\n")
    assert subprocess.run(run, capture_output=True, text=True, cwd=where).stdout.split() == \
        ["1", "1"]
