"""A minimal FMI 2.0 co-simulation host in the standard library only (ctypes), for interpreters
that have no package at all: ``python -I -S bare_host.py UNZIPPED_FMU STEPS LOGGING`` (``-S``: no
site-packages, so not even numpy).

It instantiates the unit (logging on or off, ``LOGGING`` = 1 or 0), and if that succeeds sets up
the experiment, initializes and makes ``STEPS`` steps of 0.01 s at the inputs' start values;
prints one JSON object: ``instantiated``, ``messages`` (``[status, text]`` of every logger call),
``statuses`` (of each call after instantiation) and ``outputs`` (the last values of the outputs).
"""

from __future__ import annotations

import ctypes
import json
import sys
import xml.etree.ElementTree as ET
from ctypes import (
    CFUNCTYPE,
    POINTER,
    Structure,
    c_char_p,
    c_double,
    c_int,
    c_size_t,
    c_uint,
    c_void_p,
)
from pathlib import Path

LOGGER = CFUNCTYPE(None, c_void_p, c_char_p, c_int, c_char_p, c_char_p)
ALLOCATE = CFUNCTYPE(c_void_p, c_size_t, c_size_t)
FREE = CFUNCTYPE(None, c_void_p)
STEP_FINISHED = CFUNCTYPE(None, c_void_p, c_int)


class Callbacks(Structure):
    """``fmi2CallbackFunctions``."""

    _fields_ = [("logger", LOGGER), ("allocateMemory", ALLOCATE), ("freeMemory", FREE),
                ("stepFinished", STEP_FINISHED), ("componentEnvironment", c_void_p)]


def main(unzipped: str, steps: int, logging_on: bool) -> dict:
    root = Path(unzipped)
    md = ET.parse(root / "modelDescription.xml").getroot()
    model = md.get("modelName")
    lib = ctypes.CDLL(str(root / "binaries" / "linux64" / f"{model}.so"))
    libc = ctypes.CDLL(None)
    libc.calloc.restype = c_void_p
    libc.calloc.argtypes = [c_size_t, c_size_t]
    libc.free.argtypes = [c_void_p]
    messages: list = []

    def log(env, name, status, category, message):
        messages.append([status, (message or b"").decode("utf-8", "replace")])

    callbacks = Callbacks(LOGGER(log), ALLOCATE(libc.calloc), FREE(libc.free), STEP_FINISHED(),
                          None)
    lib.fmi2Instantiate.restype = c_void_p
    lib.fmi2Instantiate.argtypes = [c_char_p, c_int, c_char_p, c_char_p, POINTER(Callbacks),
                                    c_int, c_int]
    resources = (root / "resources").resolve().as_uri().encode()
    c = lib.fmi2Instantiate(b"bare", 1, md.get("guid").encode(), resources,
                            ctypes.byref(callbacks), 0, 1 if logging_on else 0)
    out: dict = {"instantiated": bool(c), "messages": messages, "statuses": [], "outputs": {}}
    if not c:
        return out
    for name in ("fmi2SetupExperiment", "fmi2EnterInitializationMode",
                 "fmi2ExitInitializationMode", "fmi2DoStep", "fmi2GetReal", "fmi2Terminate"):
        getattr(lib, name).restype = c_int
    lib.fmi2FreeInstance.argtypes = [c_void_p]
    lib.fmi2SetupExperiment.argtypes = [c_void_p, c_int, c_double, c_double, c_int, c_double]
    lib.fmi2EnterInitializationMode.argtypes = [c_void_p]
    lib.fmi2ExitInitializationMode.argtypes = [c_void_p]
    lib.fmi2DoStep.argtypes = [c_void_p, c_double, c_double, c_int]
    lib.fmi2GetReal.argtypes = [c_void_p, POINTER(c_uint), c_size_t, POINTER(c_double)]
    lib.fmi2Terminate.argtypes = [c_void_p]
    st = out["statuses"]
    st.append(lib.fmi2SetupExperiment(c, 0, 0.0, 0.0, 1, steps * 0.01))
    st.append(lib.fmi2EnterInitializationMode(c))
    st.append(lib.fmi2ExitInitializationMode(c))
    if st[-1] == 0:
        for k in range(steps):
            status = lib.fmi2DoStep(c, k * 0.01, 0.01, 1)
            if status != 0:
                st.append(status)
                break
        else:
            st.append(0)
        outputs = [(sv.get("name"), int(sv.get("valueReference")))
                   for sv in md.iter("ScalarVariable") if sv.get("causality") == "output"]
        refs = (c_uint * len(outputs))(*(r for _, r in outputs))
        values = (c_double * len(outputs))()
        st.append(lib.fmi2GetReal(c, refs, len(outputs), values))
        out["outputs"] = {n: values[i] for i, (n, _) in enumerate(outputs)}
        st.append(lib.fmi2Terminate(c))
    lib.fmi2FreeInstance(c)
    return out


if __name__ == "__main__":
    print(json.dumps(main(sys.argv[1], int(sys.argv[2]), sys.argv[3] == "1")))
    sys.stdout.flush()
