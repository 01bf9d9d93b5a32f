"""The A/B benchmark of the infrastructure pieces (``benchmarks/infra_ab.py``): every variant
still replaces what it names (a variant that replaced nothing would time the project against
itself), and a variant's process runs the real command."""

from __future__ import annotations

import importlib.util
import subprocess
import sys
from pathlib import Path
from types import ModuleType

import pytest

ROOT = Path(__file__).resolve().parents[2]
BENCH = ROOT / "benchmarks"


def _load(name: str) -> ModuleType:
    """``benchmarks/<name>.py`` as a module (loaded by path)."""
    spec = importlib.util.spec_from_file_location(f"bench_{name}", BENCH / f"{name}.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # dataclasses look their module up
    spec.loader.exec_module(module)
    return module


def _variants() -> list[str]:
    infra_ab, infra_variants = _load("infra_ab"), _load("infra_variants")
    assert {c.variant for c in infra_ab.COMPARISONS} <= set(infra_variants.VARIANTS)
    return sorted(infra_variants.VARIANTS)


@pytest.mark.parametrize("variant", _variants())
def test_every_variant_replaces_what_it_names(variant):
    code = ("import importlib.util as u; "
            "s = u.spec_from_file_location('v', 'benchmarks/infra_variants.py'); "
            "m = u.module_from_spec(s); s.loader.exec_module(m); "
            f"m.VARIANTS[{variant!r}]()")
    proc = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True,
                          text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]


def test_a_variant_process_runs_the_command(tmp_path, build_dir):
    proc = subprocess.run([sys.executable, str(BENCH / "infra_variants.py"), "two-renames",
                           "cosim/run.py", "--scenarios", "I", "--controllers", "augmented",
                           "--t-end", "0.05", "--no-plots", "--out", str(tmp_path / "o")],
                          cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert (tmp_path / "o" / "timeseries" / "I_augmented.csv").is_file()
