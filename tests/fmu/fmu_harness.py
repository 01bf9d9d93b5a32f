"""Harness of the FMU tests: an fmpy ``FMU2Slave`` wrapper with logging, and test data.

(A uniquely named module rather than ``conftest`` so that ``from fmu_harness import ...`` cannot
pick up another directory's conftest.)
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from ctypes import byref
from pathlib import Path
from typing import Any

from fmpy import calloc, free
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import (
    FMU2Slave,
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
)
from fmpy.logging import addLoggerProxy

ROOT = Path(__file__).resolve().parents[2]

import build_fmus  # noqa: E402, F401  (the repository root is on pytest's pythonpath)
from unitdecl import discover_units  # noqa: E402

#: Every declared unit (``components/<Model>/unit.toml``), discovered, never listed by hand.
MODELS = tuple(u.model for u in discover_units(ROOT / "components"))
#: The units that have inputs (from their core block's declarations).
WITH_INPUTS = tuple(u.model for u in discover_units(ROOT / "components") if u.block_class().INPUTS)
#: The units of the plain system (components/HypersonicL1.ssd); a unit may be built without being
#: in it (TransportDelay is in components/HypersonicL1Delay.ssd only).
SSP_MODELS = tuple(m for m in MODELS if f'source="resources/{m}.fmu"'
                   in (ROOT / "components" / "HypersonicL1.ssd").read_text())
H = 0.01

#: Parameter values each core block must refuse, with the name the message must contain.
BAD_PARAMETERS: dict[str, list[tuple[str, Any]]] = {
    "HypersonicVehicle": [("m", -1.0), ("substeps", 0)],
    "BaselineController": [("K[1,1]", math.inf)],
    "L1Velocity": [("A_m", 1.0)],
    "L1FlightPath": [("A_m", 1.0)],
    "L1Pitch": [("A_m", 1.0)],
    "ReferenceGenerator": [("omega_c1", -1.0)],
    "TransportDelay": [("delay", -0.01), ("delay", 0.015)],
}


def base_inputs(model: str, md: Any, trim: dict[str, float]) -> dict[str, float]:
    """Inputs consistent with the trimmed cruise for any unit (start values otherwise)."""
    alias = {"Phi_c": "Phi_trim", "delta_e_c": "delta_e_trim", "V_ref": "V", "gamma_ref": "gamma"}
    zero = {"q_c", "Phi_a", "delta_e_a"}
    out = {}
    for v in md.modelVariables:
        if v.causality != "input":
            continue
        if v.name in zero:
            out[v.name] = 0.0
        elif alias.get(v.name, v.name) in trim:
            out[v.name] = trim[alias.get(v.name, v.name)]
        else:
            out[v.name] = float(v.start)
    return out


_MESSAGES: dict[str, list[tuple[int, str, str]]] = {}
_CALLBACKS: list[fmi2CallbackFunctions] = []


def _route_log(env: Any, instance: bytes, status: int, category: bytes, message: bytes) -> None:
    name = (instance or b"").decode()
    _MESSAGES.setdefault(name, []).append(
        (status, (category or b"").decode(), (message or b"").decode()))


def _callbacks() -> fmi2CallbackFunctions:
    """One callback structure for all instances (fmpy's logger proxy keeps a single target)."""
    if not _CALLBACKS:
        cb = fmi2CallbackFunctions()
        cb.logger = fmi2CallbackLoggerTYPE(_route_log)
        cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        addLoggerProxy(byref(cb))
        _CALLBACKS.append(cb)
    return _CALLBACKS[0]


class Instance:
    """One fmpy ``FMU2Slave`` instance with logging on and the messages collected.

    Parameters
    ----------
    unzip : Path
        Unzip directory of the FMU.
    md : ModelDescription
        Its model description.
    name : str
        Instance name.
    """

    def __init__(self, unzip: Path, md: Any, name: str = "inst") -> None:
        self.md = md
        self.vars = {v.name: v for v in md.modelVariables}
        self.messages: list[tuple[int, str, str]] = []
        Instance._counter += 1
        self.name = f"{name}#{Instance._counter}"  # unique: messages are routed by instance name
        _MESSAGES[self.name] = self.messages
        self.fmu = FMU2Slave(guid=md.guid, unzipDirectory=str(unzip),
                             modelIdentifier=md.coSimulation.modelIdentifier,
                             instanceName=self.name)
        self.fmu.instantiate(loggingOn=True, callbacks=_callbacks())
        self.inputs = [v.name for v in md.modelVariables if v.causality == "input"]
        self.outputs = [v.name for v in md.modelVariables if v.causality == "output"]
        self._in_vr = [self.vars[n].valueReference for n in self.inputs]
        self._out_vr = [self.vars[n].valueReference for n in self.outputs]
        self.alive = True

    _counter = 0

    def set(self, values: dict[str, Any]) -> None:
        """Set variables by name with the setter of their type."""
        for name, value in values.items():
            v = self.vars[name]
            if v.type == "Real":
                self.fmu.setReal([v.valueReference], [float(value)])
            elif v.type == "Integer":
                self.fmu.setInteger([v.valueReference], [int(value)])
            else:
                self.fmu.setBoolean([v.valueReference], [bool(value)])

    def get(self, names: Iterable[str]) -> list[Any]:
        """Get variables by name."""
        out = []
        for name in names:
            v = self.vars[name]
            if v.type == "Real":
                out.append(self.fmu.getReal([v.valueReference])[0])
            elif v.type == "Integer":
                out.append(self.fmu.getInteger([v.valueReference])[0])
            else:
                out.append(bool(self.fmu.getBoolean([v.valueReference])[0]))
        return out

    def initialize(self, parameters: dict[str, Any] | None = None,
                   inputs: dict[str, float] | None = None) -> None:
        """setupExperiment, enter, set parameters and inputs, exit initialization mode."""
        self.fmu.setupExperiment(startTime=0.0, stopTime=300.0)
        self.fmu.enterInitializationMode()
        self.set(parameters or {})
        self.set(inputs or {})
        self.fmu.exitInitializationMode()

    def step(self, k: int, inputs: Sequence[float] | None = None) -> list[float]:
        """Set the inputs (in input order), step from ``t_k = k H``, return all outputs."""
        if inputs is not None and self._in_vr:
            self.fmu.setReal(self._in_vr, list(inputs))
        self.fmu.doStep(k * H, H)
        return self.fmu.getReal(self._out_vr)

    def output_values(self) -> list[float]:
        """All outputs in output order."""
        return self.fmu.getReal(self._out_vr)

    def free(self) -> None:
        """Terminate (when possible) and free the instance."""
        if self.alive:
            try:
                self.fmu.terminate()
            except FMICallException:
                pass
            self.fmu.freeInstance()
            self.alive = False


def input_sequence(base: dict[str, float], names: Sequence[str], n: int, variant: int = 1,
                   k0: int = 0) -> list[list[float]]:
    """Deterministic small excitation around ``base``: one input vector per step."""
    seq = []
    for k in range(k0, k0 + n):
        row = []
        for j, name in enumerate(names):
            b = base[name]
            amp = 1e-3 * max(1.0, abs(b))
            row.append(b + variant * amp * math.sin(0.07 * k + 0.9 * j))
        seq.append(row)
    return seq
