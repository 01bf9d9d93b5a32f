"""How a batch ended, as its exit status and its last line on stderr (cosim/README.md,
"Exit codes").

:class:`Attempt` wraps a batch's runs and says how they ended (a stop signal, a batch-level error,
or neither); the batch itself looks at the stop flag (:data:`cosim.common.signals.STOP`) after
writing its files and before an all-or-nothing commit. :class:`BatchOutcome` holds the counts and
the cause of the ending (a stop signal, a batch-level error, failed runs) and words them the one
way every batch does; the batch passes in only what is its own (its name, the directory the line
names, the noun of its runs, a summary of a complete batch, the first failure). :func:`phrase` and
:func:`title` word a stop in a summary.
"""

from __future__ import annotations

from dataclasses import dataclass
from types import TracebackType

from cosim.common.signals import (
    cause,
    exit_status,
    is_stop_status,
    signum_of,
)
from cosim.runner.execution import batch_error

#: The stop signal a bare KeyboardInterrupt stands for (Ctrl-C, SIGINT).
CTRL_C = signum_of(None)


class Attempt:
    """``with Attempt() as runs:`` around a batch's :func:`cosim.runner.execution.execute`: a stop
    (:class:`~cosim.common.signals.BatchInterrupt` of a runner; a plain KeyboardInterrupt is
    Ctrl-C) ends the block into :attr:`stop`, a batch-level error into :attr:`error`."""

    def __init__(self) -> None:
        #: The stop signal that ended the runs, or None.
        self.stop: int | None = None
        #: The batch-level error that ended them (cluster lost, ...; ``""``: none).
        self.error = ""

    def __enter__(self) -> Attempt:
        return self

    def __exit__(self, kind: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> bool:
        if isinstance(exc, KeyboardInterrupt):
            self.stop = signum_of(exc)
            return True
        if isinstance(exc, Exception):  # cluster could not start, scheduler unreachable, ...
            self.error = batch_error(exc)
            return True
        return False


def stop_of_status(status: int) -> int | None:
    """The stop signal of the exit status ``status`` (143: SIGTERM), or None."""
    return status - 128 if is_stop_status(status) else None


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


@dataclass(frozen=True)
class BatchOutcome:
    """The ending of one batch.

    Parameters
    ----------
    prog : str
        The command's name, which starts the line (``cosim/run.py``).
    where : str
        The directory the line names (``--out``, ``OUT/montecarlo``).
    planned, finished : int
        Runs planned and runs that finished (with a result, failed ones included).
    failed : int
        Finished runs whose status is ``error``.
    signum : int, optional
        The stop signal that ended the batch.
    error : str
        The batch-level error that ended it (cluster lost, ...; ``""``: none).
    noun : str
        What a run is called in the line (``run(s)``, ``Monte-Carlo run(s)``).
    """

    prog: str
    where: str = ""
    planned: int = 0
    finished: int = 0
    failed: int = 0
    signum: int | None = None
    error: str = ""
    noun: str = "run(s)"

    @property
    def status(self) -> int:
        """``128 + signum`` for a stop signal, 1 for an error or a failed run, else 0."""
        if self.signum is not None:
            return exit_status(self.signum)
        return 1 if self.error or self.failed else 0

    def _failed_tail(self) -> str:
        return f"; {self.failed} failed" if self.failed else ""

    def line(self, summary: str, *, first_failure: str | None = None, note: str = "",
             count_failed_on_error: bool = True) -> str:
        """The last line of a batch that committed its ``finished`` runs.

        Parameters
        ----------
        summary : str
            The words of a complete batch before ``; results in WHERE``.
        first_failure : str, optional
            ``NAME: reason`` of the first failed run: a complete batch with failed runs then
            says ``error: K of N run(s) failed, first NAME: reason`` instead of counting them
            after the summary.
        note : str
            Appended after the directory of a complete batch (e.g. why figures are missing).
        count_failed_on_error : bool
            Whether the line of a batch stopped by an error counts its failed runs.
        """
        saved = f"saved {self.finished} of {self.planned} {self.noun} in {self.where}"
        if self.signum is not None:
            return f"{self.prog}: {cause(self.signum)}; {saved}{self._failed_tail()}"
        if self.error:
            tail = self._failed_tail() if count_failed_on_error else ""
            return f"{self.prog}: error: {self.error}; {saved}{tail}"
        if self.failed and first_failure is not None:
            return (f"{self.prog}: error: {self.failed} of {self.finished} {self.noun} failed, "
                    f"first {first_failure}; results in {self.where}{note}")
        return f"{summary}; results in {self.where}{note}{self._failed_tail()}"

    @property
    def nothing_finished_status(self) -> int:
        """Status of a batch without a finished run: 1 for an error, else ``128 + signum``."""
        return 1 if self.error else exit_status(self._signum())

    def nothing_finished(self) -> str:
        """The last line of a batch without a finished run (``where`` left unchanged)."""
        if self.error:
            return f"{self.prog}: error: {self.error}; no run finished, {self.where} left unchanged"
        return (f"{self.prog}: {cause(self._signum())} before any run finished; {self.where} "
                "left unchanged")

    def nothing_written(self) -> str:
        """The last line of a batch that writes all or nothing and wrote nothing."""
        if self.signum is not None:
            return f"{self.prog}: {cause(self.signum)}; nothing written"
        return f"{self.prog}: error: {self.error}; nothing written"

    def _signum(self) -> int:
        return self.signum if self.signum is not None else CTRL_C
