"""Fixtures of the master's tests.

- ``dummy_ssp``: six small test FMUs (dummy core blocks behind a generic adapter, built with
  pythonfmu in a subprocess) packed with an SSD into an ``.ssp``; fast and independent of the
  project's models.
- ``real_ssp``: the project's ``build/HypersonicL1.ssp``, built (incrementally) by ``build_fmus.py``
  in a subprocess at the start of the session (never skipped).
"""

from __future__ import annotations

from pathlib import Path

import pytest
from dummy_system import build_dummy_ssp

# No sys.path or PYTHONPATH edits: cosim and hsvl1 are installed (make venv), pytest puts
# this folder on sys.path for the test modules' helpers (dummy_system, mini_blocks), and the dummy
# core blocks are given to the direct engine as files (dummy_system.DUMMY_BLOCKS), which dask
# workers import the same way.
HERE = Path(__file__).resolve().parent
ROOT = HERE.parent.parent

REAL_SSP = ROOT / "build" / "HypersonicL1.ssp"


@pytest.fixture(scope="session")
def dummy_ssp(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Path of the dummy system's ``.ssp``."""
    return build_dummy_ssp(tmp_path_factory.mktemp("dummy_system"))


@pytest.fixture(scope="session")
def real_ssp(build_dir: Path) -> Path:
    """Path of the project's ``build/HypersonicL1.ssp`` (built by the session's ``build_dir``,
    ``tests/conftest.py``)."""
    return REAL_SSP
