"""Execute a list of runs: the :class:`Runner` interface, :func:`pick_runner` and :func:`execute`.

:func:`execute` takes any list of :class:`~cosim.common.types.RunSpec` (the scenario matrix, a
Monte-Carlo sample, the levels of a margin search) and returns one
:class:`~cosim.common.types.RunResult` per spec, in the same order. A run that fails (FMU error,
crash of its process, time limit) becomes a result with status ``error``; the others go on.

Two runners implement :class:`Runner`:

- :class:`cosim.runner.isolation.LocalRunner` (no ``scheduler``): every run in a forked child of
  this process, up to ``workers`` at a time (default: one per core).
- :class:`cosim.runner.cluster.DaskRunner` (``scheduler`` given): the runs on the workers of an
  existing dask cluster, each forked from its worker.

:func:`pick_runner` returns one, :func:`execute` runs the specs on it. Both runners poll the stop
flag (:data:`cosim.common.signals.STOP`) between results and, once it is set, end their children
or close their client and raise :class:`~cosim.common.signals.BatchInterrupt` (cosim/README.md,
"How a run is executed").
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Protocol

from cosim.common.signals import STOP
from cosim.common.types import RunResult, RunSpec
from cosim.runner.cluster import ClusterLost, DaskRunner
from cosim.runner.isolation import LocalRunner

__all__ = ["ClusterLost", "Runner", "batch_error", "execute", "pick_runner"]


class Runner(Protocol):
    """Something that runs a list of specs."""

    def run(self, specs: Sequence[RunSpec],
            on_result: Callable[[RunResult], object] | None = None,
            keep: bool = True) -> list[RunResult]:
        """Run every spec and return the results in the order of ``specs``; ``on_result`` gets
        each result in this process as soon as it arrives. No spec: nothing is started. With
        ``keep`` false the results go to ``on_result`` only and none is returned (a campaign of
        many runs then holds no result it has written: about 11 kB each).

        Raises
        ------
        BatchInterrupt
            A stop signal was recorded (before the first run too); the runs in hand are ended
            first.
        """
        ...


def batch_error(exc: BaseException) -> str:
    """The one-line reason of a batch-level error for ``run_metadata.json`` / ``campaign.json``
    and the last line: :class:`ClusterLost` as its own message, others with their type."""
    text = str(exc) if isinstance(exc, ClusterLost) else f"{type(exc).__name__}: {exc}"
    return text.splitlines()[0] if text else type(exc).__name__


def pick_runner(workers: int | None = None, scheduler: str | None = None,
                progress: bool = True) -> Runner:
    """The local runner (no ``scheduler``) or the dask runner (parameters: :func:`execute`)."""
    return (LocalRunner(workers, progress, STOP) if scheduler is None
            else DaskRunner(scheduler, STOP, progress))


def execute(specs: Sequence[RunSpec], *, workers: int | None = None,
            scheduler: str | None = None, progress: bool = True,
            on_result: Callable[[RunResult], object] | None = None,
            keep: bool = True) -> list[RunResult]:
    """Run every spec on :func:`pick_runner`'s runner; the results in the order of ``specs``
    (none with ``keep`` false: :meth:`Runner.run`).

    ``workers``: runs at once on this machine (default: number of cores, at most one per run).
    ``scheduler``: address of an existing dask scheduler (it needs only dask; its workers an
    install of this project, the SSP is shipped as bytes: :mod:`cosim.runner.cluster`).
    ``progress``: a tqdm bar on stderr (per step for a single local run, per run otherwise).
    ``on_result``: called in this process with each result as soon as it arrives (to write files
    incrementally, so that a stop keeps what finished).

    Raises
    ------
    BatchInterrupt, ClusterLost
        A stop signal (:data:`cosim.common.signals.STOP`), the scheduler gone mid-batch; the
        results delivered so far went to ``on_result``.
    """
    return pick_runner(workers, scheduler, progress).run(list(specs), on_result, keep)
