"""Fixtures of the interoperability tests: an up-to-date build and engine runs in subprocesses.

Everything that loads an FMU runs in a fresh interpreter (PythonFMU runs the slave code inside the
host process and caches modules by name; ``fmpy.ssp`` and ``fmpy.simulate_fmu`` delete their unzip
directories afterwards), so these tests never share FMU code with the pytest process.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
from interop_common import ROOT, SSP


@pytest.fixture(scope="session")
def built() -> Path:
    """Run ``build_fmus.py`` (incremental) in a subprocess; return the SSP path."""
    proc = subprocess.run([sys.executable, str(ROOT / "build_fmus.py")], cwd=ROOT,
                          capture_output=True, text=True)
    if proc.returncode != 0:
        pytest.fail(f"build_fmus.py failed:\n{proc.stdout}\n{proc.stderr}")
    return SSP
