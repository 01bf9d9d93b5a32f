"""Clean exits in every Python host and isolated code per FMU.

* Exit status of fresh ``fmpy simulate`` processes, :data:`RUNS` per unit, two at a time, each with
  another heap layout (``PYTHONHASHSEED`` and the length of a padding variable: PythonFMU 0.7.0's
  exit-time use-after-free aborts or not depending on it). No retries; only status 0 passes.
* One Python process loading all six units (two instances of one) with ``FMU2Slave``, freeing them
  (fmpy also ``dlclose``\\ s the libraries) or keeping them loaded, then exiting normally; the
  bundled ``fmi_exit`` must have registered each unit's *own* unpacked binary, once, and the freed
  libraries must still be mapped (the ``RTLD_NODELETE`` pin: deterministic, unlike the abort,
  which Python hosts show rarely, about 1 in 120 ``fmpy simulate`` runs before the fix).
* The six units simulated one after another with ``fmpy.simulate_fmu`` in one process, each equal
  to its cross-check reference, the vehicle on the compiled kernel of its own bundled core; then
  the host's ``import hsvl1`` is still the installed package with its own kernel.
* Two builds of one unit with different behaviour in one process, each keeping its own code.
* ``fmi_exit`` failure paths (no resources, not Linux, binary not loaded, no finalizer export).

C hosts (fmusim, fmuCheck) are checked by hand, see docs/hosts.md, "C hosts".
"""

from __future__ import annotations

import concurrent.futures as cf
import csv
import ctypes
import json
import math
import os
import subprocess
import sys
import types
from pathlib import Path

import pytest
from interop_common import FMU_DIR, HERE, MODELS, ROOT

FMPY = Path(sys.executable).with_name("fmpy")
HOST = HERE / "exit_isolation_host.py"
#: Fresh ``fmpy simulate`` processes per unit (at least 20).
RUNS = 20


def _env(i: int) -> dict[str, str]:
    """Environment of run ``i``: another hash seed and environment size, i.e. heap layout."""
    return dict(os.environ, PYTHONHASHSEED=str(i), HSVL1_HEAP_PAD="x" * (17 * i))


def _fmpy_run(model: str, i: int, tmp: Path) -> tuple[int, str, Path]:
    out = tmp / f"{model}_{i}.csv"
    cmd = [str(FMPY), "simulate", str(FMU_DIR / f"{model}.fmu"), "--stop-time", "0.2",
           "--output-interval", "0.01", "--output-file", str(out)]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=120, env=_env(i))
    return proc.returncode, proc.stderr, out


@pytest.mark.parametrize("model", MODELS)
def test_fmpy_cli_exits_cleanly_every_time(built, model, tmp_path):
    """RUNS fresh fmpy CLI processes per unit: every one exits 0 with its complete result."""
    with cf.ThreadPoolExecutor(2) as pool:
        runs = list(pool.map(lambda i: _fmpy_run(model, i, tmp_path), range(RUNS)))
    bad = [(i, rc, err.strip()[-200:]) for i, (rc, err, _) in enumerate(runs) if rc != 0]
    assert not bad, f"{model}: {len(bad)} of {RUNS} fmpy processes exited abnormally: {bad[:3]}"
    for _, _, out in runs:
        with out.open() as f:
            rows = list(csv.reader(f))
        assert len(rows) == 1 + 21 and all(math.isfinite(float(x)) for r in rows[1:] for x in r)


def _host(*args: str, i: int = 0) -> dict:
    proc = subprocess.run([sys.executable, str(HOST), *args], capture_output=True, text=True,
                          timeout=300, env=_env(i), cwd=ROOT)
    assert proc.returncode == 0, (f"{args[0]}: exit {proc.returncode}\n{proc.stdout[-2000:]}\n"
                                  f"{proc.stderr[-3000:]}")
    return json.loads(proc.stdout.strip().splitlines()[-1])


@pytest.mark.parametrize("mode", ["free", "keep"])
def test_python_host_with_all_six_units_exits_normally(built, mode):
    """Every unit (two instances of L1Pitch) in one process, freed or still loaded at exit: exit
    0, and each unit pinned its own unpacked binary exactly once (not the first unit's)."""
    with cf.ThreadPoolExecutor(2) as pool:
        results = list(pool.map(lambda i: _host("all-six", str(FMU_DIR), mode, i=i), range(4)))
    for res in results:
        assert res["instances"] == len(MODELS) + 1
        regs = res["registered"]
        assert sorted(Path(r).name for r in regs) == sorted(f"{m}.so" for m in MODELS)
        assert all(Path(r).parent.parent.parent.name == Path(r).stem for r in regs), regs
        if mode == "free":  # pinned: fmpy's dlclose after fmi2FreeInstance did not unmap them
            assert res["mapped_after_free"] == regs, res


def test_six_units_one_after_another_keep_their_own_code(built):
    """simulate_fmu of the six in one process: each equals its reference, the vehicle runs the
    compiled kernel of its own bundled core, and the host's hsvl1 stays the installed one."""
    res = _host("sequence", str(FMU_DIR))
    assert res["deviation"] == {m: 0.0 for m in MODELS}, res["deviation"]
    stamps = json.loads((ROOT / "build" / "fmu_stamps.json").read_text())
    vehicle_pkg = stamps["HypersonicVehicle"]["package"]
    # HSVL1_PURE_PYTHON=1 (inherited by the host) selects the reference in every copy of the core
    kernel = "python" if os.environ.get("HSVL1_PURE_PYTHON", "") not in ("", "0") else "compiled"
    assert res["kernels"][f"{vehicle_pkg}.model"] == kernel, res["kernels"]
    assert f"{vehicle_pkg}._rk4_kernel" in res["kernel_modules"]
    installed = ROOT / "components" / "hsvl1"
    assert Path(res["hsvl1_file"]).parent == installed
    assert res["hsvl1_kernel"] == kernel
    assert Path(res["hsvl1_kernel_file"]).parent == installed, res["hsvl1_kernel_file"]
    packages = {stamps[m]["package"] for m in MODELS}  # (the build may hold more units)
    assert len(packages) == len(MODELS) and not any(p == "hsvl1" for p in packages)


def _project_copy(dst: Path) -> Path:
    """A copy of the build inputs (``build_fmus.py`` and ``components/``) to build variants in."""
    import shutil

    shutil.copy2(ROOT / "build_fmus.py", dst / "build_fmus.py")
    shutil.copytree(ROOT / "components", dst / "components",
                    ignore=shutil.ignore_patterns("__pycache__", "*.csv"))
    (dst / "results").mkdir()
    return dst


def _build(root: Path, *args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, str(root / "build_fmus.py"), "--no-ssp", *args],
                          cwd=root, capture_output=True, text=True, timeout=300)


def test_two_builds_of_one_unit_in_one_process(built, tmp_path):
    """A second ReferenceGenerator built from a modified core (+1 on every output) runs its own
    code next to the shipped one in one process: before, after and side by side."""
    root = _project_copy(tmp_path)
    ref = root / "components" / "hsvl1" / "reference.py"
    ref.write_text(ref.read_text() + "\n\n_outputs = ReferenceGenerator.outputs\n"
                   "ReferenceGenerator.outputs = lambda self: [y + 1.0 for y in _outputs(self)]\n")
    proc = _build(root, "--only", "ReferenceGenerator")
    assert proc.returncode == 0, proc.stdout + proc.stderr
    res = _host("two-builds", str(FMU_DIR / "ReferenceGenerator.fmu"),
                str(root / "build" / "fmus" / "ReferenceGenerator.fmu"))
    a, b, a2 = res["first"]["A"], res["first"]["B"], res["first"]["A2"]
    assert a == a2 and [y + 1.0 for y in a] == b, res
    assert res["side_by_side"]["A"] == a and res["side_by_side"]["B"] == b, res


def test_make_fmus_rebuilds_missing_truncated_or_stale_fmu(tmp_path):
    """build_fmus.py reuses a verified FMU and rebuilds a truncated, altered or missing one."""
    root = _project_copy(tmp_path)
    fmu = root / "build" / "fmus" / "ReferenceGenerator.fmu"
    assert _build(root, "--only", "ReferenceGenerator").returncode == 0
    again = _build(root, "--only", "ReferenceGenerator")
    assert again.returncode == 0 and "skipped  ReferenceGenerator" in again.stdout, again.stdout
    for damage, reason in ((lambda: fmu.write_bytes(fmu.read_bytes()[: fmu.stat().st_size // 2]),
                            "corrupt archive"),
                           (lambda: fmu.write_bytes(fmu.read_bytes() + b"\0"),
                            "archive differs from the one built"),
                           (fmu.unlink, "missing")):
        damage()
        proc = _build(root, "--only", "ReferenceGenerator")
        assert proc.returncode == 0, proc.stdout + proc.stderr
        assert "built    ReferenceGenerator" in proc.stdout and reason in proc.stdout, proc.stdout
        stamp = json.loads((root / "build" / "fmu_stamps.json").read_text())["ReferenceGenerator"]
        assert _sha256(fmu) == stamp["fmu_sha256"]


def test_build_refuses_an_absolute_core_import(tmp_path):
    """A core module importing ``hsvl1`` absolutely would reach the host's package: refused."""
    root = _project_copy(tmp_path)
    block = root / "components" / "hsvl1" / "block.py"
    block.write_text(block.read_text() + "\nfrom hsvl1 import parameters  # leak\n")
    proc = _build(root, "--only", "ReferenceGenerator")
    assert proc.returncode == 1
    assert "imports hsvl1 absolutely at hsvl1/block.py:" in proc.stderr, proc.stderr
    assert not (root / "build" / "fmus" / "ReferenceGenerator.fmu").exists()


def _sha256(path: Path) -> str:
    import hashlib

    return hashlib.sha256(path.read_bytes()).hexdigest()


# -- fmi_exit failure paths (nothing is registered in the test process) ---------------------------
def test_fmi_exit_does_nothing_without_resources_or_off_linux(monkeypatch, tmp_path):
    from hsvl1 import fmi_exit

    before = fmi_exit.registered_binaries()  # the session's test FMUs may have registered some
    assert fmi_exit.register_clean_exit(None, "L1Pitch") is None
    monkeypatch.setattr(fmi_exit.sys, "platform", "win32")
    assert fmi_exit.register_clean_exit(str(tmp_path), "L1Pitch") is None
    assert fmi_exit.registered_binaries() == before


def test_fmi_exit_refuses_a_binary_the_host_has_not_loaded(tmp_path):
    from hsvl1 import fmi_exit

    before = fmi_exit.registered_binaries()
    (tmp_path / "resources").mkdir()
    reason = fmi_exit.register_clean_exit(str(tmp_path / "resources"), "L1Pitch")
    assert reason is not None and "L1Pitch.so is not loaded from" in reason
    assert fmi_exit.registered_binaries() == before


def test_fmi_exit_refuses_a_loaded_library_without_the_finalizer(tmp_path):
    """A loaded library that is not a PythonFMU binary (here: ctypes' own extension, linked as
    ``<Model>.so``) has no ``finalizePythonInterpreter``: nothing is registered."""
    import _ctypes

    from hsvl1 import fmi_exit

    (tmp_path / "resources").mkdir()
    binaries = tmp_path / "binaries" / "linux64"
    binaries.mkdir(parents=True)
    (binaries / "Fake.so").symlink_to(_ctypes.__file__)
    ctypes.CDLL(_ctypes.__file__)  # loaded already; make sure
    before = fmi_exit.registered_binaries()
    reason = fmi_exit.register_clean_exit(str(tmp_path / "resources"), "Fake")
    assert reason is not None and "exports no finalizePythonInterpreter" in reason, reason
    assert fmi_exit.registered_binaries() == before


def test_stale_reason_names_what_is_wrong(monkeypatch, tmp_path):
    """Every reason of build_fmus.stale_reason, on hand-made archives (no build needed)."""
    import zipfile

    import build_fmus

    monkeypatch.setattr(build_fmus, "FMU_DIR", tmp_path)
    unit = build_fmus.UNIT_BY_NAME["ReferenceGenerator"]
    digest = "ab" * 32
    package, module = build_fmus.bundle_names(unit, digest)
    assert (package, module) == ("hsvl1_" + "ab" * 6, "hsvl1_slave_reference_generator_" + "ab" * 6)
    members = {"modelDescription.xml": "<x/>", "binaries/linux64/ReferenceGenerator.so": "",
               f"resources/{module}.py": "", f"resources/{package}/__init__.py": "",
               "resources/slavemodule.txt": module + "\nReferenceGenerator\n"}

    def write(**changes):
        with zipfile.ZipFile(unit.fmu_path, "w") as z:
            for name, text in {**members, **changes}.items():
                if text is not None:
                    z.writestr(name, text)
        return {"source": digest, "fmu_sha256": _sha256(unit.fmu_path)}

    assert build_fmus.stale_reason(unit, digest, None) == "missing"
    stamp = write()
    assert build_fmus.stale_reason(unit, digest, stamp) is None
    assert build_fmus.stale_reason(unit, digest, "old-format hash") == "no build stamp"
    assert build_fmus.stale_reason(unit, "cd" * 32, stamp) == "sources changed"
    stamp = write(**{f"resources/{package}/__init__.py": None})
    assert build_fmus.stale_reason(unit, digest, stamp) == \
        f"incomplete archive: no resources/{package}/__init__.py"
    stamp = write(**{"resources/slavemodule.txt": "hsvl1_slave_reference_generator\n"})
    assert build_fmus.stale_reason(unit, digest, stamp) == \
        f"slave module is hsvl1_slave_reference_generator, expected {module}"
    stamp = write(**{"modelDescription.xml": "<fmiModelDescription/>"})
    data = unit.fmu_path.read_bytes()  # flip one byte of a stored member: its CRC no longer matches
    unit.fmu_path.write_bytes(data.replace(b"<fmiModelDescription/>", b"<fmiModelDescriptioN/>"))
    assert build_fmus.stale_reason(unit, digest, stamp) == \
        "corrupt archive: member modelDescription.xml fails its CRC check"
    unit.fmu_path.write_bytes(b"PK\x03\x04 not a zip")
    assert build_fmus.stale_reason(unit, digest, stamp).startswith("corrupt archive: ")


def test_fmi_exit_refuses_without_dlopen_flags_or_cxa_atexit(monkeypatch, tmp_path):
    """A C library without RTLD_NODELETE, or (checked after pinning) without ``__cxa_atexit``."""
    import _ctypes

    from hsvl1 import fmi_exit

    before = fmi_exit.registered_binaries()
    monkeypatch.delattr(fmi_exit.os, "RTLD_NODELETE")
    reason = fmi_exit.register_clean_exit(str(tmp_path / "resources"), "L1Pitch")
    assert reason is not None and "no RTLD_NODELETE" in reason
    monkeypatch.undo()

    real_cdll = ctypes.CDLL

    def no_atexit(name, mode=0):
        """The pinned library gets a fake finalizer; the C library (name None) lacks
        __cxa_atexit."""
        if name is None:
            return types.SimpleNamespace()
        real_cdll(name, mode=mode)
        return types.SimpleNamespace(finalizePythonInterpreter=object())

    (tmp_path / "resources").mkdir()
    binaries = tmp_path / "binaries" / "linux64"
    binaries.mkdir(parents=True)
    (binaries / "Fake.so").symlink_to(_ctypes.__file__)
    monkeypatch.setattr(fmi_exit.ctypes, "CDLL", no_atexit)
    reason = fmi_exit.register_clean_exit(str(tmp_path / "resources"), "Fake")
    assert reason is not None and "no __cxa_atexit" in reason, reason
    assert fmi_exit.registered_binaries() == before
