"""Fixtures of the fault-injection tests (``tests/faults/harness.py`` has the checks).

- ``real_ssp``: the project's ``build/HypersonicL1.ssp``, (re)built by ``build_fmus.py``.
- ``faulty``: a copy of it whose ``L1Pitch`` fails at t = 0.5 s (:func:`harness.faulty_ssp`).
- ``previous``: an output directory holding an earlier batch (scenarios II, III, 2 s, figures)
  plus files of other commands (``performance.md``, ``design.md``); :func:`seed_out` copies it.
"""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import pytest

HERE = Path(__file__).resolve().parent

from harness import (  # noqa: E402
    KEPT,
    ROOT,
    assert_clean_exit,
    check_output_dir,
    faulty_ssp,
    run_cli,
)


@pytest.fixture(scope="session")
def real_ssp() -> Path:
    """``build/HypersonicL1.ssp``, built incrementally (about a second when up to date)."""
    proc = subprocess.run([sys.executable, str(ROOT / "build_fmus.py")], cwd=ROOT,
                          capture_output=True, text=True)
    ssp = ROOT / "build" / "HypersonicL1.ssp"
    if proc.returncode != 0 or not ssp.exists():
        pytest.fail(f"build_fmus.py failed:\n{proc.stdout[-3000:]}\n{proc.stderr[-3000:]}")
    return ssp


@pytest.fixture(scope="session")
def faulty(real_ssp: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The SSP with an ``L1Pitch`` that fails at t = 0.5 s."""
    return faulty_ssp(real_ssp, tmp_path_factory.mktemp("faulty") / "faulty.ssp", 0.5)


@pytest.fixture(scope="session")
def previous(real_ssp: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """An output directory of an earlier batch (II and III, 2 s, with figures) plus the files of
    other commands (:data:`KEPT`)."""
    base = tmp_path_factory.mktemp("previous")
    out = base / "res"
    proc = run_cli(["--ssp", real_ssp, "--scenarios", "II,III", "--t-end", "2", "--out", out,
                    "--workers", "2"], base / "tmp")
    assert_clean_exit(proc, 0, tmpdir=base / "tmp")
    for name, text in KEPT.items():
        (out / name).write_text(text)
    state = check_output_dir(out)
    assert set(state.runs) == {"II_baseline", "II_augmented", "III_baseline", "III_augmented"}
    return out


@pytest.fixture
def seeded(previous: Path, tmp_path: Path) -> Path:
    """A fresh copy of the ``previous`` output directory, ``tmp_path/res``."""
    out = tmp_path / "res"
    shutil.copytree(previous, out)
    return out
