"""Hypothesis property run against one FMU, in its own process (driven by ``test_fuzz.py``).

Usage::

    python tests/interop/fuzz_worker.py MODEL MAX_EXAMPLES

Each example instantiates the FMU with fmpy (logging on), sets a random subset of parameters to
random values (finite, zero, negative, huge, nan, inf), initializes, then steps a few times with
random inputs (the same kinds of values) and random step sizes (the design step, other positive
steps, zero, negative, nan, inf), reading all outputs after every step and occasionally saving and
restoring the FMU state. Properties:

* no ``doStep``, ``getReal``/``setReal``/..., ``getFMUstate``/``setFMUstate`` call returns
  ``fmi2Fatal`` (status 4); ``fmi2Discard`` is the expected answer to refused inputs;
* if ``fmi2ExitInitializationMode`` fails, a message logged by that instance names a parameter
  (whole-word match); refusals that name none of the parameters the example set are listed on
  stdout (e.g. a failed vehicle trim names ``V_init/h_init/gamma_init`` whatever data caused it);
* the process survives (checked by the parent: a signal shows as a negative exit status).

Exit status 0: all examples passed; 1: a property failed (Hypothesis prints the example).
"""

from __future__ import annotations

import math
import re
import sys
from ctypes import byref
from pathlib import Path
from typing import Any

from fmpy import calloc, extract, free, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import (
    FMU2Slave,
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
)
from fmpy.logging import addLoggerProxy
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

ROOT = Path(__file__).resolve().parents[2]
FATAL = 4

_MESSAGES: dict[str, list[tuple[int, str]]] = {}


def _logger(env: Any, instance: bytes, status: int, category: bytes, message: bytes) -> None:
    _MESSAGES.setdefault((instance or b"").decode(), []).append(
        (status, (message or b"").decode(errors="replace")))


_CB = fmi2CallbackFunctions()
_CB.logger = fmi2CallbackLoggerTYPE(_logger)
_CB.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
_CB.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
addLoggerProxy(byref(_CB))  # fmpy's proxy has one global target: route by instance name

WILD = st.sampled_from([math.nan, math.inf, -math.inf, 0.0, -1.0, 1e300, -1e300, 1e-300])


def real_values(start: float) -> st.SearchStrategy[float]:
    """Near the start value most of the time, anything finite or non-finite otherwise."""
    near = st.floats(-0.5, 0.5).map(lambda e: start + e * max(1.0, abs(start)))
    return st.one_of(near, near, WILD, st.floats(allow_nan=True, allow_infinity=True))


STEPS = st.one_of(st.just(0.01), st.just(0.01), st.just(0.01),
                  st.sampled_from([0.0, -0.01, math.nan, math.inf, 0.02, 0.005, 1e-9, 1.0, 1e3]))


class Fuzz:
    """One FMU under test."""

    def __init__(self, model: str) -> None:
        fmu = ROOT / "build" / "fmus" / f"{model}.fmu"
        self.md = read_model_description(str(fmu))
        self.unzip = extract(str(fmu))
        self.vars = {v.name: v for v in self.md.modelVariables}
        self.params = [v for v in self.md.modelVariables if v.causality == "parameter"]
        self.inputs = [v for v in self.md.modelVariables if v.causality == "input"]
        self.outputs = [v.valueReference for v in self.md.modelVariables
                        if v.causality == "output"]
        self.count = 0
        #: (parameters set, parameters named) of every refused initialization
        self.init_failures: list[tuple[list[str], list[str]]] = []

    def param_value(self, var: Any) -> st.SearchStrategy:
        if var.type == "Integer":
            return st.integers(-3, 40)
        if var.type == "Boolean":
            return st.booleans()
        return real_values(float(var.start))

    def strategy(self) -> st.SearchStrategy:
        names = [v.name for v in self.params]
        params = st.lists(st.sampled_from(names), max_size=4, unique=True).flatmap(
            lambda chosen: st.fixed_dictionaries(
                {n: self.param_value(self.vars[n]) for n in chosen}))
        inputs = st.tuples(*[real_values(float(v.start)) for v in self.inputs]) \
            if self.inputs else st.just(())
        step = st.tuples(st.one_of(st.none(), inputs), STEPS, st.integers(0, 9))
        return st.tuples(params, st.lists(step, min_size=1, max_size=8))

    def call(self, what: str, fn: Any, *args: Any) -> Any:
        """Call ``fn``; a fatal status fails the property, other failures return None."""
        try:
            return fn(*args)
        except FMICallException as exc:
            assert exc.status != FATAL, f"{what} returned fmi2Fatal: {self.last_messages()}"
            return None

    def last_messages(self) -> list[tuple[int, str]]:
        return _MESSAGES.get(self.name, [])[-3:]

    def run(self, params: dict[str, Any], steps: list) -> None:
        self.count += 1
        self.name = f"fuzz{self.count}"
        fmu = FMU2Slave(guid=self.md.guid, unzipDirectory=self.unzip,
                        modelIdentifier=self.md.coSimulation.modelIdentifier,
                        instanceName=self.name)
        fmu.instantiate(loggingOn=True, callbacks=_CB)
        try:
            fmu.setupExperiment(startTime=0.0, stopTime=300.0)
            fmu.enterInitializationMode()
            for name, value in params.items():
                v = self.vars[name]
                setter = {"Real": fmu.setReal, "Integer": fmu.setInteger,
                          "Boolean": fmu.setBoolean}[v.type]
                self.call(f"set {name}", setter, [v.valueReference], [value])
            try:
                fmu.exitInitializationMode()
            except FMICallException as exc:
                text = " ".join(m for _, m in _MESSAGES.get(self.name, []))
                named = [v.name for v in self.params
                         if re.search(rf"(?<![\w\[]){re.escape(v.name)}(?![\w\]])", text)]
                assert named, (f"exitInitializationMode failed (status {exc.status}) without a "
                               f"message naming a parameter (set: {sorted(params)}): "
                               f"{self.last_messages()}")
                self.init_failures.append((sorted(params), named))
                return
            t = 0.0
            in_vrs = [v.valueReference for v in self.inputs]
            for inputs, h, op in steps:
                if inputs is not None and in_vrs:
                    self.call("setReal(inputs)", fmu.setReal, in_vrs, list(inputs))
                if op == 0:
                    state = self.call("getFMUstate", fmu.getFMUstate)
                    if state is not None:
                        self.call("setFMUstate", fmu.setFMUstate, state)
                        self.call("freeFMUstate", fmu.freeFMUstate, state)
                self.call(f"doStep(t={t!r}, h={h!r})", fmu.doStep, t, h)
                self.call("getReal(outputs)", fmu.getReal, self.outputs)
                if math.isfinite(h) and h > 0:
                    t += h
        finally:
            fmu.freeInstance()


def main(argv: list[str]) -> int:
    """Run the property for one model."""
    model, n = argv[0], int(argv[1])
    fuzz = Fuzz(model)

    @settings(max_examples=n, deadline=None, database=None, derandomize=True,
              suppress_health_check=list(HealthCheck), print_blob=False)
    @given(fuzz.strategy())
    def prop(example: tuple) -> None:
        fuzz.run(*example)

    try:
        prop()
    except AssertionError as exc:
        print(f"{model}: property failed: {exc}", file=sys.stderr)
        return 1
    print(f"{model}: {fuzz.count} instances ok, {len(fuzz.init_failures)} refused initializations")
    for chosen, named in fuzz.init_failures:
        if not set(chosen) & set(named):
            print(f"  refusal names {named}, example set {chosen}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
