"""Where a run is: which unit, which call, which step, in memory that outlives a crash.

A run executes in a forked child process (:mod:`cosim.runner.isolation`). Before the fork the parent
creates a fresh :class:`Breadcrumb` in an anonymous shared memory page; the child's engines write
into it (unit, FMI call, step index) as they go, with plain integer stores (a few tens of
nanoseconds each). If the child dies from a signal (a unit's native code crashed, a truncated FMU
binary raised SIGBUS, ...) the parent reads the page and names the unit, the call and the time.
"""

from __future__ import annotations

import ctypes
import mmap

#: Calls a breadcrumb can name; index 0 means "none yet".
CALLS: tuple[str, ...] = (
    "", "loading the FMU binary", "fmi2Instantiate", "fmi2Reset", "fmi2SetupExperiment",
    "fmi2SetReal", "fmi2SetInteger", "fmi2SetBoolean", "fmi2EnterInitializationMode",
    "fmi2GetReal", "fmi2ExitInitializationMode", "fmi2DoStep", "fmi2Terminate",
    "fmi2FreeInstance", "building the block", "initialize", "do_step", "reading the system",
)
CALL_ID: dict[str, int] = {c: i for i, c in enumerate(CALLS)}

_HEADER = 64          # 8 int64 slots: unit, call, step, number of names
_SLOT = 64            # bytes per unit name
_MAX_UNITS = (4096 - _HEADER) // _SLOT


def where(uid: int, call: str) -> int:
    """The value of ``ints[0]`` saying "unit ``uid`` is in ``call``" (one store per call)."""
    return (uid << 8) | CALL_ID.get(call, 0) if uid >= 0 else -1


class Breadcrumb:
    """One page of shared memory: ``ints[0]`` unit and call as :func:`where` encodes them
    (``-1``: none yet), ``ints[2]`` the step index (``-1`` before the first step), ``ints[3]`` the
    number of registered names, then the unit names."""

    def __init__(self) -> None:
        self._mm = mmap.mmap(-1, 4096)  # MAP_SHARED | MAP_ANONYMOUS: seen by a forked parent
        self.ints = (ctypes.c_int64 * 8).from_buffer(self._mm)
        self.ints[0] = -1
        self.ints[2] = -1
        self._ids: dict[str, int] = {}

    def unit_id(self, name: str) -> int:
        """Id of unit ``name`` (registered on first use; ``-1`` if the table is full)."""
        uid = self._ids.get(name)
        if uid is None:
            uid = len(self._ids)
            if uid >= _MAX_UNITS:
                return -1
            raw = name.encode("utf-8", "replace")[:_SLOT - 1]
            off = _HEADER + uid * _SLOT
            self._mm[off:off + _SLOT] = raw + b"\0" * (_SLOT - len(raw))
            self._ids[name] = uid
            self.ints[3] = uid + 1
        return uid

    def mark(self, unit: str, call: str) -> None:
        """Record that ``unit`` is now in ``call`` (the per-step path stores precomputed
        :func:`where` values into ``ints[0]`` directly)."""
        self.ints[0] = where(self.unit_id(unit), call)

    def read(self) -> tuple[str | None, str | None, int]:
        """``(unit, call, step)`` last recorded (``None`` where nothing was recorded)."""
        code, step, n = int(self.ints[0]), int(self.ints[2]), int(self.ints[3])
        uid, cid = (code >> 8, code & 0xFF) if code >= 0 else (-1, 0)
        unit = None
        if 0 <= uid < min(n, _MAX_UNITS):
            off = _HEADER + uid * _SLOT
            unit = bytes(self._mm[off:off + _SLOT]).split(b"\0", 1)[0].decode("utf-8", "replace")
        call = CALLS[cid] if 0 < cid < len(CALLS) else None
        return unit, call, step


#: The breadcrumb of the run in hand in this process (:func:`fresh` replaces it before a fork).
CURRENT = Breadcrumb()


def fresh() -> Breadcrumb:
    """Install and return a new, empty breadcrumb (call in the parent right before forking)."""
    global CURRENT
    CURRENT = Breadcrumb()
    return CURRENT


def current() -> Breadcrumb:
    """The breadcrumb engines should write into now."""
    return CURRENT
