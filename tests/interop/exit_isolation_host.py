"""Host-process driver of ``test_exit_isolation.py``: one scenario per call, in a fresh interpreter.

Usage::

    python exit_isolation_host.py all-six FMU_DIR {free,keep}
    python exit_isolation_host.py sequence FMU_DIR
    python exit_isolation_host.py two-builds FMU_A FMU_B

``all-six``
    Loads all six units with ``fmpy.fmi2.FMU2Slave`` into one process (two instances of
    ``L1Pitch``), initializes and steps them, then either frees every instance (``free``: fmpy then
    also ``dlclose``\\ s each library) or leaves them loaded (``keep``), and exits normally. Prints
    a JSON line with the binaries each unit's bundled ``fmi_exit`` registered and, after ``free``,
    those of them still mapped (all, if the ``RTLD_NODELETE`` pin works).
``sequence``
    ``fmpy.simulate_fmu`` of the six units one after another (inputs from the cross-check files,
    1 s); prints, per unit, the largest relative deviation from its cross-check reference and the
    vehicle kernel each bundled core runs; then imports the installed ``hsvl1`` and reports where
    it (and its compiled kernel) came from.
``two-builds``
    Simulates build A, then build B, then A again (1 s each), and steps one instance of each side
    by side; prints their first outputs.

Every scenario ends with a normal interpreter exit (``sys.exit``), so the exit status seen by the
test is the process's real one.
"""

from __future__ import annotations

import json
import shutil
import sys
import tempfile
from pathlib import Path

import numpy as np
from fmpy import extract, read_model_description, simulate_fmu
from fmpy.fmi2 import FMU2Slave
from fmpy.util import read_csv

from unitdecl import discover_units

ROOT = Path(__file__).resolve().parents[2]
MODELS = tuple(u.model for u in discover_units(ROOT / "components"))


def _bundled(prefix_module: str) -> dict[str, object]:
    """Loaded modules whose name is ``hsvl1_<hash>.<prefix_module>`` (one per bundled core)."""
    return {k: v for k, v in sys.modules.items()
            if k.startswith("hsvl1_") and k.endswith("." + prefix_module)}


def _instance(fmu: Path, name: str, unzip: Path) -> FMU2Slave:
    md = read_model_description(str(fmu))
    slave = FMU2Slave(guid=md.guid, unzipDirectory=str(unzip),
                      modelIdentifier=md.coSimulation.modelIdentifier, instanceName=name)
    slave.instantiate(loggingOn=True)
    slave.setupExperiment(startTime=0.0)
    slave.enterInitializationMode()
    slave.exitInitializationMode()
    for k in range(5):
        slave.doStep(k * 0.01, 0.01)
    return slave


def all_six(fmu_dir: Path, mode: str) -> int:
    tmp = Path(tempfile.mkdtemp(prefix="h1_all_six_"))
    slaves = []
    for model in MODELS:
        unzip = tmp / model
        extract(str(fmu_dir / f"{model}.fmu"), str(unzip))
        slaves.append(_instance(fmu_dir / f"{model}.fmu", model, unzip))
        if model == "L1Pitch":
            slaves.append(_instance(fmu_dir / f"{model}.fmu", model + "_2", unzip))
    registered = sorted(b for m in _bundled("fmi_exit").values() for b in m.registered_binaries())
    mapped = None
    if mode == "free":
        for s in slaves:
            s.terminate()
            s.freeInstance()  # fmpy also dlclose()s the library here
        mapped = sorted({line.split(None, 5)[5].strip() for line in open("/proc/self/maps")
                         if line.rstrip().endswith(".so") and len(line.split(None, 5)) == 6}
                        & set(registered))
        shutil.rmtree(tmp)
    print(json.dumps({"registered": registered, "instances": len(slaves),
                      "mapped_after_free": mapped}))
    return 0


def _inputs(model: str):
    path = ROOT / "components" / model / f"{model}_in.csv"
    return read_csv(str(path)) if path.exists() else None


def _deviation(result, model: str) -> float:
    ref = read_csv(str(ROOT / "components" / model / f"{model}_ref.csv"))
    n = len(result)
    worst = 0.0
    for name in ref.dtype.names[1:]:
        want = ref[name]
        size = float(np.max(want) - np.min(want)) + 1.0
        worst = max(worst, float(np.max(np.abs(result[name] - want[:n]))) / size)
    return worst


def sequence(fmu_dir: Path) -> int:
    out: dict[str, object] = {"deviation": {}}
    for model in MODELS:
        res = simulate_fmu(str(fmu_dir / f"{model}.fmu"), stop_time=1.0, output_interval=0.01,
                           input=_inputs(model))
        out["deviation"][model] = _deviation(res, model)
    out["kernels"] = {k: getattr(v, "KERNEL", None) for k, v in _bundled("model").items()}
    out["kernel_modules"] = sorted(k for k in sys.modules if k.endswith("._rk4_kernel"))
    import hsvl1.fmi_adapter  # noqa: F401  (the host's own package must still import)
    import hsvl1.model

    out["hsvl1_file"] = hsvl1.__file__
    out["hsvl1_kernel"] = hsvl1.model.KERNEL
    out["hsvl1_kernel_file"] = getattr(sys.modules.get("hsvl1._rk4_kernel"), "__file__", None)
    print(json.dumps(out))
    return 0


def two_builds(fmu_a: Path, fmu_b: Path) -> int:
    first = {}
    for tag, fmu in (("A", fmu_a), ("B", fmu_b), ("A2", fmu_a)):
        res = simulate_fmu(str(fmu), stop_time=1.0, output_interval=0.01)
        first[tag] = [float(res[n][0]) for n in res.dtype.names[1:]]
    tmp = Path(tempfile.mkdtemp(prefix="h1_two_builds_"))
    side = {}
    for tag, fmu in (("A", fmu_a), ("B", fmu_b)):
        extract(str(fmu), str(tmp / tag))
        s = _instance(fmu, tag, tmp / tag)
        side[tag] = s.getReal([0, 1])
        s.terminate()
        s.freeInstance()
    shutil.rmtree(tmp)
    print(json.dumps({"first": first, "side_by_side": side}))
    return 0


def main(argv: list[str]) -> int:
    scenario, *rest = argv
    if scenario == "all-six":
        return all_six(Path(rest[0]), rest[1])
    if scenario == "sequence":
        return sequence(Path(rest[0]))
    if scenario == "two-builds":
        return two_builds(Path(rest[0]), Path(rest[1]))
    print(f"exit_isolation_host: unknown scenario {scenario!r}", file=sys.stderr)
    return 2


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
