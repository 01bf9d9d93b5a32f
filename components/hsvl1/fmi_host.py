"""Helpers for *host* processes that load PythonFMU units (the master, test drivers, scripts).

PythonFMU 0.7.0 has a static-destruction-order defect in its FMU binary: at process exit glibc runs
the C++ static destructors (``__run_exit_handlers``), which free the library's ``PyState`` object,
*before* the library's own ``__attribute__((destructor))`` (``_dl_fini``), which then resets that
already destroyed ``std::shared_ptr`` -- a use-after-free (found with valgrind memcheck:
"Invalid read ... in finalizePythonInterpreter ... block free'd by __run_exit_handlers"). Depending
on the heap layout (argument and environment lengths, ``PYTHONHASHSEED``, ``MALLOC_*`` settings)
this is harmless or aborts with glibc "corrupted double-linked list" *after* all work is done,
turning a successful run into a SIGABRT exit status. It only happens when an FMU library is still
loaded at exit, i.e. in every fmpy host that does not unload it.

A host we control avoids it by leaving without the C exit handlers once everything is written:
:func:`exit_without_teardown`. This changes nothing that was computed; it skips the interpreter's
and the C library's teardown (after flushing Python's standard streams and logging).
"""

from __future__ import annotations

import logging
import os
import sys
from typing import NoReturn


def exit_without_teardown(status: int) -> NoReturn:
    """Flush standard streams and logging, then ``os._exit(status)``.

    Parameters
    ----------
    status : int
        Process exit status (0..255).
    """
    try:
        logging.shutdown()
    finally:
        for stream in (sys.stdout, sys.stderr):
            try:
                stream.flush()
            except Exception:  # a closed or broken stream must not change the status
                pass
        os._exit(int(status) & 0xFF)
