"""The compiled kernels inside the FMUs (hsvl1/kernels.py, build_fmus.py ``bundle_kernels``).

Each FMU bundles only the kernels its unit's block runs (``Block.KERNELS``), for the running
interpreter and for every other CPython >= 3.11 the build machine has; an FMU whose kernel is
missing for the host's Python logs one warning through the FMI logger naming it, and runs its
pure-Python reference: the same outputs bit for bit.
"""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
import sysconfig
import zipfile
from pathlib import Path

import pytest
from fmu_harness import MODELS, ROOT, build_fmus

FMI_WARNING = 1
ALL_KERNELS = {"_rk4_kernel", "_processes_kernel", "_baseline_kernel", "_l1_kernel",
               "_reference_kernel", "_delay_kernel"}
SUFFIX = sysconfig.get_config_var("EXT_SUFFIX")


def bundled(fmu: Path) -> dict[str, set[str]]:
    """Compiled module -> the extension suffixes it is bundled with."""
    out: dict[str, set[str]] = {}
    with zipfile.ZipFile(fmu) as z:
        for name in z.namelist():
            m = re.match(r"resources/hsvl1_[0-9a-f]+/(_[a-z0-9_]+)(\..*\.so)$", name)
            if m:
                out.setdefault(m.group(1), set()).add(m.group(2))
    return out


@pytest.fixture(scope="module")
def other_suffixes() -> set[str]:
    return {c["suffix"] for c in build_fmus.interpreters()}


@pytest.mark.parametrize("model", MODELS)
def test_each_fmu_bundles_only_its_kernels_for_every_python(built_fmus, other_suffixes, model):
    needed = build_fmus.UNIT_BY_NAME[model].block_class().KERNELS
    assert needed and set(needed) <= ALL_KERNELS
    found = bundled(built_fmus[model])
    assert set(found) == set(needed), model
    for name in needed:
        assert found[name] == {SUFFIX} | other_suffixes, (model, name)


# run from the repository root with the harness's folder on PYTHONPATH, as pytest's pythonpath
_HOST = """
import json
from pathlib import Path
from fmpy import read_model_description
from fmu_harness import Instance
inst = Instance(Path({unzip!r}), read_model_description({md!r}))
inst.initialize()
rows = [inst.step(k, [0.001 * (k % 7), 0.002, 7702.0808 + k, 85000.0 - 3 * k, 0.2 + 0.02 * k])
        for k in range(60)]
print(json.dumps({{"messages": inst.messages, "rows": [[repr(v) for v in r] for r in rows]}}))
inst.free()
"""


def host_run(unzip: Path, md: Path) -> dict:
    """The L1Pitch FMU unzipped at ``unzip``, stepped in a fresh host process (modules are cached
    by name: the FMU with and without its kernel share the package's name)."""
    code = _HOST.format(unzip=str(unzip), md=str(md))
    env = {k: v for k, v in os.environ.items() if k != "HSVL1_PURE_PYTHON"}  # kernels on
    env = {**env, "PYTHONPATH": str(ROOT / "tests" / "fmu")}
    proc = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True,
                          text=True, timeout=300, env=env)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return json.loads(proc.stdout.strip().splitlines()[-1])


def test_a_missing_kernel_is_said_once_and_the_reference_gives_the_same_outputs(built_fmus,
                                                                                 tmp_path):
    fmu = built_fmus["L1Pitch"]
    with_kernel, without = tmp_path / "with", tmp_path / "without"
    with zipfile.ZipFile(fmu) as z:
        z.extractall(with_kernel)
        z.extractall(without)
    removed = [p for p in without.rglob(f"_l1_kernel{SUFFIX}")]
    assert len(removed) == 1
    removed[0].unlink()
    fast, slow = host_run(with_kernel, fmu), host_run(without, fmu)
    warn = [m[2] for m in slow["messages"] if m[0] == FMI_WARNING and "kernel" in m[2]]
    assert len(warn) == 1 and "_l1_kernel" in warn[0] and "pure-Python reference" in warn[0]
    assert not [m for m in fast["messages"] if m[0] == FMI_WARNING and "kernel" in m[2]]
    assert fast["rows"] == slow["rows"]
