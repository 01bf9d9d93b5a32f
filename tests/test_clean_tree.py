"""A fresh checkout stays clean: building the FMUs (twice) and regenerating the cross-check files
modify no tracked file and leave no untracked one (nothing the build does on an unchanged
tree shows in ``git status``)."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _git(*args: str, cwd: Path) -> str:
    proc = subprocess.run(["git", *args], cwd=cwd, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, f"git {' '.join(args)}: {proc.stderr}"
    return proc.stdout


@pytest.mark.slow
def test_build_on_a_fresh_checkout_leaves_git_status_empty(tmp_path):
    if shutil.which("git") is None or not (ROOT / ".git").exists():
        pytest.skip("needs git and a git checkout of the project")
    head = _git("rev-parse", "HEAD", cwd=ROOT).strip()
    clone = tmp_path / "clone"
    _git("clone", "--quiet", "--no-checkout", str(ROOT), str(clone), cwd=tmp_path)
    _git("checkout", "--quiet", head, cwd=clone)
    assert _git("status", "--porcelain", cwd=clone) == ""
    for run in ("first (fresh) build", "second (no-op) build"):
        proc = subprocess.run([sys.executable, "build_fmus.py"], cwd=clone, capture_output=True,
                              text=True, timeout=600)
        assert proc.returncode == 0, f"{run}:\n{proc.stdout}\n{proc.stderr}"
        assert _git("status", "--porcelain", cwd=clone) == "", f"{run} changed the tree"
    assert "built" not in proc.stdout and "updated" not in proc.stdout, proc.stdout
    proc = subprocess.run([sys.executable, "components/make_crosscheck.py"], cwd=clone,
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert _git("status", "--porcelain", cwd=clone) == "", "the cross-check files are not stable"
