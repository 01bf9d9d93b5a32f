"""What a unit needs of its host: the declarations (``[host]`` of ``unit.toml``, the bounds of
``pyproject.toml``: unitdecl.host), the check the bundled core makes when it is imported and the
sentences it says (hsvl1.host), and the solver cache keyed and answered without scipy
(hsvl1.solver_cache)."""

from __future__ import annotations

import subprocess
import sys
import textwrap
import tomllib
from pathlib import Path

import pytest

from hsvl1 import host
from unitdecl import UnitDeclError, load_unit, unit_by_name
from unitdecl.host import HostSpecError, host_requirements, python_range, requirement_text

ROOT = Path(__file__).resolve().parents[2]
UNITS = unit_by_name(ROOT / "components")


def test_every_unit_declares_its_host_and_the_range_is_the_projects():
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    spec, lo, below = python_range()
    assert spec == project["requires-python"] == ">=3.11,<3.14"
    tested = {f"Programming Language :: Python :: 3.{n}" for n in range(lo[1], below[1])}
    assert tested <= set(project["classifiers"])
    for model, unit in UNITS.items():
        req = host_requirements(unit)
        expected = () if model == "TransportDelay" else ("numpy",)
        assert unit.host_packages == expected and tuple(req["packages"]) == expected
        assert unit.solver_packages == (() if model == "TransportDelay" else ("scipy",))
        assert req["python_min"] == [3, 11] and req["python_below"] == [3, 14]
    assert requirement_text(host_requirements(UNITS["L1Pitch"])) == (
        "CPython 3.11 to 3.13 with numpy>=1.26; scipy>=1.11 only for a design or trim the "
        "solver cache does not hold")
    assert requirement_text(host_requirements(UNITS["TransportDelay"])) == (
        "CPython 3.11 to 3.13 (no packages)")


def _unit(tmp_path: Path, host_table: str) -> Path:
    folder = tmp_path / "Thing"
    folder.mkdir(parents=True)
    (folder / "slave.py").write_text("")
    (folder / "unit.toml").write_text(textwrap.dedent('''\
        model = "Thing"
        core = "hsvl1.delay:TransportDelay"
        script = "slave.py"
        timing = "sampled"
        variable_step = false
        summary = "A thing."
        equations = ["eq. 1"]
        ''') + host_table)
    return folder


def test_host_table_is_validated_and_must_name_project_dependencies(tmp_path):
    with pytest.raises(UnitDeclError, match=r"key 'host\.packages' must be an array of package "
                                            r"names, got \['num py'\]$"):
        load_unit(_unit(tmp_path / "a", '[host]\npackages = ["num py"]\n'))
    with pytest.raises(UnitDeclError, match=r"unknown key\(s\) 'extra' in \[host\]"):
        load_unit(_unit(tmp_path / "b", '[host]\nextra = 1\n'))
    unit = load_unit(_unit(tmp_path / "c", '[host]\npackages = ["torch"]\n'))
    with pytest.raises(HostSpecError, match=r"\[host\] packages \['torch'\] are not "
                                            r"dependencies in pyproject.toml"):
        host_requirements(unit)
    assert load_unit(_unit(tmp_path / "d", "")).host_packages == ()


def test_python_range_must_be_a_closed_minor_range(tmp_path):
    bad = tmp_path / "pyproject.toml"
    bad.write_text('[project]\nrequires-python = ">=3.11"\n')
    with pytest.raises(HostSpecError, match=r"requires-python must be '>=X.Y,<X.Z', got '>=3.11'"):
        python_range(bad)


@pytest.fixture
def bundled(monkeypatch):
    """hsvl1.host as in an FMU of a unit needing numpy and scipy (a bundled requirements file)."""
    req = {"model": "Unit", "python": ">=3.11,<3.14", "python_min": [3, 11],
           "python_below": [3, 14], "packages": {"numpy": ">=1.26"},
           "solver_packages": {"scipy": ">=1.11"}}
    monkeypatch.setattr(host, "_cache", [req])
    monkeypatch.setattr(host, "WARNINGS", [])
    return req


def test_the_check_names_an_old_python_a_missing_package_and_warns_on_a_new_python(
        bundled, monkeypatch):
    host.check_import()  # this Python with numpy: nothing to say
    assert host.WARNINGS == []
    monkeypatch.setattr(sys, "version_info", (3, 10, 13, "final", 0))
    with pytest.raises(host.MissingRequirementError,
                       match=r"^Unit needs CPython >=3\.11,<3\.14 in the host, which runs CPython "
                             r"3\.10\.13 \(.+\)\.$"):
        host.check_import()
    monkeypatch.setattr(sys, "version_info", (3, 14, 0, "final", 0))
    host.check_import()
    assert host.WARNINGS == ["Unit is tested with CPython >=3.11,<3.14; the host runs CPython "
                             f"3.14.0 ({sys.executable})."]
    monkeypatch.setattr(sys, "version_info", (3, 11, 7, "final", 0))
    bundled["packages"] = {"hsvl1_no_such_package": ">=1"}
    with pytest.raises(host.MissingRequirementError,
                       match=r"^Unit needs hsvl1_no_such_package>=1 importable in the host's "
                             r"Python, and CPython 3\.11\.7 \(.+\) cannot find it\.$"):
        host.check_import()


def test_no_requirements_file_checks_nothing(monkeypatch):
    monkeypatch.setattr(host, "_cache", [])
    assert host.requirements() == {}  # the development package carries no file
    host.check_import()


def test_a_missing_solver_is_one_sentence(bundled):
    with pytest.raises(host.MissingRequirementError,
                       match=r"^The trim \(test\) is not in the solver cache \(hsvl1/data/"
                             r"solver_cache\.toml\) for this host and needs "
                             r"hsvl1_no_such_solver, which CPython .+ cannot import \(No module "
                             r"named 'hsvl1_no_such_solver'\)\.$"):
        host.import_solver("hsvl1_no_such_solver.optimize", "The trim (test)")


# Runs in a fresh interpreter where scipy cannot be imported (``sys.modules["scipy"] = None``):
# every committed design, discretization and trim of the units' defaults is answered by the
# cache, bit for bit the answer the venv (with scipy) gets; a problem it does not hold says so.
_NO_SCIPY = r'''
import json, sys
sys.modules["scipy"] = None
import numpy as np
from hsvl1 import baseline, l1_blocks, reference, solver_cache, vehicle
from hsvl1.host import MissingRequirementError
assert solver_cache.installed_versions() is None
blocks = [baseline.BaselineController(), vehicle.Vehicle(), l1_blocks.L1Pitch(),
          l1_blocks.L1Velocity(), l1_blocks.L1FlightPath(), reference.ReferenceGenerator()]
for b in blocks:
    b.initialize([v.start for v in type(b).INPUTS])
out = {"K": baseline.BaselineController().parameters["K[1,1]"],
       "trim": list(blocks[1].calculated()), "steps": []}
for b in blocks:
    b.do_step(0.0, 0.01, [v.start for v in type(b).INPUTS])
    out["steps"].append(list(b.outputs()))
try:
    solver_cache.expm(np.array([[0.0, 1.0], [-2.0, -0.3]]))
    out["miss"] = None
except MissingRequirementError as exc:
    out["miss"] = str(exc)
print(json.dumps(out))
'''


def test_the_units_defaults_need_no_scipy():
    def run(code: str) -> str:
        proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                              timeout=300)
        assert proc.returncode == 0, proc.stderr[-3000:]
        return proc.stdout

    import json

    without = json.loads(run(_NO_SCIPY))
    assert without["miss"].startswith("The 2x2 matrix exponential (a discretization) is not in "
                                      "the solver cache") and "needs scipy" in without["miss"]
    with_scipy = json.loads(run(_NO_SCIPY.replace('sys.modules["scipy"] = None', "")
                                .replace("assert solver_cache.installed_versions() is None", "")))
    del with_scipy["miss"], without["miss"]
    assert json.dumps(without) == json.dumps(with_scipy)
