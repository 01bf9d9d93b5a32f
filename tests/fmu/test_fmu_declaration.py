"""Each built FMU carries its unit's declaration (timing as a vendor annotation, step policy), and
the unit READMEs are what the declarations generate (byte-stable) and say how to run the unit
alone."""

from __future__ import annotations

import copy
import csv
import subprocess
import sys
from pathlib import Path

import pytest
from fmu_harness import MODELS, ROOT

import build_fmus
from unitdecl import unit_by_name
from unitdecl.checks import check_model_description, read_model_description_xml
from unitdecl.fmu_stage import TOOL_NAME, read_unit_timing
from unitdecl.readme import readme_text, standalone_command

UNITS = unit_by_name(ROOT / "components")


@pytest.mark.parametrize("model", MODELS)
def test_fmu_declares_the_timing_of_its_unit_toml(built_fmus, model):
    assert read_unit_timing(built_fmus[model]) == UNITS[model].timing
    md = read_model_description_xml(built_fmus[model])
    tags = [c.tag for c in md]
    assert tags.index("DefaultExperiment") + 1 == tags.index("VendorAnnotations") \
        == tags.index("ModelVariables") - 1
    flag = md.find("CoSimulation").get("canHandleVariableCommunicationStepSize")
    assert flag == ("true" if UNITS[model].variable_step else "false")


def test_model_description_check_finds_a_wrong_or_missing_annotation(built_fmus):
    unit = UNITS["HypersonicVehicle"]
    md = read_model_description_xml(built_fmus[unit.model])
    assert check_model_description(unit, md) == []
    wrong = copy.deepcopy(md)
    wrong.find(f"VendorAnnotations/Tool[@name='{TOOL_NAME}']/Unit").set("timing", "sampled")
    assert check_model_description(unit, wrong) == [
        "HypersonicVehicle: vendor annotation timing is 'sampled', declared 'continuous' in "
        "unit.toml"]
    missing = copy.deepcopy(md)
    missing.remove(missing.find("VendorAnnotations"))
    assert "timing is None" in check_model_description(unit, missing)[0]
    step = copy.deepcopy(md)
    step.find("CoSimulation").set("canHandleVariableCommunicationStepSize", "false")
    assert check_model_description(unit, step) == [
        "HypersonicVehicle: canHandleVariableCommunicationStepSize is 'false', declared "
        "variable_step = true in unit.toml"]


@pytest.mark.parametrize("model", MODELS)
def test_unit_readme_is_the_generated_one(built_fmus, model):
    """The committed README is byte for byte what the build generates (so the build changes
    nothing)."""
    assert UNITS[model].readme_path.read_bytes() == readme_text(UNITS[model]).encode("utf-8")


def _rows(path: Path) -> list[list[str]]:
    with path.open(newline="") as f:
        return [[c.strip('"') for c in r] for r in csv.reader(f)]


@pytest.mark.parametrize("model", MODELS)
def test_readme_command_reproduces_the_reference(built_fmus, model, tmp_path):
    """The "Using the unit alone" command of the README, run as written (output redirected to a
    temporary file), writes exactly the unit's ``_ref.csv``."""
    unit = UNITS[model]
    has_inputs = bool(unit.block_class().INPUTS)
    cmd = standalone_command(unit, has_inputs)
    assert " ".join(cmd) in unit.readme_path.read_text()
    out = tmp_path / "out.csv"
    cmd[cmd.index("--output-file") + 1] = str(out)
    cmd[0] = str(Path(sys.executable).with_name("fmpy"))
    proc = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    ref = _rows(unit.folder / f"{model}_ref.csv")
    got = _rows(out)
    assert got[0] == ref[0]
    assert [[float(x) for x in r] for r in got[1:]] == [[float(x) for x in r] for r in ref[1:]]


def test_editing_readme_prose_rebuilds_the_readme_only(tmp_path):
    """In a copy of the build inputs: a changed summary rewrites the README, the FMU is skipped."""
    import shutil

    shutil.copy2(ROOT / "build_fmus.py", tmp_path / "build_fmus.py")
    shutil.copytree(ROOT / "components", tmp_path / "components",
                    ignore=shutil.ignore_patterns("__pycache__", "*.csv"))

    def build():
        return subprocess.run([sys.executable, str(tmp_path / "build_fmus.py"), "--no-ssp",
                               "--only", "L1Pitch"], cwd=tmp_path, capture_output=True, text=True,
                              timeout=300)

    first = build()
    assert first.returncode == 0 and "built    L1Pitch" in first.stdout, first.stdout + first.stderr
    toml = tmp_path / "components" / "L1Pitch" / "unit.toml"
    toml.write_text(toml.read_text().replace("Inner-loop L1", "Inner-loop (edited) L1"))
    second = build()
    assert second.returncode == 0, second.stdout + second.stderr
    assert "skipped  L1Pitch" in second.stdout
    assert "updated  components/L1Pitch/README.md" in second.stdout
    readme = tmp_path / "components" / "L1Pitch" / "README.md"
    assert "Inner-loop (edited) L1" in readme.read_text()
    toml.write_text(toml.read_text().replace('timing = "sampled"', 'timing = "continuous"'))
    third = build()
    assert third.returncode == 0 and "built    L1Pitch" in third.stdout, third.stdout
    assert read_unit_timing(tmp_path / "build" / "fmus" / "L1Pitch.fmu") == "continuous"


def test_build_module_attributes_follow_the_declarations():
    """``build_fmus.UNITS`` / ``UNIT_BY_NAME`` (used by other tools) are the discovered units."""
    assert tuple(u.model for u in build_fmus.UNITS) == MODELS
    assert build_fmus.UNIT_BY_NAME["L1Pitch"].fmu_path == ROOT / "build" / "fmus" / "L1Pitch.fmu"
