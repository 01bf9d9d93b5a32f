"""The units need numpy and nothing else at run time (docs/hosts.md, "What a host needs"): in fmpy
hosts without scipy every unit and the SSP run with their defaults and give the project venv's
results bit for bit, because the solver cache answers every design, discretization and trim
without importing scipy (hsvl1/solver_cache.py).

The hosts are cached environments of :mod:`host_envs` holding only numpy (the venv's version) and
fmpy: ``noscipy`` (CPython 3.11, the FMUs' build Python) and, as slow tests, ``noscipy-py312`` and
``noscipy-py313`` (the 3.11-built FMUs in other CPythons, with the kernels the build compiled for
them), when the machine has those interpreters. :mod:`host_fmpy_driver` runs each unit over 2 s
with every default, replays each unit's cross-check input file, and runs the SSP over 2 s.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
from host_envs import HostEnvError, ensure_env, env_python, host_environment
from interop_common import HERE, ROOT

from unitdecl import discover_units

T_END = 2.0
MODELS = sorted(u.model for u in discover_units(ROOT / "components"))


def _drive(python: str, out: Path, ssp: Path) -> dict:
    proc = subprocess.run([python, str(HERE / "host_fmpy_driver.py"), str(out),
                           str(ROOT / "build" / "fmus"), str(ssp), str(T_END)],
                          capture_output=True, text=True, timeout=600, env=host_environment())
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-4000:]
    return json.loads(out.read_text())


@pytest.fixture(scope="module")
def venv_run(built, tmp_path_factory) -> dict:
    """The same driver in the project's venv (which has scipy)."""
    return _drive(sys.executable, tmp_path_factory.mktemp("venv") / "run.json", built)


def _host_run(name: str, built: Path, tmp: Path) -> dict:
    if env_python(name) is None:
        pytest.skip(f"{name}: this machine has no such interpreter")
    try:
        bin_dir = ensure_env(name)
    except HostEnvError as exc:
        pytest.fail(f"host environment {name!r}: {exc}")
    return _drive(str(bin_dir / "python"), tmp / "run.json", built)


def _check_equal(got: dict, want: dict) -> None:
    assert got["scipy"] == {"importable": False, "imported": False}
    assert sorted(got["units"]) == MODELS
    for model in MODELS:
        for run in want["units"][model]:
            a, b = got["units"][model][run], want["units"][model][run]
            assert a[-1][0] == pytest.approx(b[-1][0]) and len(a) == len(b), (model, run)
            # JSON keeps floats exactly: compare as text so that -0.0 and 0.0 differ
            assert json.dumps(a) == json.dumps(b), (model, run)
    assert json.dumps(got["ssp"], sort_keys=True) == json.dumps(want["ssp"], sort_keys=True)


def test_venv_run_imports_no_scipy_either(venv_run):
    """In the venv scipy is importable, and still nothing imports it (the cache answers)."""
    assert venv_run["scipy"] == {"importable": True, "imported": False}
    assert all(rows["default"][-1][0] == pytest.approx(T_END)
               for rows in venv_run["units"].values())


def test_units_and_ssp_run_without_scipy(built, venv_run, tmp_path):
    got = _host_run("noscipy", built, tmp_path)
    assert got["python"][:2] == list(sys.version_info[:2])
    _check_equal(got, venv_run)
    # a trim the cache does not hold needs scipy: one sentence at fmi2ExitInitializationMode
    assert venv_run["miss"]["outcome"] == "ran"
    assert got["miss"]["outcome"] == "FMICallException"
    errors = [text for status, text in got["miss"]["messages"] if status == 3]  # fmi2Error
    assert len(errors) == 1, got["miss"]
    assert errors[0].startswith("HypersonicVehicle: The trim at V=7000.0 ft/s, h=85000.0 ft, "
                                "gamma=0.0 rad for these parameters is not in the solver cache")
    assert "needs scipy>=1.11, which CPython 3.11" in errors[0]
    assert errors[0].endswith("cannot import (No module named 'scipy').")


@pytest.mark.slow
@pytest.mark.parametrize("name", ["noscipy-py312", "noscipy-py313"])
def test_fmus_built_with_311_run_in_other_pythons(built, venv_run, tmp_path, name):
    """The FMUs built here (CPython 3.11) load in a 3.12 / 3.13 host, without scipy, and give the
    same results bit for bit (the kernels for those Pythons are the Python reference, bit for bit:
    tests/fmu/test_fmu_kernels_other_pythons.py)."""
    got = _host_run(name, built, tmp_path)
    assert got["python"][:2] == [3, int(name[-2:])]
    _check_equal(got, venv_run)
