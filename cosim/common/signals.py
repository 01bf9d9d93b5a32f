"""The stop signals of a batch: SIGINT (Ctrl-C), SIGTERM (``kill``, systemd, CI runners, job
schedulers, ``timeout``) and SIGHUP (terminal closed), handled by one mechanism.

Each of them ends a batch the same way (``cosim/README.md``, "Exit codes"): what finished is
saved, the output directory is committed or left whole, temporary roots are removed, the lock is
released, the exit status is ``128 + signum`` (130, 143, 129) and one line names the signal.

- :func:`install_stop_handlers` (the batch, :func:`cosim.run.main`): a stop signal is only
  *recorded* in :data:`STOP` (the first one wins); the handler raises nothing, so no code is ever
  cut short at an arbitrary bytecode.
- The loops that wait (the runners, :mod:`cosim.runner`) poll :data:`STOP` with short timeouts;
  at a point of their choosing (children killed, client closed) they raise
  :class:`BatchInterrupt` (:meth:`StopFlag.raise_if_set`). A batch checks :data:`STOP` again
  before it commits, so a signal while it writes still decides its exit status.
- :func:`install_early` (``cosim/run.py`` and ``cosim/console.py`` before their imports): one
  line, then the process ends at once with ``128 + signum`` (``os._exit``, see
  :func:`early_exit_handler`).
- :func:`ignore_stop_signals`: the batch has ended, a late signal is moot.
"""

from __future__ import annotations

import os
import signal
import sys
import threading
from collections.abc import Callable
from contextlib import suppress
from types import FrameType
from typing import Any

#: The signals that stop a batch gracefully.
STOP_SIGNALS: tuple[signal.Signals, ...] = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)


class BatchInterrupt(KeyboardInterrupt):
    """The batch stops for the stop signal ``signum`` (SIGINT for Ctrl-C).

    Raised by the code that polls :data:`STOP` (:meth:`StopFlag.raise_if_set`), never by a
    signal handler. A :class:`KeyboardInterrupt`, so that no ``except Exception`` takes it for a
    failure.

    Parameters
    ----------
    signum : int
    """

    def __init__(self, signum: int = signal.SIGINT) -> None:
        super().__init__(signal_name(signum))
        self.signum = int(signum)


class StopFlag:
    """The first stop signal received since :meth:`clear`, set from a handler, polled by loops."""

    def __init__(self) -> None:
        #: The first stop signal recorded, or None.
        self.signum: int | None = None

    def record(self, signum: int) -> None:
        """Record ``signum`` (the first one wins)."""
        if self.signum is None:
            self.signum = int(signum)

    def is_set(self) -> bool:
        """Whether a stop signal was recorded."""
        return self.signum is not None

    def clear(self) -> None:
        """Forget the recorded signal (a new batch starts)."""
        self.signum = None

    def raise_if_set(self) -> None:
        """Raise :class:`BatchInterrupt` for the recorded signal, if there is one."""
        if self.signum is not None:
            raise BatchInterrupt(self.signum)


#: The stop flag of this process.
STOP = StopFlag()


def signal_name(signum: int) -> str:
    """``"SIGTERM"`` for 15 (``"signal N"`` for a number without a name)."""
    try:
        return signal.Signals(signum).name
    except ValueError:
        return f"signal {signum}"


def signum_of(exc: BaseException | None) -> int:
    """The stop signal a KeyboardInterrupt stands for (a plain one is SIGINT)."""
    return exc.signum if isinstance(exc, BatchInterrupt) else int(signal.SIGINT)


def exit_status(signum: int) -> int:
    """Exit status of a batch stopped by ``signum``: ``128 + signum`` (the shell convention)."""
    return 128 + int(signum)


def is_stop_status(status: int) -> bool:
    """Whether ``status`` is the exit status of a stop signal (130, 143, 129)."""
    return status in {exit_status(s) for s in STOP_SIGNALS}


def cause(signum: int) -> str:
    """The word of the outcome line: ``interrupted`` (SIGINT), ``terminated (SIGTERM)``, ..."""
    return "interrupted" if signum == signal.SIGINT else f"terminated ({signal_name(signum)})"


def _on_main_thread() -> bool:
    return threading.current_thread() is threading.main_thread()


def _install(handler: Callable[[int, FrameType | None], Any] | signal.Handlers) -> None:
    for s in STOP_SIGNALS:
        signal.signal(s, handler)


def _record(signum: int, frame: FrameType | None) -> None:
    STOP.record(signum)


def install_stop_handlers() -> None:
    """Make every stop signal only record itself in :data:`STOP` (main thread only); forgets
    earlier signals."""
    if _on_main_thread():
        STOP.clear()
        _install(_record)


_EARLY_EXIT: list[int] = []  # the stop signal that ended the start-up, once it is acted upon


def _write_stderr(text: str) -> None:
    """``text`` straight to file descriptor 2 (a signal handler may have interrupted a write to
    ``sys.stderr``, whose buffer does not allow a reentrant call)."""
    with suppress(Exception):  # a closed or busy stream: the line below still goes out
        sys.stderr.flush()
    data = text.encode("utf-8", "replace")
    with suppress(OSError):
        while data:
            data = data[os.write(2, data):]


def early_exit_handler(prog: str) -> Callable[[int, FrameType | None], None]:
    """A handler for the start-up of ``prog``, before the batch exists: one line on stderr, then
    the process ends with ``128 + signum``.

    It ends the process itself (``os._exit``) rather than raising SystemExit: during the imports
    Python drops what a signal handler raises in several places, and start-up then went on to
    run the batch after the line had said "nothing written" (the AST optimizer's constant
    folding in ``compile()``, run for every module imported without a ``.pyc``, clears the
    exception; importlib drops each module lock through a weakref callback, whose exceptions are
    only reported; C extensions turn it into an ImportError with a traceback). Nothing exists to
    clean up yet: the imports write no file, the batch creates its temporary root and takes its
    lock only after :func:`install_stop_handlers` replaced this handler. The stop signals are
    blocked first and only the first one is reported, so a second signal while it exits prints
    no second line and does not change the status.
    """
    def _handler(signum: int, frame: FrameType | None) -> None:
        signal.pthread_sigmask(signal.SIG_BLOCK, STOP_SIGNALS)
        if not _EARLY_EXIT:
            _EARLY_EXIT.append(int(signum))
            _write_stderr(f"{prog}: {cause(signum)} during start-up; nothing written\n")
        os._exit(exit_status(_EARLY_EXIT[0]))

    return _handler


def install_early(prog: str) -> None:
    """Install :func:`early_exit_handler` for every stop signal (main thread only)."""
    if _on_main_thread():
        _install(early_exit_handler(prog))


def ignore_stop_signals() -> None:
    """Ignore the stop signals (the batch has ended: a late one is moot)."""
    if _on_main_thread():
        _install(signal.SIG_IGN)
