"""Execute a list of runs, in parallel worker processes through dask.distributed.

:func:`execute` takes any list of :class:`~cosim.common.types.RunSpec` (the scenario matrix now, a
Monte-Carlo sample later) and returns one :class:`~cosim.common.types.RunResult` per spec, in the same
order. A run that fails (FMU error, worker crash) becomes a result with status ``error``; the others
go on. Each worker process keeps its FMU instances between runs (:mod:`cosim.engine.fmi`).

Every run executes in a forked child process (:mod:`cosim.runner.isolation`): a unit that crashes its
process (a signal in native code) ends only that run, as an ``error`` naming the unit, the FMI call,
the time and the signal. A single run without ``scheduler`` forks from this process and shows a
per-step progress bar; several runs start a ``LocalCluster`` (one single-threaded worker process per
core by default) or use an existing cluster given by its scheduler address, with a progress bar
over runs; each dask task forks its run from its worker. What goes through the scheduler is plain
data (``pickle.loads`` and bytes, :class:`cosim.runner.isolation.RemoteRun`), so the scheduler needs only
dask; the workers need an install of this project.

A cluster lost mid-batch (the scheduler dies or the connection to it breaks) is one batch-level
error, :class:`ClusterLost`, raised after the cluster is shut down: the results delivered before
went to ``on_result``; the runs that were in flight or never started get no result (they are not
failed runs). Every run has a wall-clock limit (:func:`cosim.runner.isolation.run_time_limit`).
"""

from __future__ import annotations

import hashlib
import logging
import operator
import os
import pickle
import signal
import threading
import uuid
import warnings
from multiprocessing import resource_tracker
from pathlib import Path
from typing import Callable, Sequence

from cosim.common import sigdefer
from cosim.common.sigdefer import INTERRUPTED, BatchInterrupt, deferred_sigint
from cosim.common.types import RunResult, RunSpec
from cosim.runner.isolation import ClusterRunner, RemoteRun, run_isolated
from cosim.runner.progress import progress_bar

log = logging.getLogger("cosim.runner.execution")


def install_interrupt_flag() -> None:
    """Make every stop signal (SIGINT, SIGTERM, SIGHUP) set :data:`INTERRUPTED` and raise
    :class:`~cosim.common.sigdefer.BatchInterrupt` (:func:`cosim.common.sigdefer.install_stop_handlers`).

    A KeyboardInterrupt raised while the main thread is inside dask's client machinery can be
    swallowed there; the loops below also stop when :data:`INTERRUPTED` is set, so one signal
    always ends the batch after at most the run in hand.
    """
    sigdefer.install_stop_handlers()


class ClusterLost(RuntimeError):
    """The dask cluster went away mid-batch (scheduler dead, connection broken); the message names
    it. The batch stops with the results it has (``state = failed``, :mod:`cosim.study.batches`)."""


def batch_error(exc: BaseException) -> str:
    """The one-line reason of a batch-level error for ``run_metadata.json`` / ``campaign.json``
    and the last line: :class:`ClusterLost` as its own message, others with their type."""
    text = str(exc) if isinstance(exc, ClusterLost) else f"{type(exc).__name__}: {exc}"
    return text.splitlines()[0] if text else type(exc).__name__


def _check_interrupted() -> None:
    if INTERRUPTED.is_set():
        raise BatchInterrupt(sigdefer.received() or signal.SIGINT)


def _run_in_process(specs: Sequence[RunSpec], progress: bool,
                    on_result: Callable[[RunResult], None] | None) -> list[RunResult]:
    results = []
    for spec in specs:
        res = run_isolated(spec, progress)
        if on_result:
            on_result(res)
        results.append(res)
        _check_interrupted()
    return results


class DaskSyncCancelFilter(logging.Filter):
    """Drop tornado's report of one known dask bug, keep every other record.

    ``distributed.utils.sync`` (distributed 2026.11.0) schedules its inner ``cancel()`` on the
    event loop when the waiting thread is interrupted; if the interrupt (our stop signal, raised
    as ``KeyboardInterrupt``) comes before the coroutine assigned its ``future``, ``cancel()``
    raises ``NameError: cannot access free variable 'future'`` and tornado logs it with a
    traceback under ``tornado.application``, while the batch is already stopping as it should.
    Only that record is dropped: a ``NameError`` about ``future`` whose innermost frame is a
    function ``cancel`` of ``distributed/utils.py``.
    """

    def filter(self, record: logging.LogRecord) -> bool:
        exc = record.exc_info[1] if record.exc_info else None
        if not (isinstance(exc, NameError) and "future" in str(exc)):
            return True
        tb = exc.__traceback__
        while tb is not None and tb.tb_next is not None:
            tb = tb.tb_next
        code = tb.tb_frame.f_code if tb is not None else None
        return not (code is not None and code.co_name == "cancel"
                    and Path(code.co_filename).parts[-2:] == ("distributed", "utils.py"))


_SYNC_CANCEL_FILTER = DaskSyncCancelFilter()


def _quiet_dask(level: int = logging.ERROR) -> None:
    """dask's loggers at ``level``: ERROR for a batch; CRITICAL once the scheduler is lost (the
    client logs its cancelled reconnection with a traceback while it is closed, and the batch
    reports the loss in its own last line)."""
    for name in ["distributed", *logging.root.manager.loggerDict]:
        if name == "distributed" or name.startswith("distributed."):
            logging.getLogger(name).setLevel(level)
    tornado_app = logging.getLogger("tornado.application")
    if _SYNC_CANCEL_FILTER not in tornado_app.filters:
        tornado_app.addFilter(_SYNC_CANCEL_FILTER)


def worker_failure(exc: BaseException) -> str:
    """One line for a task that raised on its worker instead of returning a result."""
    if isinstance(exc, ImportError) and getattr(exc, "name", None):
        top = str(exc.name).split(".")[0]
        if top in ("cosim", "hsvl1"):
            return (f"the dask worker cannot import {top!r} ({exc}); install this project on "
                    "every worker (cosim/README.md, 'Real clusters')")
    text = " ".join(str(exc).split())
    return f"worker failed: {type(exc).__name__}: {text}"


def _submit_shipped(client, specs: Sequence[RunSpec], tag: str) -> list:
    """Submit ``specs`` to an external cluster with each SSP scattered once as bytes
    (:class:`cosim.runner.isolation.ClusterRunner`); returns one future per spec."""
    runner = client.submit(pickle.loads, ClusterRunner().payload(), pure=False,
                           key=f"hsvl1-runner-{tag}")
    shipped: dict[str, tuple[object, str]] = {}
    futures = []
    for i, s in enumerate(specs):
        if s.ssp not in shipped:
            data = Path(s.ssp).read_bytes()
            digest = hashlib.sha256(data).hexdigest()
            shipped[s.ssp] = (client.scatter(data, hash=False), digest)
        fut, digest = shipped[s.ssp]
        futures.append(client.submit(operator.call, runner, pickle.dumps(s), fut, digest,
                                     pure=False, key=f"run-{s.name}-{i}-{tag}"))
    return futures


#: ``Client.status`` values of a client that lost its scheduler (it reconnects, or gave up).
_LOST_STATES = ("connecting", "closing", "closed", "failed")


def _lost_cluster(exc: BaseException, client: object, where: str) -> ClusterLost | None:
    """:class:`ClusterLost` if the failure ``exc`` of a future means the scheduler is gone (dask
    cancels every future with reason ``scheduler-connection-lost``), else None."""
    import asyncio
    import concurrent.futures

    cancelled = (asyncio.CancelledError, concurrent.futures.CancelledError, OSError)
    reason = getattr(exc, "reason", None)
    status = str(getattr(client, "status", "running"))
    if reason == "scheduler-connection-lost" or (
            isinstance(exc, cancelled) and status in _LOST_STATES):
        return ClusterLost(f"lost the connection to the dask scheduler {where}")
    return None


def _unpack(blob: object, spec: RunSpec) -> RunResult:
    """A worker's answer (pickled :class:`RunResult`) as a result."""
    if not isinstance(blob, (bytes, bytearray)):
        raise TypeError(f"unexpected answer of type {type(blob).__name__} from the worker")
    res = pickle.loads(blob)
    if not isinstance(res, RunResult):
        raise TypeError(f"unexpected answer {type(res).__name__} from the worker")
    return res


def execute(specs: Sequence[RunSpec], *, workers: int | None = None,
            scheduler: str | None = None, progress: bool = True,
            on_result: Callable[[RunResult], None] | None = None) -> list[RunResult]:
    """Run every spec and return the results in the order of ``specs``.

    Parameters
    ----------
    specs : sequence of RunSpec
    workers : int, optional
        Worker processes of the local cluster (default: number of cores, at most one per run).
    scheduler : str, optional
        Address of an existing dask scheduler (it needs only dask); its workers need an install
        of this project. The SSP is shipped to them as bytes (:class:`cosim.runner.isolation.ClusterRunner`).
    progress : bool
        Show a tqdm bar (per step for a single in-process run, per run otherwise) on stderr.
    on_result : callable, optional
        Called in this process with each result as soon as it arrives (used to write files
        incrementally, so that Ctrl-C keeps what finished).

    Raises
    ------
    KeyboardInterrupt
        (:class:`~cosim.common.sigdefer.BatchInterrupt` for SIGTERM/SIGHUP) Passed on after the cluster
        is shut down; results delivered so far went to ``on_result``.
    ClusterLost
        The scheduler went away mid-batch; results delivered so far went to ``on_result``.
    """
    specs = list(specs)
    if not specs:
        return []
    if scheduler is None and (len(specs) == 1 or workers == 0):
        return _run_in_process(specs, progress, on_result)
    from dask.distributed import Client, LocalCluster, as_completed  # lazy: ~1 s of start-up

    _quiet_dask()
    cluster = None
    if scheduler is None:
        n = max(1, min(workers or os.cpu_count() or 1, len(specs)))
        # Workers log at CRITICAL only: under load, a worker closing with the cluster can log
        # "Failed to communicate with scheduler during heartbeat" with a traceback after the
        # batch's results are in; a real failure reaches the master through its future.
        # The scheduler always opens an HTTP server (8787 by default, even without a dashboard)
        # and warns when another cluster holds that port; it then takes a free one, harmlessly.
        # A stop signal while the cluster starts is held back until it is up (a half-built
        # cluster cannot be closed; dask's atexit hook would then fail with a traceback after
        # the batch's last line), then the cluster is shut down and the signal passed on.
        # The worker processes (and the cluster's threads) start with Ctrl-C and SIGHUP blocked:
        # a terminal sends them to the whole process group, and the batch stops the workers.
        with warnings.catch_warnings(), deferred_sigint() as sig:
            warnings.filterwarnings("ignore", message=r"Port \d+ is already in use")
            with sigdefer.terminal_signals_kept_from_children(sig):
                _start_resource_tracker()
                cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                                       dashboard_address=None, silence_logs=logging.CRITICAL)
                client = Client(cluster)
        if sig.received:
            _close_quietly(client, cluster)
            raise BatchInterrupt(sig.signum or signal.SIGINT)
    else:
        client = Client(scheduler, timeout="10s")
    results: list[RunResult | None] = [None] * len(specs)
    try:
        tag = uuid.uuid4().hex[:8]
        if scheduler is None:  # local workers read the SSP where it is
            futures = [client.submit(pickle.loads, RemoteRun(s).payload(), pure=False,
                                     key=f"run-{s.name}-{i}-{tag}") for i, s in enumerate(specs)]
        else:  # an external cluster: ship the SSP(s) once, as data
            futures = _submit_shipped(client, specs, tag)
        where = {f.key: i for i, f in enumerate(futures)}
        address = scheduler if scheduler is not None else "of the local cluster"
        with progress_bar(progress, total=len(specs), desc="runs", unit="run") as bar:
            for fut in as_completed(futures):
                i = where[fut.key]
                try:
                    res = _unpack(fut.result(), specs[i])
                except Exception as exc:  # worker died, task lost, project not installed ...
                    lost = _lost_cluster(exc, client, address)
                    if lost is not None:  # not this run's failure: the batch's
                        raise lost from None
                    res = RunResult(specs[i], "error", message=worker_failure(exc))
                results[i] = res
                if on_result:
                    on_result(res)
                bar.set_postfix_str(f"{res.spec.name}: {res.status}", refresh=False)
                bar.update(1)
                _check_interrupted()
    except ClusterLost:
        _quiet_dask(logging.CRITICAL)  # its reconnection attempts, cancelled by the close
        _close_quietly(client, cluster)
        raise
    except BaseException:
        _close_quietly(client, cluster)
        raise
    stopped = _close_quietly(client, cluster)
    if stopped is not None:  # the signal came while the cluster closed: the batch stops here
        raise BatchInterrupt(stopped)
    return [r for r in results if r is not None]


def _start_resource_tracker() -> None:
    """Start multiprocessing's resource tracker, which dask's spawned workers use, inside
    :func:`cosim.common.sigdefer.terminal_signals_kept_from_children`, and renew the block.

    Started there it inherits SIGHUP blocked: a hang-up sent to the process group killed it, and
    the tracker started in its place printed ``KeyError`` tracebacks for the names it had never
    seen. Its start unblocks SIGINT and SIGTERM in the calling thread
    (``resource_tracker.ensure_running``), hence the renewed block. A signal in that instant
    reaches the deferred handler of the caller.
    """
    resource_tracker.ensure_running()
    if threading.current_thread() is threading.main_thread():
        signal.pthread_sigmask(signal.SIG_BLOCK, sigdefer.TERMINAL_SIGNALS)


def _close_quietly(client: object, cluster: object | None) -> int | None:
    """Close the client, then the local cluster, whatever happens on the way; returns the stop
    signal received meanwhile (None: none).

    A stop signal (Ctrl-C, SIGTERM, SIGHUP) while closing must not cut the cluster's shutdown
    short (a half-closed cluster's workers outlive the batch, and dask's atexit hook prints a
    traceback after the batch's last line): it is held back (:func:`cosim.common.sigdefer.deferred_sigint`)
    until both are closed, and recorded in :data:`INTERRUPTED`.
    """
    with deferred_sigint() as sig:
        for thing in (client, cluster):
            if thing is None:
                continue
            try:
                thing.close(timeout=10)  # type: ignore[attr-defined]
            except Exception:  # a lost scheduler or a dying worker: nothing left to save
                pass
    return sig.signum
