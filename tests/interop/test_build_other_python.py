"""The project builds and runs in a CPython 3.13 environment (``requires-python`` is
``>=3.11,<3.14``): a copy of this checkout's files (tracked and new, not ignored), ``make fmus
PYTHON_BOOT=python3.13`` there (a fresh ``.venv`` installed from the package index, the kernels
compiled, the FMUs built and validated, the SSPs packed), then one scenario through the project's
master in that environment. Slow (the installation alone takes minutes); skipped without a
``python3.13`` on this machine.
"""

from __future__ import annotations

import csv
import shutil
import subprocess
from pathlib import Path

import pytest
from host_envs import find_python, host_environment
from interop_common import ROOT


def _copy_checkout(dest: Path) -> None:
    files = subprocess.run(["git", "ls-files", "-z", "--cached", "--others", "--exclude-standard"],
                           cwd=ROOT, capture_output=True, check=True).stdout.split(b"\0")
    for name in filter(None, files):
        src = ROOT / name.decode()
        if src.is_file():
            target = dest / name.decode()
            target.parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(src, target)


@pytest.mark.parametrize("version", ["3.12", "3.13"])
def test_make_venv_finds_the_interpreter_by_name(tmp_path, version):
    """``make venv PYTHON_BOOT=python3.X`` makes the venv with that CPython (dry run: the command
    it would run), and a name that is no interpreter is refused with one line."""
    python = find_python(version)
    if python is None:
        pytest.skip(f"no python{version} on this machine")
    venv = tmp_path / "venv"
    dry = subprocess.run(["make", "-n", "venv", f"PYTHON_BOOT=python{version}", f"VENV={venv}"],
                         cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert dry.returncode == 0, dry.stderr
    made_with = [line.split(" -m venv ")[0].split("|| ")[-1] for line in dry.stdout.splitlines()
                 if " -m venv " in line]
    assert len(made_with) == 1
    out = subprocess.run([made_with[0].strip(), "-c", "import sys; print(sys.version_info[:2])"],
                         capture_output=True, text=True, timeout=60)
    assert out.stdout.strip() == f"(3, {version.split('.')[1]})"
    bad = subprocess.run(["make", "venv", "PYTHON_BOOT=python3.99", f"VENV={venv}"], cwd=ROOT,
                         capture_output=True, text=True, timeout=120)
    assert bad.returncode != 0 and "make venv: no Python 'python3.99'" in bad.stderr
    assert not venv.exists()


@pytest.mark.slow
def test_make_fmus_and_one_scenario_in_python313(tmp_path):
    python = find_python("3.13")
    if python is None:
        pytest.skip("no python3.13 on this machine")
    tree = tmp_path / "checkout"
    _copy_checkout(tree)
    env = host_environment()
    env.pop("HSVL1_CHECKOUT", None)
    # by name, as a user types it (the Makefile finds a pyenv version a shim does not select)
    make = subprocess.run(["make", "fmus", "PYTHON_BOOT=python3.13"], cwd=tree, env=env,
                          capture_output=True, text=True, timeout=3600)
    assert make.returncode == 0, make.stdout[-3000:] + make.stderr[-3000:]
    venv_python = tree / ".venv" / "bin" / "python"
    version = subprocess.run([str(venv_python), "-c", "import sys; print(sys.version_info[:2])"],
                             capture_output=True, text=True, check=True).stdout.strip()
    assert version == "(3, 13)"
    for model in ("HypersonicVehicle", "L1Pitch"):
        assert (tree / "build" / "fmus" / f"{model}.fmu").is_file()
    assert (tree / "build" / "HypersonicL1.ssp").is_file()
    out = tmp_path / "run"
    run = subprocess.run([str(venv_python), "cosim/run.py", "--scenarios", "I", "--controllers",
                          "augmented", "--t-end", "5", "--no-plots", "--out", str(out)],
                         cwd=tree, env=env, capture_output=True, text=True, timeout=1200)
    assert run.returncode == 0, run.stdout[-3000:] + run.stderr[-3000:]
    with (out / "metrics.csv").open(newline="") as f:
        rows = list(csv.DictReader(f))
    tracking = [r for r in rows if r["variable"] in ("V", "gamma")]
    assert tracking and all(r["status"] == "ok" for r in tracking), rows
    series = out / "timeseries" / "I_augmented.csv"
    with series.open(newline="") as f:
        assert sum(1 for _ in f) == 503  # header, units row, t = 0 .. 5 s every 0.01 s
