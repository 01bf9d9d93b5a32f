"""Session-wide test configuration.

The test process loads PythonFMU units through fmpy and exits normally (no fast exit): the units
register their native finalizer to run before the C++ static destructors
(``hsvl1/fmi_exit.py``), so a regression of PythonFMU 0.7.0's exit-time use-after-free shows as an
abnormal exit status of pytest itself, besides the dedicated checks in
``tests/interop/test_exit_isolation.py``.

The session unpacks SSPs and FMUs into its own cache directory (``HSVL1_UNPACK_CACHE``, inherited
by every subprocess; :mod:`cosim.system.unpack_cache`), so the many damaged archives the fault tests
make never land in the user's cache.
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent


def pytest_configure(config: pytest.Config) -> None:
    """Give the session (and its subprocesses) a private unpack cache, removed at its end."""
    if "HSVL1_UNPACK_CACHE" not in os.environ:
        cache = tempfile.TemporaryDirectory(prefix="hsvl1-test-unpacked-")
        config._hsvl1_unpack_cache = cache  # type: ignore[attr-defined]
        os.environ["HSVL1_UNPACK_CACHE"] = cache.name


def pytest_unconfigure(config: pytest.Config) -> None:
    cache = getattr(config, "_hsvl1_unpack_cache", None)
    if cache is not None:
        os.environ.pop("HSVL1_UNPACK_CACHE", None)
        cache.cleanup()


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
