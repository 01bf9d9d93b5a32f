"""Hold Ctrl-C back while a batch writes and commits its output (see :mod:`cosim.output_dir`).

Inside ``with deferred_sigint() as sig:`` a SIGINT does not raise :class:`KeyboardInterrupt`; it
sets ``sig.received`` (and :data:`INTERRUPTED`), so that the writing in hand is
finished and the output directory is never left half replaced. Callers that do long work inside
(figures) poll ``sig.received`` and stop early. The previous handler is restored on exit.
"""

from __future__ import annotations

import signal
import threading
from types import FrameType
from typing import Any

#: Set by SIGINT (:func:`cosim.execution.install_interrupt_flag` and :class:`DeferredSigint`);
#: polled by the batch loops.
INTERRUPTED = threading.Event()


class DeferredSigint:
    """State of one :func:`deferred_sigint` block."""

    def __init__(self) -> None:
        self.received = False
        self._previous: Any = None
        self._active = False

    def _handler(self, signum: int, frame: FrameType | None) -> None:
        self.received = True
        INTERRUPTED.set()  # a courtesy to loops that poll it

    def __enter__(self) -> "DeferredSigint":
        if threading.current_thread() is threading.main_thread():
            self._previous = signal.signal(signal.SIGINT, self._handler)
            self._active = True
        return self

    def __exit__(self, *exc: object) -> None:
        if self._active:
            signal.signal(signal.SIGINT, self._previous)
            self._active = False


def deferred_sigint() -> DeferredSigint:
    """Context manager: SIGINT is recorded, not raised (main thread only)."""
    return DeferredSigint()
