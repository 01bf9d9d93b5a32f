"""One temporary root per batch, removed on every exit path.

With the unpack cache off (``HSVL1_UNPACK_CACHE=off``, :mod:`cosim.system.unpack_cache`) the
master unpacks the SSP and every FMU into temporary directories
(``cosim.system.ssp.process_temp_dir``, removed by ``atexit``, which a fast ``os._exit`` or a
killed worker skips), and dask's local cluster keeps its scratch space in the temporary directory
in any case. :class:`ScratchRoot` points ``TMPDIR`` (and :data:`tempfile.tempdir`) of this
process, and therefore of every worker process it starts, at a fresh directory
``<system temp>/hsvl1-batch-<pid>-XXXX`` and removes that whole directory when the batch ends,
however it ends (normal end, error, Ctrl-C). Roots left by processes that were killed
(``SIGKILL``) are removed by the next batch of the same user once their pid is gone.

Workers of an external cluster (``--scheduler``) have their own environment; their unpacked files
are theirs to clean (``atexit`` of the worker process).

What it buys over ``tempfile.TemporaryDirectory`` is behaviour, not speed: a
``TemporaryDirectory`` is not where the workers' and the libraries' temporary files go unless
``TMPDIR`` points at it, stays behind when its process is killed (nothing sweeps it), and a stop
signal while it is made can leave a file or a directory nobody removes (:meth:`ScratchRoot.
__enter__`). ``tests/cosim/test_output_model.py`` (the scratch-root tests: removed with what the
batch left in it, ``TMPDIR`` restored, a dead batch's root swept, a live one's kept, nothing leaked
by a stop signal) and the fault tests' clean-``TMPDIR`` checks show it. Its cost is none to
measure: ``benchmarks/infra_ab.py`` (``scratch-root``) times the whole process against a plain
``TemporaryDirectory`` as ``TMPDIR``: ``cosim/run.py --scenarios I --controllers augmented
--t-end 5 --no-plots`` 0.57 s against 0.58 s (wall, median of 11 interleaved pairs, ratio 0.97;
CPU 0.67 s against 0.67 s, ratio 0.99; under heavy load 2.18 s against 2.25 s): the same.
"""

from __future__ import annotations

import os
import re
import shutil
import tempfile
from pathlib import Path

from cosim.common.signals import STOP

PREFIX = "hsvl1-batch-"
_NAME = re.compile(re.escape(PREFIX) + r"(\d+)-")


def pid_alive(pid: int) -> bool:
    """Whether a process ``pid`` exists (one this user may not signal counts as alive)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def remove_stale_roots(base: str | os.PathLike[str]) -> list[Path]:
    """Remove ``hsvl1-batch-<pid>-*`` roots in ``base`` owned by this user whose pid is dead."""
    removed: list[Path] = []
    try:
        entries = list(Path(base).iterdir())
    except OSError:
        return removed
    uid = os.getuid()
    for p in entries:
        m = _NAME.match(p.name)
        try:
            if not m or not p.is_dir() or p.stat().st_uid != uid or pid_alive(int(m.group(1))):
                continue
        except OSError:
            continue
        shutil.rmtree(p, ignore_errors=True)
        removed.append(p)
    return removed


class ScratchRoot:
    """Context manager: a private temporary root for this process and its workers.

    Attributes
    ----------
    path : Path or None
        The root while active.
    """

    def __init__(self) -> None:
        self.path: Path | None = None
        self._env: str | None = None
        self._tempdir: str | None = None

    def __enter__(self) -> ScratchRoot:
        """Make the root; after a stop signal meanwhile (which only records itself,
        :mod:`cosim.common.signals`, so the root is made whole) it is removed again and
        :class:`~cosim.common.signals.BatchInterrupt` raised.

        Whole, because a signal raised in between would leak files into the system temporary
        directory: the first :func:`tempfile.gettempdir` of a process probes the directory by
        creating and removing a file with a bare random name, and ``mkdtemp`` could return a
        directory nobody holds.
        """
        base = tempfile.gettempdir()
        remove_stale_roots(base)
        self.path = Path(tempfile.mkdtemp(prefix=f"{PREFIX}{os.getpid()}-", dir=base))
        self._env = os.environ.get("TMPDIR")
        self._tempdir = tempfile.tempdir
        os.environ["TMPDIR"] = str(self.path)
        tempfile.tempdir = str(self.path)
        if STOP.is_set():
            self.close()
            STOP.raise_if_set()
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        """Restore ``TMPDIR`` and remove the root (idempotent)."""
        if self.path is None:
            return
        if self._env is None:  # a stop signal only records itself: the root goes whole
            os.environ.pop("TMPDIR", None)
        else:
            os.environ["TMPDIR"] = self._env
        tempfile.tempdir = self._tempdir
        shutil.rmtree(self.path, ignore_errors=True)
        self.path = None
