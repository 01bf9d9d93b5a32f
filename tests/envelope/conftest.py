"""Fixtures of the envelope tests: the project's systems, (re)built by ``build_fmus.py``."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent.parent


@pytest.fixture(scope="session")
def build_dir() -> Path:
    """``build/`` with ``HypersonicL1.ssp`` and ``HypersonicL1Delay.ssp`` up to date."""
    proc = subprocess.run([sys.executable, str(ROOT / "build_fmus.py")], cwd=ROOT,
                          capture_output=True, text=True)
    build = ROOT / "build"
    if proc.returncode != 0 or not (build / "HypersonicL1Delay.ssp").exists():
        pytest.fail(f"build_fmus.py failed:\n{proc.stdout[-3000:]}\n{proc.stderr[-3000:]}")
    return build


@pytest.fixture
def run_envelope_cli():
    """Run ``python cosim/run.py ARGS`` from the repository root; returns the CompletedProcess."""
    def _run(*args: str, timeout: float = 120) -> subprocess.CompletedProcess:
        return subprocess.run([sys.executable, str(ROOT / "cosim" / "run.py"), *args], cwd=ROOT,
                              capture_output=True, text=True, timeout=timeout)
    return _run
