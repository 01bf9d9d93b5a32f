"""Session-wide test configuration.

The test process loads PythonFMU units through fmpy and exits normally (no fast exit): the units
register their native finalizer to run before the C++ static destructors
(``hsvl1/fmi_exit.py``), so a regression of PythonFMU 0.7.0's exit-time use-after-free shows as an
abnormal exit status of pytest itself, besides the dedicated checks in
``tests/interop/test_exit_isolation.py``.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="session")
def build_dir() -> Path:
    """``build/`` with the project's systems (``HypersonicL1.ssp``, ``HypersonicL1Delay.ssp``),
    (re)built by ``build_fmus.py`` in a subprocess (incremental, about a second when nothing
    changed), so that the FMUs never lag behind the core code the direct engine runs."""
    proc = subprocess.run([sys.executable, str(ROOT / "build_fmus.py")], cwd=ROOT,
                          capture_output=True, text=True)
    build = ROOT / "build"
    if proc.returncode != 0 or not (build / "HypersonicL1Delay.ssp").exists():
        pytest.fail(f"build_fmus.py failed:\n{proc.stdout[-3000:]}\n{proc.stderr[-3000:]}")
    return build


@pytest.fixture
def run_cli():
    """Run ``python cosim/run.py ARGS`` from the repository root; returns the CompletedProcess."""
    def _run(*args: str, timeout: float = 300) -> subprocess.CompletedProcess:
        return subprocess.run([sys.executable, str(ROOT / "cosim" / "run.py"), *args], cwd=ROOT,
                              capture_output=True, text=True, timeout=timeout)
    return _run
