"""Fixtures of the FMU tests: a fresh build of the six FMUs and the fmpy harness.

The session fixture :func:`built_fmus` runs ``build_fmus.py`` in a subprocess (incremental: a
no-op apart from validation when nothing changed), so the tests never run stale FMUs and never
import a module of a freshly built FMU into a process that built it.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest
from fmpy import extract, read_model_description
from fmu_harness import MODELS, ROOT, Instance, build_fmus


@pytest.fixture(scope="session")
def built_fmus() -> dict[str, Path]:
    """Build (incrementally) and return model name -> FMU path; fail on any build problem."""
    proc = subprocess.run([sys.executable, str(ROOT / "build_fmus.py")], cwd=ROOT,
                          capture_output=True, text=True)
    if proc.returncode != 0:
        pytest.fail(f"build_fmus.py failed:\n{proc.stdout}\n{proc.stderr}")
    paths = {m: build_fmus.UNIT_BY_NAME[m].fmu_path for m in MODELS}
    missing = [m for m, p in paths.items() if not p.exists()]
    assert not missing, f"FMUs not built: {missing}"
    return paths


@pytest.fixture(scope="session")
def extracted(built_fmus: dict[str, Path], tmp_path_factory: pytest.TempPathFactory
              ) -> dict[str, tuple[Path, Any]]:
    """Model name -> (unzip directory, model description); kept for the whole session."""
    out = {}
    for model, fmu in built_fmus.items():
        d = tmp_path_factory.mktemp(f"unzip_{model}")
        extract(str(fmu), str(d))
        out[model] = (d, read_model_description(str(fmu)))
    return out


@pytest.fixture(scope="session")
def trim_point() -> dict[str, float]:
    """Nominal trim of the core vehicle: state outputs and trim inputs by name."""
    from hsvl1.vehicle import Vehicle

    v = Vehicle()
    v.initialize([0.0, 0.0])
    point = dict(zip(Vehicle.output_names(), v.outputs(), strict=True))
    point.update(dict(zip((c.name for c in Vehicle.CALCULATED), v.calculated(), strict=True)))
    return point


@pytest.fixture
def make_instance(extracted: dict[str, tuple[Path, Any]]):
    """Factory ``make_instance(model, name)``; every instance is freed at teardown."""
    made: list[Instance] = []

    def _make(model: str, name: str = "inst") -> Instance:
        unzip, md = extracted[model]
        inst = Instance(unzip, md, name)
        made.append(inst)
        return inst

    yield _make
    for inst in made:
        inst.free()


