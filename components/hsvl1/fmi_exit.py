"""Clean process exit for hosts of PythonFMU 0.7.0 units, fixed inside the FMU (docs/hosts.md).

The defect
----------
PythonFMU 0.7.0's native library (``binaries/linux64/<Model>.so``) keeps the interpreter state in a
namespace-scope ``std::shared_ptr<PyState>`` and resets it in an ``__attribute__((destructor))``
function, ``finalizePythonInterpreter``. At process exit glibc first runs the ``__cxa_atexit``
handlers, among them the C++ static destructors registered when the library was loaded, which
destroy that ``shared_ptr`` (freeing ``PyState`` and its control block), and only afterwards the ELF
destructors (``_dl_fini``), so ``finalizePythonInterpreter`` assigns to the destroyed pointer: a
use-after-free (valgrind: "Invalid read ... in finalizePythonInterpreter ... block free'd by
__run_exit_handlers"). Depending on the heap layout it is harmless or aborts the host *after* all
its work (``corrupted double-linked list``, SIGSEGV), in C hosts (fmusim, fmuCheck) as in fmpy.

The fix
-------
:func:`register_clean_exit` runs once per loaded binary, at the first instantiation of a unit:

1. It pins the unit's *own* binary, found from the ``resources`` path the slave receives
   (``<resources>/../binaries/linux64/<Model>.so``; not from this package's ``__file__``, which in a
   process holding several units or several unpackings may belong to another copy), with
   ``dlopen(RTLD_NOW | RTLD_NOLOAD | RTLD_NODELETE)``: the library is never unmapped, even by a host
   that ``dlclose``\\ s it after ``fmi2FreeInstance`` (fmpy does), so its code stays valid until
   exit. ``RTLD_NOLOAD`` makes this a no-op on a library the host has not loaded from that file.
2. It registers the library's exported ``finalizePythonInterpreter`` with ``__cxa_atexit`` (no DSO
   handle, i.e. a process exit handler). Exit handlers run in reverse order of registration and the
   static destructors were registered when the library was loaded, i.e. earlier, so this call runs
   *before* them: it resets the ``shared_ptr`` while it is alive (in a C host that also runs
   ``Py_Finalize`` through ``~PyState``, in a Python host nothing else), the static destructor then
   finds an empty pointer, and the late ELF destructor assigns an empty pointer to an empty pointer.

Nothing in Python has to run at exit: the handler is the library's own C function. Where the binary
cannot be pinned (not loaded from that path, symbol missing) nothing is registered, because an exit
handler into a library that may be unloaded would be worse than the defect.

Windows: not affected in the same way (no ``__cxa_atexit``/``dlopen``); :func:`register_clean_exit`
does nothing there, and the win64 binary's behaviour is unchanged.
"""

from __future__ import annotations

import ctypes
import os
import sys
import threading
from pathlib import Path

__all__ = ["binary_path", "register_clean_exit", "registered_binaries"]

#: Name of the PythonFMU 0.7.0 function that releases the interpreter state (exported, ``extern
#: "C"``).
FINALIZER = "finalizePythonInterpreter"

#: Binary path (resolved) -> ctypes handle of every library pinned by this copy of the package.
#: Keeping the handle is not needed for the pin (``RTLD_NODELETE``) but documents what was done.
_REGISTERED: dict[str, ctypes.CDLL] = {}
#: ctypes releases the GIL around foreign calls: serialize check-and-register across threads.
_LOCK = threading.Lock()


def binary_path(resources: str | os.PathLike[str], model_identifier: str) -> Path:
    """The Linux binary of the unit whose ``resources`` directory is given.

    Parameters
    ----------
    resources : str or path-like
        The unit's resources directory, as the slave receives it.
    model_identifier : str
        The FMI model identifier (PythonFMU: the slave class name).

    Returns
    -------
    Path
        ``<resources>/../binaries/linux64/<model_identifier>.so`` (resolved).
    """
    return (Path(resources) / ".." / "binaries" / "linux64" / f"{model_identifier}.so").resolve()


def registered_binaries() -> tuple[str, ...]:
    """Resolved paths of the binaries this copy of the package pinned (for tests and
    diagnostics)."""
    return tuple(_REGISTERED)


def register_clean_exit(resources: str | None, model_identifier: str) -> str | None:
    """Pin the unit's binary and run its interpreter finalizer before the C++ static destructors.

    Idempotent per binary: later instances of the same unpacked unit do nothing.

    Parameters
    ----------
    resources : str or None
        The unit's resources directory (``Fmi2Slave.resources``); ``None`` (a slave created outside
        an FMU, e.g. by ``pythonfmu build``) does nothing.
    model_identifier : str
        The FMI model identifier.

    Returns
    -------
    str or None
        ``None`` when the exit handler is registered (now or before), or not needed (not Linux, no
        resources path); otherwise a one-line reason why nothing was registered (the caller may log
        it; the unit works either way).
    """
    if not sys.platform.startswith("linux") or not resources:
        return None
    path = binary_path(resources, model_identifier)
    with _LOCK:
        return _register(path)


def _register(path: Path) -> str | None:
    """Pin ``path`` and register its finalizer (see :func:`register_clean_exit`); lock held."""
    key = str(path)
    if key in _REGISTERED:
        return None
    nodelete, noload = getattr(os, "RTLD_NODELETE", None), getattr(os, "RTLD_NOLOAD", None)
    if nodelete is None or noload is None:
        return "clean-exit handler not registered: this C library has no RTLD_NODELETE/RTLD_NOLOAD"
    try:
        lib = ctypes.CDLL(key, mode=os.RTLD_NOW | nodelete | noload)
    except OSError as exc:  # not loaded from this file by the host (or missing)
        return f"clean-exit handler not registered: {path.name} is not loaded from {path} ({exc})"
    try:
        finalizer = getattr(lib, FINALIZER)
    except AttributeError:  # the library stays pinned, which is harmless
        return f"clean-exit handler not registered: {path.name} exports no {FINALIZER}"
    try:
        cxa_atexit = ctypes.CDLL(None).__cxa_atexit
    except AttributeError:
        return "clean-exit handler not registered: the C library has no __cxa_atexit"
    cxa_atexit.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p]
    cxa_atexit.restype = ctypes.c_int
    if cxa_atexit(ctypes.cast(finalizer, ctypes.c_void_p), None, None) != 0:
        return f"clean-exit handler not registered: __cxa_atexit failed for {path.name}"
    _REGISTERED[key] = lib
    return None
