"""The stop signals of a batch: SIGINT (Ctrl-C), SIGTERM (``kill``, systemd, CI runners, job
schedulers, ``timeout``) and SIGHUP (terminal closed), handled by one mechanism.

Each of them ends a batch the same way (``cosim/README.md``, "Exit codes"): what finished is
saved, the output directory is committed or left whole, temporary roots are removed, the lock is
released, the exit status is ``128 + signum`` (130, 143, 129) and one line names the signal.

- :func:`install_stop_handlers` (the batch, :func:`cosim.run.main`): a stop signal sets
  :data:`INTERRUPTED`, records the signal and raises :class:`BatchInterrupt`, a
  :class:`KeyboardInterrupt` that carries the signal number, so that every ``except
  KeyboardInterrupt`` path of the batch serves all three signals.
- :func:`early_exit_handler` (``cosim/run.py`` and ``cosim/console.py`` before their imports):
  one line, then the process ends at once with ``128 + signum`` (``os._exit``: an exception
  raised from a signal handler can be lost during imports, see there).
- :func:`terminal_signals_kept_from_children` (the local dask cluster): the processes started
  inside never receive the signals a terminal sends to its whole foreground process group
  (Ctrl-C, hang-up); the batch receives them and shuts its workers down itself.
- Inside ``with deferred_sigint() as sig:`` a stop signal does not raise; it sets
  ``sig.received`` and ``sig.signum`` (and :data:`INTERRUPTED`), so that the writing in hand is
  finished and the output directory is never left half replaced. Callers that do long work inside
  (figures) poll ``sig.received`` and stop early. The previous handlers are restored on exit.
"""

from __future__ import annotations

import os
import signal
import sys
import threading
from contextlib import contextmanager
from types import FrameType
from typing import Any, Callable, Iterator

#: The signals that stop a batch gracefully.
STOP_SIGNALS: tuple[signal.Signals, ...] = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)

#: The stop signals a terminal sends to its whole foreground process group: Ctrl-C (SIGINT) and
#: hang-up (SIGHUP). SIGTERM is not among them (``kill`` and ``timeout`` send it to one process;
#: systemd to every process, and dask stops its worker processes with it).
TERMINAL_SIGNALS: tuple[signal.Signals, ...] = (signal.SIGINT, signal.SIGHUP)

#: Set by a stop signal (:func:`install_stop_handlers` and :class:`DeferredSigint`); polled by the
#: batch loops (a KeyboardInterrupt raised inside dask's client machinery can be swallowed there).
INTERRUPTED = threading.Event()
_FIRST: list[int] = []  # the first stop signal since the last :func:`reset`


class BatchInterrupt(KeyboardInterrupt):
    """A stop signal raised in the batch; ``signum`` says which (SIGINT for Ctrl-C).

    Parameters
    ----------
    signum : int
    """

    def __init__(self, signum: int = signal.SIGINT) -> None:
        super().__init__(signal_name(signum))
        self.signum = int(signum)


def signal_name(signum: int) -> str:
    """``"SIGTERM"`` for 15 (``"signal N"`` for a number without a name)."""
    try:
        return signal.Signals(signum).name
    except ValueError:
        return f"signal {signum}"


def note(signum: int) -> None:
    """Record a stop signal (the first one wins) and set :data:`INTERRUPTED`."""
    if not _FIRST:
        _FIRST.append(int(signum))
    INTERRUPTED.set()


def received() -> int | None:
    """The first stop signal since :func:`reset`, or None."""
    return _FIRST[0] if _FIRST else None


def reset() -> None:
    """Forget the stop signals received so far (a new batch starts)."""
    _FIRST.clear()
    INTERRUPTED.clear()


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


def phrase(name: str | None) -> str:
    """Wording of a stop by the signal ``name`` in a summary: ``interrupted (Ctrl-C)``,
    ``terminated (SIGTERM)``, ... (None: a record older than the signal's name, Ctrl-C)."""
    if not name or name == "SIGINT":
        return "interrupted (Ctrl-C)"
    return f"terminated ({name})"


def title(name: str | None) -> str:
    """:func:`phrase` at the start of a sentence (README: ``Terminated (SIGTERM) after ...``)."""
    text = phrase(name)
    return text[0].upper() + text[1:]


def _on_main_thread() -> bool:
    return threading.current_thread() is threading.main_thread()


def _install(handler: Callable[[int, FrameType | None], Any]) -> None:
    for s in STOP_SIGNALS:
        signal.signal(s, handler)


def install_stop_handlers() -> None:
    """Make every stop signal record itself and raise :class:`BatchInterrupt` (main thread only);
    forgets earlier signals (:func:`reset`)."""
    def _handler(signum: int, frame: FrameType | None) -> None:
        note(signum)
        raise BatchInterrupt(signum)

    if _on_main_thread():
        reset()
        _install(_handler)


_EARLY_EXIT: list[int] = []  # the stop signal that ended the start-up, once it is acted upon


def _write_stderr(text: str) -> None:
    """``text`` straight to file descriptor 2 (a signal handler may have interrupted a write to
    ``sys.stderr``, whose buffer does not allow a reentrant call)."""
    try:
        sys.stderr.flush()
    except Exception:  # noqa: BLE001 - a closed or busy stream: the line below still goes out
        pass
    data = text.encode("utf-8", "replace")
    try:
        while data:
            data = data[os.write(2, data):]
    except OSError:
        pass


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
        _install(signal.SIG_IGN)  # type: ignore[arg-type]


class DeferredSigint:
    """State of one :func:`deferred_sigint` block: ``received`` and ``signum`` (the first stop
    signal inside it)."""

    def __init__(self) -> None:
        self.received = False
        self.signum: int | None = None
        self._previous: dict[int, Any] = {}

    def raise_received(self) -> None:
        """Raise :class:`BatchInterrupt` for the signal held by the block, if one came (for a
        block that makes something whole before the batch may stop: the caller undoes it first).
        """
        if self.received:
            raise BatchInterrupt(self.signum if self.signum is not None else signal.SIGINT)

    def _handler(self, signum: int, frame: FrameType | None) -> None:
        if not self.received:
            self.signum = signum
        self.received = True
        note(signum)  # a courtesy to loops that poll it

    def __enter__(self) -> DeferredSigint:
        if _on_main_thread():
            for s in STOP_SIGNALS:
                self._previous[s] = signal.signal(s, self._handler)
        return self

    def __exit__(self, *exc: object) -> None:
        for s, prev in self._previous.items():
            signal.signal(s, prev)
        self._previous = {}


def deferred_sigint() -> DeferredSigint:
    """Context manager: a stop signal (SIGINT, SIGTERM, SIGHUP) is recorded, not raised (main
    thread only)."""
    return DeferredSigint()


@contextmanager
def terminal_signals_kept_from_children(held: DeferredSigint) -> Iterator[None]:
    """Context manager, inside ``with deferred_sigint() as held:`` on the main thread: block
    :data:`TERMINAL_SIGNALS` in this thread while the body starts processes and threads.

    Both inherit the blocked mask (``fork``, ``exec`` and ``pthread_create`` keep it), so a
    Ctrl-C in the terminal, which the kernel sends to every process of the foreground group,
    reaches the batch only: dask's worker processes otherwise each print a ``KeyboardInterrupt``
    traceback from their event loop. A signal that arrives meanwhile stays pending in this
    process; on exit it is taken (``sigtimedwait``) and recorded in ``held`` (as if the
    deferred handler had caught it), then the mask is restored. Elsewhere than on the main
    thread it does nothing.
    """
    if not _on_main_thread():
        yield
        return
    old = signal.pthread_sigmask(signal.SIG_BLOCK, TERMINAL_SIGNALS)
    try:
        yield
    finally:
        for s in TERMINAL_SIGNALS:
            if s not in old and s in signal.sigpending():
                signal.sigtimedwait([s], 0)
                held._handler(int(s), None)
        signal.pthread_sigmask(signal.SIG_SETMASK, old)
