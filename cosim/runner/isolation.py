"""Every run in its own forked child process, so that a unit that crashes cannot take the batch
down; :class:`LocalRunner`, the local runner, keeps up to ``--workers`` such children at once.

A :class:`Child` forks (a few milliseconds: the child shares the parent's imported modules,
extracted FMUs and FMU instances copy-on-write), runs the spec in the child
(:func:`cosim.engine.dispatch.run_one`) and sends the pickled :class:`~cosim.common.types.RunResult`
back through a pipe. A child that dies without delivering a result (killed by a signal: SIGSEGV in
a unit's native code, SIGBUS from a truncated FMU binary, ...; or an ``exit`` inside a unit) becomes
a result with status ``error`` whose message names the unit, the FMI call and the time read from
the child's :mod:`cosim.engine.breadcrumb`, and the signal.

Every run has a wall-clock limit (:func:`run_time_limit`: ``RunSpec.run_timeout`` or, by default,
``max(60 s, 20 x`` the run's expected time at a conservative 1 ms per communication step``)``).
A child still running at the limit (an endless ``doStep``, a deadlock in a host library) is
killed, and the run ends in ``error`` with "timed out in <call> of <unit> at t = ..." read from
the breadcrumb; the batch goes on.

The process that forks (the batch, or a dask worker: :mod:`cosim.runner.cluster`) extracts the
system before forking and, after a run of a configuration succeeded in a child, instantiates its
FMUs once itself (:func:`warm`); later children inherit those fresh instances instead of
instantiating their own.
"""

from __future__ import annotations

import ctypes
import gc
import importlib
import importlib.util
import io
import math
import os
import pickle
import select
import signal
import sys
import time
from collections import deque
from collections.abc import Callable, Sequence
from contextlib import suppress

from cosim.common.signals import STOP, STOP_SIGNALS, StopFlag, signal_name
from cosim.common.types import ConfigError, RunResult, RunSpec
from cosim.engine import breadcrumb, dispatch, fmi
from cosim.runner.progress import progress_bar
from cosim.system.ssp import load_system

_WARM: set[tuple[str, str, tuple[str, ...]]] = set()


def _signal_name(signum: int) -> str:
    """``"SIGSEGV (Segmentation fault)"``: the name and the system's description of a signal."""
    desc = signal.strsignal(signum)
    return f"{signal_name(signum)} ({desc})" if desc else signal_name(signum)


def crash_message(spec: RunSpec, crumb: breadcrumb.Breadcrumb, how: str) -> str:
    """One line: which unit was in which call at which time when the child ended ``how``."""
    unit, call, step = crumb.read()
    who = unit or "the run"
    where = f" in {call}" if call else ""
    return f"{who}: the run's process {how}{where}{_when(spec, step)}"


def _when(spec: RunSpec, step: int) -> str:
    """`` at t = ...`` of a breadcrumb's step, or the phase before the first step."""
    return f" at t = {step * spec.step:.2f} s" if step >= 0 else " during set-up or initialization"


#: Smallest default wall-clock limit of a run [s]: covers loading and instantiating the FMUs of
#: a first run on a loaded machine, whatever the horizon.
RUN_TIMEOUT_FLOOR = 60.0
#: The default limit is this multiple of the run's expected wall time.
RUN_TIMEOUT_FACTOR = 20.0
#: Expected wall time per communication step [s] used for the default limit: conservative
#: (a 300-s run of the six-unit system takes about 2.5 s, 0.08 ms per step, on one core of the
#: development machine; 1 ms is a dozen times that, before the factor of 20).
RUN_TIMEOUT_STEP_COST = 1e-3


def run_time_limit(spec: RunSpec) -> float:
    """The wall-clock limit of ``spec``'s run [s]: ``spec.run_timeout`` if given, else
    ``max(RUN_TIMEOUT_FLOOR, RUN_TIMEOUT_FACTOR * n_steps * RUN_TIMEOUT_STEP_COST)`` (600 s for
    the 30 000 steps of a 300-s run)."""
    if spec.run_timeout is not None:
        return float(spec.run_timeout)
    try:
        steps = spec.n_steps()
    except Exception:  # a bad spec fails in the child, quickly
        steps = 0
    return max(RUN_TIMEOUT_FLOOR, RUN_TIMEOUT_FACTOR * steps * RUN_TIMEOUT_STEP_COST)


def timeout_message(spec: RunSpec, crumb: breadcrumb.Breadcrumb, limit: float) -> str:
    """One line: the run passed its wall-clock ``limit`` in which call of which unit, when."""
    unit, call, step = crumb.read()
    if call and unit:
        where = f" in {call} of {unit}"
    elif call or unit:
        where = f" in {call or unit}"
    else:
        where = ""
    return f"timed out{where}{_when(spec, step)} (wall-clock limit {limit:g} s, --run-timeout)"


_PR_SET_PDEATHSIG = 1


def _die_with_parent(parent: int) -> None:  # pragma: no cover - in the child
    """Have the kernel SIGKILL this child when the thread that forked it ends (Linux
    ``prctl(PR_SET_PDEATHSIG)``): a batch or dask worker that is killed, or shut down with its
    cluster, leaves no run child behind. That thread waits for the child in
    :meth:`LocalRunner.run`, so it cannot end earlier. Elsewhere a no-op."""
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(_PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0)
    except (OSError, AttributeError):
        return
    if os.getppid() != parent:  # the parent ended before the prctl: nobody waits for us
        os._exit(70)


#: Runs one forked child makes, one after the other, in a batch of several runs (the child then
#: takes the next spec through a pipe instead of a fresh fork; docs/benchmarks.md, "Campaign
#: runs": the fork, the pages it copies and the exit cost about a third of a campaign run).
#: A child that delivers an ``error`` result is not given another run, so a unit whose failure
#: leaves something broken behind takes no other run with it. ``1``: a fresh child per run.
RUNS_PER_CHILD = 50
#: Environment variable overriding :data:`RUNS_PER_CHILD` (a whole number >= 1).
RUNS_PER_CHILD_ENV = "HSVL1_RUNS_PER_CHILD"

_HEADER = 8  # bytes of the length that precedes every pickled message on the pipes
#: This process's ends of its children's pipes. A child closes them right after the fork: holding
#: the write end of another child's run pipe, it would keep that child from ever seeing the end.
_PARENT_FDS: set[int] = set()


def runs_per_child() -> int:
    """:data:`RUNS_PER_CHILD`, or the whole number >= 1 that :data:`RUNS_PER_CHILD_ENV` gives.

    Raises
    ------
    ConfigError
        If the variable is set to anything else.
    """
    raw = os.environ.get(RUNS_PER_CHILD_ENV, "").strip()
    if not raw:
        return RUNS_PER_CHILD
    try:
        n = int(raw)
    except ValueError:
        n = 0
    if n < 1:
        raise ConfigError(f"{RUNS_PER_CHILD_ENV}={raw!r}: expected a whole number of runs >= 1 "
                          "(1: a fresh process for every run)")
    return n


def _frame(obj: object) -> bytes:
    blob = pickle.dumps(obj, protocol=pickle.HIGHEST_PROTOCOL)
    return len(blob).to_bytes(_HEADER, "little") + blob


def _next_spec(task: io.BufferedReader) -> RunSpec | None:  # pragma: no cover - in the child
    """The next spec the parent sends, or None when it closed the pipe (no more runs)."""
    head = task.read(_HEADER)  # a buffered read returns short only at the end of the pipe
    if len(head) < _HEADER:
        return None
    n = int.from_bytes(head, "little")
    blob = task.read(n)
    return pickle.loads(blob) if len(blob) == n else None


def _child(spec: RunSpec, progress: bool, wfd: int, task_fd: int, parent: int
           ) -> None:  # pragma: no cover - in the child
    code = 0
    try:
        _die_with_parent(parent)
        for s in STOP_SIGNALS:  # a stop signal ends the child at once; the parent decides
            signal.signal(s, signal.SIG_DFL)
        task = os.fdopen(task_fd, "rb") if task_fd >= 0 else None
        with os.fdopen(wfd, "wb", closefd=True) as w:
            current: RunSpec | None = spec
            while current is not None:
                before = set(sys.modules)
                res = _run_one(current, progress)
                loaded = [(name, path) for name, module in list(sys.modules.items())
                          if name not in before
                          and isinstance(path := getattr(module, "__file__", None), str)]
                w.write(_frame((res, loaded)))
                w.flush()
                current = _next_spec(task) if task is not None else None
    except BaseException:  # noqa: BLE001 - the parent reports a child without a result
        code = 70
    finally:
        with suppress(Exception):
            sys.stderr.flush()
            sys.stdout.flush()
        os._exit(code)


def _run_one(spec: RunSpec, progress: bool) -> RunResult:  # pragma: no cover - in the child
    """The run, with its per-step bar if asked (``dispatch.run_one`` looked up at call time:
    tests replace it in the parent)."""
    if not progress:
        return dispatch.run_one(spec)
    with progress_bar(True, total=spec.n_steps(), desc=spec.name, unit="step",
                      mininterval=0.5) as bar:
        def tick(k: int) -> None:
            bar.update(k - bar.n)
        return dispatch.run_one(spec, tick)


class Child:
    """A forked child that makes one run, or up to ``runs`` one after the other: its pid, the
    read end of its result pipe, its breadcrumb and the deadline of the run in hand
    (:func:`run_time_limit`). :meth:`read` collects the pickled result, :meth:`result` says how
    the run ended; :meth:`next` gives the child another run, :meth:`finish` lets it go.

    Parameters
    ----------
    spec : RunSpec
        The first run (inherited through the fork).
    progress : bool
        The child draws the per-step tqdm bar on the inherited stderr.
    runs : int
        Runs this child may make (``1``: it ends after the first; otherwise it waits for the
        next spec on a second pipe, :meth:`next`).
    """

    def __init__(self, spec: RunSpec, progress: bool = False, runs: int = 1) -> None:
        _prepare(spec)  # temporary directories belong to this process, which removes them at exit
        self.progress = progress
        self.crumb = breadcrumb.fresh()
        #: The stop signal that killed the child (the batch is being stopped), else None.
        self.stopped_by: int | None = None
        #: ``(module name, file)`` of the modules the child imported (:func:`adopt`).
        self.loaded: list[tuple[str, str]] = []
        #: Further runs this child may be given.
        self.left = max(1, runs) - 1
        self._begin(spec)
        rfd, wfd = os.pipe()
        task_r, task_w = os.pipe() if self.left else (-1, -1)
        sys.stderr.flush()
        sys.stdout.flush()
        parent = os.getpid()
        # The parent's objects are frozen for the fork (gc.freeze, as the gc module's documentation
        # advises for fork without exec): the child's collections then skip them instead of
        # writing to every one of them, which copied the parent's pages into each child
        # (docs/benchmarks.md, "Campaign runs"). The parent's are collectable again at once.
        gc.freeze()
        pid = -1
        try:
            pid = os.fork()
        finally:
            if pid != 0:
                gc.unfreeze()
        if pid == 0:  # pragma: no cover - the child
            for fd in (rfd, task_w, *_PARENT_FDS):
                if fd >= 0:
                    with suppress(OSError):
                        os.close(fd)
            _child(spec, progress, wfd, task_r, parent)
        os.close(wfd)
        if task_r >= 0:
            os.close(task_r)
        self.pid, self.fd, self._task = pid, rfd, task_w
        _PARENT_FDS.update(fd for fd in (rfd, task_w) if fd >= 0)
        self._open = True
        self._reaped = False

    def _begin(self, spec: RunSpec) -> None:
        """The bookkeeping of a run about to start in this child."""
        self.spec = spec
        self.limit = run_time_limit(spec)
        self._buf = bytearray()
        self.deadline = time.monotonic() + self.limit

    def _close(self) -> None:
        if self._open:  # once: the number may belong to a newer pipe afterwards
            self._open = False
            _PARENT_FDS.discard(self.fd)
            os.close(self.fd)
        if self._task >= 0:
            _PARENT_FDS.discard(self._task)
            os.close(self._task)
            self._task = -1

    def _whole(self) -> bool:
        """A whole result message is in hand."""
        buf = self._buf
        return len(buf) >= _HEADER and len(buf) >= _HEADER + int.from_bytes(buf[:_HEADER],
                                                                             "little")

    @property
    def alive(self) -> bool:
        """The child delivered its result and may take another run (its pipe is open)."""
        return self._open and not self._reaped

    def read(self) -> bool:
        """Read what the pipe holds now; True when the run ended: at the end of the pipe (the
        child exited or died), or, for a child that may take further runs, once its whole
        result is in hand."""
        chunk = os.read(self.fd, 1 << 20)
        if chunk:
            self._buf += chunk
            return bool(self._task >= 0 and self._whole())
        self._close()
        return True

    def result(self) -> RunResult:
        """The run's result (after :meth:`read` returned True): its own, or ``error`` naming
        unit, call, time and signal if the child died without one (the child is reaped then; a
        stop signal also sets :attr:`stopped_by`)."""
        blob = self._buf
        if self._open and self._task >= 0 and self._whole():  # alive, result in hand
            return self._unpickle(blob)
        status = self._reap()
        if self.progress and not blob:  # the child's progress bar was left mid-line
            sys.stderr.write("\n")
        if os.WIFSIGNALED(status):
            sig = os.WTERMSIG(status)
            if sig in STOP_SIGNALS:  # a stop signal to the process group: the batch stops too
                self.stopped_by = sig
            return RunResult(self.spec, "error", message=crash_message(
                self.spec, self.crumb, f"was killed by {_signal_name(sig)}"))
        code = os.WEXITSTATUS(status)
        if code != 0 or not blob:
            return RunResult(self.spec, "error", message=crash_message(
                self.spec, self.crumb, f"exited with status {code} without a result"))
        return self._unpickle(blob)

    def _unpickle(self, blob: bytearray) -> RunResult:
        try:
            if len(blob) < _HEADER or len(blob) != _HEADER + int.from_bytes(blob[:_HEADER],
                                                                            "little"):
                raise ValueError(f"{len(blob)} bytes, not one whole message")
            res, self.loaded = pickle.loads(memoryview(blob)[_HEADER:])
            return res
        except Exception as exc:
            self.left = 0  # what else it sends cannot be trusted either
            return RunResult(self.spec, "error", message=f"the run's result could not be read "
                                                         f"({type(exc).__name__}: {exc})")

    def _reap(self) -> int:
        self._reaped = True
        return os.waitpid(self.pid, 0)[1]

    def next(self, spec: RunSpec) -> None:
        """Give the child (:attr:`alive`, :attr:`left` > 0) its next run. If it died meanwhile,
        its pipe ends and :meth:`result` says so for this run."""
        _prepare(spec)
        self.left -= 1
        self._begin(spec)
        self.crumb.ints[0] = -1  # the page of the last run: nothing recorded for this one yet
        self.crumb.ints[2] = -1
        data = memoryview(_frame(spec))
        with suppress(BrokenPipeError):
            while data:
                data = data[os.write(self._task, data):]

    def finish(self) -> None:
        """Let a child that delivered its result go: close its pipes and reap it (a stop signal
        that killed it meanwhile sets :attr:`stopped_by`)."""
        self._close()
        if not self._reaped:
            status = self._reap()
            if os.WIFSIGNALED(status) and os.WTERMSIG(status) in STOP_SIGNALS:
                self.stopped_by = os.WTERMSIG(status)

    def timed_out(self) -> RunResult:
        """Kill the child, which passed its deadline: ``error`` naming where it hangs."""
        message = timeout_message(self.spec, self.crumb, self.limit)
        self.kill()
        return RunResult(self.spec, "error", message=message)

    def kill(self) -> None:
        """Kill and reap the child; close the pipes if still open."""
        if not self._reaped:
            self._reaped = True
            _kill(self.pid)
        self._close()
        if self.progress:  # the killed child's progress bar was left mid-line
            sys.stderr.write("\n")


#: Longest wait [s] of the local runner between two looks at the stop flag and the deadlines.
POLL_S = 0.2


class LocalRunner:
    """Runs specs in forked children of this process, at most ``workers`` at a time.

    The loop waits on the children's pipes with :data:`POLL_S` timeouts; between waits it looks
    at ``stop`` (:data:`cosim.common.signals.STOP`) and at each child's deadline. A stop kills
    the children in hand and raises :class:`~cosim.common.signals.BatchInterrupt`; so does a
    child killed by a stop signal (one sent to the whole process group). After a run of a
    configuration succeeded, its FMUs are instantiated in this process once (:func:`warm`),
    so the children forked after it inherit fresh instances.

    Parameters
    ----------
    workers : int, optional
        Children at once (default: number of cores; 0: one).
    progress : bool
        A single run: the child's per-step bar; several: a bar over runs on stderr.
    stop : StopFlag, optional
        Polled between results; None: never stop (a dask worker, whose batch decides).
    """

    def __init__(self, workers: int | None = None, progress: bool = True,
                 stop: StopFlag | None = STOP) -> None:
        self.workers = workers
        self.progress = progress
        self.stop = stop

    def _check(self) -> None:
        if self.stop is not None:
            self.stop.raise_if_set()

    def _stopped(self, child: Child) -> None:
        """Record the stop signal that killed ``child`` (the batch is being stopped) and stop."""
        if child.stopped_by is not None and self.stop is not None:
            self.stop.record(child.stopped_by)
            self._check()

    @staticmethod
    def _hand_on(child: Child, res: RunResult, todo: deque[int]) -> int | None:
        """The next spec's index for a child that just delivered ``res``, taken from ``todo``;
        None (the child let go, :meth:`Child.finish`) if it died, failed, has made its runs or
        nothing is left."""
        if child.alive and res.status != "error" and child.left and todo:
            return todo.popleft()
        if child.alive:
            child.finish()
        return None

    def run(self, specs: Sequence[RunSpec],
            on_result: Callable[[RunResult], object] | None = None,
            keep: bool = True) -> list[RunResult]:
        """Run every spec; the results in the order of ``specs``, none if not ``keep``
        (:class:`cosim.runner.execution.Runner`)."""
        if not specs:
            return []
        self._check()
        n = max(1, min(self.workers or os.cpu_count() or 1, len(specs)))
        single = len(specs) == 1
        results: list[RunResult | None] = [None] * len(specs)
        todo = deque(range(len(specs)))
        running: dict[int, tuple[int, Child]] = {}
        poller = select.poll()

        runs = 1 if single else runs_per_child()

        def start(i: int) -> None:
            child = Child(specs[i], self.progress and single, runs)
            running[child.fd] = (i, child)
            poller.register(child.fd, select.POLLIN | select.POLLHUP | select.POLLERR)

        def ended(fd: int, res: RunResult) -> None:
            i, child = running[fd]
            j = self._hand_on(child, res, todo)
            if j is not None:
                child.next(specs[j])  # the same child, its next run
                running[fd] = (j, child)
            else:
                poller.unregister(fd)
                del running[fd]
            self._stopped(child)
            if res.status != "error" and todo:
                warm(res.spec)
                adopt(child.loaded)
            if keep:
                results[i] = res
            if on_result:
                on_result(res)
            bar.set_postfix_str(f"{res.spec.name}: {res.status}", refresh=False)
            bar.update(1)

        with progress_bar(self.progress and not single, total=len(specs), desc="runs",
                          unit="run") as bar:
            try:
                while todo or running:
                    self._check()
                    while todo and len(running) < n:
                        start(todo.popleft())
                    left = min(c.deadline for _, c in running.values()) - time.monotonic()
                    events = poller.poll(math.ceil(max(0.0, min(left, POLL_S)) * 1000))
                    self._check()
                    for fd, _ in events:
                        child = running[fd][1]
                        if child.read():
                            ended(fd, child.result())
                    now = time.monotonic()
                    for fd in [fd for fd, (_, c) in running.items() if now >= c.deadline]:
                        ended(fd, running[fd][1].timed_out())
            finally:
                for _, child in running.values():
                    child.kill()
        return [r for r in results if r is not None]


def run_isolated(spec: RunSpec, progress: bool = False) -> RunResult:
    """Run ``spec`` in a forked child (:class:`LocalRunner` with one spec): the child's result,
    or ``error`` naming unit, call, time and signal if the child died without one, or call, unit
    and time if it passed its wall-clock limit (:func:`run_time_limit`; the child is killed).
    Raises BatchInterrupt: :data:`~cosim.common.signals.STOP` was set, or the child was killed by
    a stop signal."""
    return LocalRunner(1, progress).run([spec])[0]


def _kill(pid: int) -> None:
    with suppress(ProcessLookupError):
        os.kill(pid, signal.SIGKILL)
    with suppress(ChildProcessError):
        os.waitpid(pid, 0)


def _prepare(spec: RunSpec) -> None:
    """Extract the system (and, for FMI, its FMUs: no binary is loaded) in this process, so that
    children share one copy and create no temporary directories of their own."""
    with suppress(Exception):  # the child reports it as the run's error
        if spec.engine == "direct":
            load_system(spec.ssp, require_fmus=False)
        else:
            fmi.describe(spec.ssp)


def adopt(loaded: Sequence[tuple[str, str]]) -> None:
    """Import here the modules a finished child imported, each only from the very file the
    child imported it from (a name this process would find elsewhere, or not at all, is
    skipped): the next children inherit them instead of importing them again. What one run
    imports the next one usually does too (a trim not in the solver cache, every seed of a
    scenario with random geometry, and the authority test of a lost run import
    ``scipy.optimize``, about 0.5 s of every child otherwise; docs/benchmarks.md)."""
    for name, path in loaded:
        if name in sys.modules:
            continue
        with suppress(Exception):  # the children import it on their own
            found = importlib.util.find_spec(name)
            if found is not None and found.origin == path:
                importlib.import_module(name)


def warm(spec: RunSpec) -> None:
    """Instantiate the FMUs of ``spec``'s configuration in this process (once); children then
    inherit fresh instances. Only called after a child ran the configuration without crashing."""
    key = (spec.engine, spec.ssp, tuple(sorted(spec.drop)))
    if spec.engine != "fmi" or key in _WARM:
        return
    _WARM.add(key)
    with suppress(Exception):  # children instantiate on their own
        engine = fmi.get_engine(spec.ssp, tuple(spec.drop))
        for c in engine.system.components:
            fmi.acquire_unit(c)
