"""The dask runner: runs on an existing dask cluster (``--scheduler ADDRESS``).

:class:`DaskRunner` submits one task per spec; each task forks its run from its worker
(:func:`run_shipped`, :class:`cosim.runner.isolation.LocalRunner` with one spec). What goes through
the scheduler is plain data, so the scheduler needs only dask: the task function is shipped
once per batch as ``client.submit(pickle.loads, pickle.dumps(run_shipped))`` (a function pickled
by reference, resolved on a worker), each run is ``operator.call`` of that future on the pickled
:class:`~cosim.common.types.RunSpec`, the SSP's bytes (scattered once) and their sha256; the
answer is the pickled :class:`~cosim.common.types.RunResult`. The workers need an install of this
project, nothing else (cosim/README.md, "Real clusters").

The client waits for the results with :data:`POLL_S` timeouts and looks at the stop flag
(:data:`cosim.common.signals.STOP`) between them. A cluster lost mid-batch (the scheduler dies or
the connection to it breaks) is one batch-level error, :class:`ClusterLost`, raised after the
client is closed: the results delivered before went to ``on_result``; the runs that were in
flight or never started get no result (they are not failed runs).
"""

from __future__ import annotations

import hashlib
import logging
import operator
import os
import pickle
import queue
import stat
import tempfile
import time
import uuid
from collections.abc import Callable, Sequence
from contextlib import suppress
from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

from cosim.common.files import atomic_write
from cosim.common.types import RunResult, RunSpec
from cosim.runner.isolation import LocalRunner, warm
from cosim.runner.progress import dashboard_wanted, progress_bar, say

if TYPE_CHECKING:
    from cosim.common.signals import StopFlag

#: Longest wait [s] for the next result between two looks at the stop flag.
POLL_S = 0.2
#: ``Client.status`` values of a client that lost its scheduler (it reconnects, or gave up).
_LOST_STATES = ("connecting", "closing", "closed", "failed")


class ClusterLost(RuntimeError):
    """The dask cluster went away mid-batch (scheduler dead, connection broken); the message names
    it. The batch stops with the results it has (``state = failed``, :mod:`cosim.study.batches`)."""


def quiet_dask(level: int = logging.ERROR) -> None:
    """dask's loggers at ``level``: ERROR for a batch; CRITICAL once the scheduler is lost (the
    client logs its cancelled reconnection with a traceback while it is closed, and the batch
    reports the loss in its own last line)."""
    for name in ["distributed", *logging.root.manager.loggerDict]:
        if name == "distributed" or name.startswith("distributed."):
            logging.getLogger(name).setLevel(level)


def worker_failure(exc: BaseException) -> str:
    """One line for a task that raised on its worker instead of returning a result."""
    if isinstance(exc, ImportError) and getattr(exc, "name", None):
        top = str(exc.name).split(".")[0]
        if top in ("cosim", "hsvl1"):
            return (f"the dask worker cannot import {top!r} ({exc}); install this project on "
                    "every worker (cosim/README.md, 'Real clusters')")
    text = " ".join(str(exc).split())
    return f"worker failed: {type(exc).__name__}: {text}"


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


# -- on a worker ---------------------------------------------------------------------------------

def run_shipped(spec_payload: bytes, ssp: bytes, digest: str) -> bytes:
    """What a dask task runs: the pickled spec against the shipped SSP, in a forked child of the
    worker; the pickled result (reported with the spec as the user gave it)."""
    spec = pickle.loads(spec_payload)
    local = replace(spec, ssp=_materialize(ssp, digest, spec.ssp))
    res = LocalRunner(1, progress=False, stop=None).run([local])[0]
    if res.status != "error":
        warm(local)
    res.spec = spec
    return pickle.dumps(res, protocol=pickle.HIGHEST_PROTOCOL)


def _materialize(data: bytes, digest: str, name: str) -> str:
    """The shipped SSP as a file on this worker (content-addressed, written once per worker;
    a file there is reused only if it holds exactly ``data``)."""
    folder = Path(tempfile.gettempdir()) / f"hsvl1-shipped-{os.getuid()}"
    folder.mkdir(mode=0o700, exist_ok=True)
    target = folder / f"{digest[:16]}-{Path(name).name}"
    if not _holds(target, data):
        if hashlib.sha256(data).hexdigest() != digest:
            raise ValueError(f"the SSP {name} arrived damaged (checksum mismatch)")
        atomic_write(target, data)
    return str(target)


def _holds(path: Path, data: bytes) -> bool:
    """Whether the regular file ``path`` holds exactly ``data`` (size first, then content)."""
    try:
        st = os.lstat(path)
        if not stat.S_ISREG(st.st_mode) or st.st_size != len(data):
            return False
        with open(path, "rb") as f:
            return f.read(len(data) + 1) == data
    except OSError:
        return False


# -- on the client -------------------------------------------------------------------------------

def _unpack(blob: object) -> RunResult:
    """A worker's answer (pickled :class:`RunResult`) as a result."""
    if not isinstance(blob, bytes | bytearray):
        raise TypeError(f"unexpected answer of type {type(blob).__name__} from the worker")
    res = pickle.loads(blob)
    if not isinstance(res, RunResult):
        raise TypeError(f"unexpected answer {type(res).__name__} from the worker")
    return res


class DaskRunner:
    """Runs specs on the workers of the dask scheduler at ``scheduler`` (module docstring).

    Parameters
    ----------
    scheduler : str
        Address of the scheduler (checked beforehand by :mod:`cosim.cli.validation`).
    progress : bool
        A bar over runs on stderr.
    stop : StopFlag
        Polled between results (:data:`cosim.common.signals.STOP`).
    """

    def __init__(self, scheduler: str, stop: StopFlag, progress: bool = True) -> None:
        self.scheduler = scheduler
        self.progress = progress
        self.stop = stop

    def _submit(self, client: Any, specs: Sequence[RunSpec]) -> list[Any]:
        """One future per spec, each SSP scattered once as bytes."""
        tag = uuid.uuid4().hex[:8]
        fn = client.submit(pickle.loads, pickle.dumps(run_shipped), pure=False,
                           key=f"hsvl1-runner-{tag}")
        shipped: dict[str, tuple[Any, str]] = {}
        futures = []
        for i, s in enumerate(specs):
            if s.ssp not in shipped:
                data = Path(s.ssp).read_bytes()
                shipped[s.ssp] = (client.scatter(data, hash=False),
                                  hashlib.sha256(data).hexdigest())
            ssp, digest = shipped[s.ssp]
            futures.append(client.submit(operator.call, fn, pickle.dumps(s), ssp, digest,
                                         pure=False, key=f"run-{s.name}-{i}-{tag}"))
        return futures

    def run(self, specs: Sequence[RunSpec],
            on_result: Callable[[RunResult], object] | None = None,
            keep: bool = True) -> list[RunResult]:
        """Run every spec; the results in the order of ``specs``, none if not ``keep``
        (:class:`cosim.runner.execution.Runner`).

        Raises
        ------
        BatchInterrupt
            The stop flag was set; results delivered so far went to ``on_result``.
        ClusterLost
            The scheduler went away mid-batch; results delivered so far went to ``on_result``.
        """
        if not specs:
            return []
        self.stop.raise_if_set()
        from dask.distributed import Client  # lazy: ~1 s of start-up

        quiet_dask()
        t0 = time.perf_counter()
        client = Client(self.scheduler, timeout="10s")
        say(f"connected to the dask scheduler {self.scheduler} in "
            f"{time.perf_counter() - t0:.1f} s")
        if dashboard_wanted():
            say(f"dask dashboard: {client.dashboard_link or 'none (the scheduler serves none)'}",
                asked=True)
        results: list[RunResult | None] = [None] * len(specs)
        try:
            self.stop.raise_if_set()
            futures = self._submit(client, specs)
            where = {f.key: i for i, f in enumerate(futures)}
            done: queue.SimpleQueue[Any] = queue.SimpleQueue()
            for f in futures:
                f.add_done_callback(done.put)
            with progress_bar(self.progress, total=len(specs), desc="runs", unit="run") as bar:
                for _ in specs:
                    fut = self._next(done)
                    i = where[fut.key]
                    res = self._result(fut, specs[i], client)
                    if keep:
                        results[i] = res
                    if on_result:
                        on_result(res)
                    bar.set_postfix_str(f"{res.spec.name}: {res.status}", refresh=False)
                    bar.update(1)
        except ClusterLost:
            quiet_dask(logging.CRITICAL)  # its reconnection attempts, cancelled by the close
            raise
        finally:
            with suppress(Exception):  # a lost scheduler or a dying worker: nothing to save
                client.close(timeout=10)
        return [r for r in results if r is not None]

    def _next(self, done: queue.SimpleQueue[Any]) -> Any:
        """The next finished future; looks at the stop flag at least every :data:`POLL_S`."""
        while True:
            self.stop.raise_if_set()
            try:
                fut = done.get(timeout=POLL_S)
            except queue.Empty:
                continue
            self.stop.raise_if_set()
            return fut

    def _result(self, fut: Any, spec: RunSpec, client: Any) -> RunResult:
        try:
            return _unpack(fut.result())
        except Exception as exc:  # worker died, task lost, project not installed ...
            lost = _lost_cluster(exc, client, self.scheduler)
            if lost is not None:  # not this run's failure: the batch's
                raise lost from None
            return RunResult(spec, "error", message=worker_failure(exc))
