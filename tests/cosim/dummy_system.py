"""Build the dummy six-unit system (test FMUs + SSD + SSP) used by the master's tests."""

from __future__ import annotations

import subprocess
import sys
import zipfile
from pathlib import Path

from cosim.system.ssp import Component, Connection, DefaultExperiment, SystemDescription, write_ssd

SRC = Path(__file__).resolve().parent / "fmu_src"
MODELS = ("ReferenceGenerator", "L1Velocity", "L1FlightPath", "L1Pitch", "BaselineController",
          "HypersonicVehicle")
#: The dummy core blocks for the direct engine, as files (imported without ``sys.path`` changes,
#: in this process and in dask workers alike).
_DUMMIES = SRC / "hsvl1_cosimtest_dummies.py"
DUMMY_BLOCKS = {
    "HypersonicVehicle": f"{_DUMMIES}:DummyVehicle",
    "ReferenceGenerator": f"{_DUMMIES}:DummyReference",
    "BaselineController": f"{_DUMMIES}:DummyBaseline",
    "L1Velocity": f"{_DUMMIES}:DummyL1Velocity",
    "L1FlightPath": f"{_DUMMIES}:DummyL1FlightPath",
    "L1Pitch": f"{_DUMMIES}:DummyL1Pitch",
}
#: The dummy FMUs carry no vendor annotation: the SSD declares the vehicle continuous.
TIMING = {"HypersonicVehicle": "continuous"}

_WIRES = {
    "HypersonicVehicle": {
        "V": ["BaselineController", "L1Velocity", "L1FlightPath", "L1Pitch"],
        "gamma": ["BaselineController", "L1FlightPath"],
        "theta": ["BaselineController"],
        "q": ["BaselineController", "L1Pitch"],
        "alpha": ["L1Velocity", "L1FlightPath"],
        "h": ["L1Velocity", "L1FlightPath", "L1Pitch"],
        "Phi": ["L1Velocity", "L1FlightPath"],
    },
    "ReferenceGenerator": {"V_ref": ["BaselineController", "L1Velocity"],
                           "gamma_ref": ["BaselineController", "L1FlightPath"]},
    "L1Velocity": {"Phi_a": ["BaselineController"]},
    "L1FlightPath": {"q_c": ["L1Pitch"]},
    "L1Pitch": {"delta_e_a": ["BaselineController"]},
    "BaselineController": {"Phi_c": ["HypersonicVehicle"], "delta_e_c": ["HypersonicVehicle"]},
}


def connections() -> list[Connection]:
    """The real system's wiring (as far as docs/spec.md's variable contract implies it)."""
    return [Connection(src, var, dst, var) for src, outs in _WIRES.items()
            for var, dsts in outs.items() for dst in dsts]


def system_description(root: Path, name: str = "DummyL1") -> SystemDescription:
    """Description with components named by model name, sources ``resources/<Model>.fmu``."""
    comps = tuple(Component(m, f"resources/{m}.fmu", root / "resources" / f"{m}.fmu", m,
                            timing=TIMING.get(m, ""))
                  for m in MODELS)
    return SystemDescription(name, root, comps, tuple(connections()),
                             DefaultExperiment(0.0, 300.0))


def write_dummy_ssd(root: Path) -> Path:
    """Write ``root/SystemStructure.ssd`` for the dummy system (FMUs not required)."""
    root.mkdir(parents=True, exist_ok=True)
    path = root / "SystemStructure.ssd"
    write_ssd(system_description(root), path)
    return path


def build_dummy_ssp(root: Path) -> Path:
    """Build the six dummy FMUs with pythonfmu (in a subprocess) and pack ``root/Dummy.ssp``."""
    res = root / "resources"
    res.mkdir(parents=True, exist_ok=True)
    for m in MODELS:
        subprocess.run(
            [sys.executable, "-m", "pythonfmu", "build", "-f", str(SRC / f"cosimtest_fmu_{m}.py"),
             str(SRC / "hsvl1_cosimtest_adapter.py"), str(SRC / "hsvl1_cosimtest_dummies.py"),
             "-d", str(res)],
            check=True, capture_output=True, cwd=root)
    ssd = write_dummy_ssd(root)
    ssp = root / "Dummy.ssp"
    with zipfile.ZipFile(ssp, "w") as z:
        z.write(ssd, "SystemStructure.ssd")
        for m in MODELS:
            z.write(res / f"{m}.fmu", f"resources/{m}.fmu")
    return ssp
