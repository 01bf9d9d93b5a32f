"""Format a long table's rows on two cores (issue 14: the time series of a 300-s run).

Formatting the 30,001 rows x 23 columns of one run with 12 significant digits takes about 0.2 s
of one core, a tenth of a whole ``cosim/run.py`` run, while the machine's second core waits.
:func:`format_rows_split` forks one child that formats the second half of the rows (the table is
shared copy-on-write, nothing is copied to it) while this process formats the first half, then
reads the child's text from a pipe. The text is the same as one :func:`format_rows` call (the
rows are independent), so the file is byte-identical; ``tests/cosim/test_split_format.py`` checks
it, and that every way the child can fail (fork refused, child killed, short output) falls back
to formatting that half here.

Only tables of at least :data:`MIN_ROWS` rows are split, and only where ``os.fork`` exists and
more than one CPU is usable.
"""

from __future__ import annotations

import os
import signal
import sys
from typing import Callable

import numpy as np

from cosim.common.sigdefer import STOP_SIGNALS

#: Below this many rows one core is faster than a fork.
MIN_ROWS = 5000


def usable_cpus() -> int:
    """CPUs this process may run on (affinity mask where the platform has one)."""
    try:
        return len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        return os.cpu_count() or 1


def _child(fd: int, work: Callable[[], str]) -> None:  # pragma: no cover - in the child
    code = 0
    try:
        for s in STOP_SIGNALS:
            signal.signal(s, signal.SIG_DFL)  # a stop signal ends the child, the parent decides
        data = work().encode("utf-8")
        with os.fdopen(fd, "wb", closefd=True) as w:
            w.write(len(data).to_bytes(8, "little"))
            w.write(data)
    except BaseException:  # noqa: BLE001 - the parent formats this half itself
        code = 70
    finally:
        os._exit(code)


def format_rows_split(format_rows: Callable[[np.ndarray], str], table: np.ndarray,
                      min_rows: int = MIN_ROWS) -> str:
    """``format_rows(table)``, the second half of the rows formatted in a forked child.

    Parameters
    ----------
    format_rows : callable
        ``rows -> text`` for a block of rows (one ``\\n``-terminated line per row).
    table : numpy.ndarray
        2-D table.
    min_rows : int
        Tables with fewer rows are formatted here in one call.

    Returns
    -------
    str
        Exactly ``format_rows(table[:half]) + format_rows(table[half:])``.
    """
    n = table.shape[0]
    if n < min_rows or not hasattr(os, "fork") or usable_cpus() < 2:
        return format_rows(table)
    half = n // 2
    try:
        rfd, wfd = os.pipe()
    except OSError:
        return format_rows(table)
    sys.stderr.flush()
    sys.stdout.flush()
    try:
        pid = os.fork()
    except OSError:
        os.close(rfd)
        os.close(wfd)
        return format_rows(table)
    if pid == 0:  # pragma: no cover - the child
        os.close(rfd)
        _child(wfd, lambda: format_rows(table[half:]))
    os.close(wfd)
    second: str | None = None
    try:
        first = format_rows(table[:half])
        with os.fdopen(rfd, "rb", closefd=True) as r:
            blob = r.read()
        _, status = os.waitpid(pid, 0)
        if (os.WIFEXITED(status) and os.WEXITSTATUS(status) == 0 and len(blob) >= 8
                and int.from_bytes(blob[:8], "little") == len(blob) - 8):
            second = blob[8:].decode("utf-8")
    except BaseException:
        try:
            os.kill(pid, signal.SIGKILL)
            os.waitpid(pid, 0)
        except (ProcessLookupError, ChildProcessError):
            pass
        raise
    if second is None:  # the child failed: format its half here
        second = format_rows(table[half:])
    return first + second

