"""Every run in its own forked child process, so that a unit that crashes cannot take the batch down.

:func:`run_isolated` forks (a few milliseconds: the child shares the parent's imported modules,
extracted FMUs and, in a dask worker, its FMU instances copy-on-write), runs the spec in the child
(:func:`cosim.engine.dispatch.run_one`) and receives the pickled :class:`~cosim.common.types.RunResult`
through a pipe. A child that dies without delivering a result (killed by a signal: SIGSEGV in a
unit's native code, SIGBUS from a truncated FMU binary, ...; or an ``exit`` inside a unit) becomes
a result with status ``error`` whose message names the unit, the FMI call and the time read from
the child's :mod:`cosim.engine.breadcrumb`, and the signal.

Every run has a wall-clock limit (:func:`run_time_limit`: ``RunSpec.run_timeout`` or, by default,
``max(60 s, 20 x`` the run's expected time at a conservative 1 ms per communication step``)``).
A child still running at the limit (an endless ``doStep``, a deadlock in a host library) is
killed, and the run ends in ``error`` with "timed out in <call> of <unit> at t = ..." read from
the breadcrumb; the batch goes on.

In a dask worker (:func:`run_in_worker`) the parent extracts the system before forking and, after
a first run of a configuration succeeded in a child, instantiates its FMUs once in the worker
process itself; later children inherit those fresh instances instead of instantiating their own.
"""

from __future__ import annotations

import ctypes
import hashlib
import math
import os
import pickle
import select
import signal
import stat
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

from cosim.common.sigdefer import STOP_SIGNALS, BatchInterrupt
from cosim.common.types import RunResult, RunSpec
from cosim.engine import breadcrumb, dispatch, fmi
from cosim.runner.progress import progress_bar
from cosim.system.ssp import load_system

_WARM: set[tuple[str, str, tuple[str, ...]]] = set()


def _signal_name(signum: int) -> str:
    try:
        name = signal.Signals(signum).name
    except ValueError:
        name = f"signal {signum}"
    desc = signal.strsignal(signum) or ""
    return f"{name} ({desc})" if desc else name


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
    :func:`run_isolated`, so it cannot end earlier. Elsewhere a no-op."""
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(_PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0)
    except (OSError, AttributeError):
        return
    if os.getppid() != parent:  # the parent ended before the prctl: nobody waits for us
        os._exit(70)


def _child(spec: RunSpec, progress: bool, wfd: int, parent: int
           ) -> None:  # pragma: no cover - in the child
    code = 0
    try:
        _die_with_parent(parent)
        for s in STOP_SIGNALS:  # SIGINT raises (exit 130); SIGTERM/SIGHUP end the child at once
            if s != signal.SIGINT:
                signal.signal(s, signal.SIG_DFL)
        if progress:  # dispatch.run_one looked up at call time: tests replace it in the parent
            with progress_bar(True, total=spec.n_steps(), desc=spec.name, unit="step",
                               mininterval=0.5) as bar:
                def tick(k: int) -> None:
                    bar.update(k - bar.n)
                res = dispatch.run_one(spec, tick)
        else:
            res = dispatch.run_one(spec)
        blob = pickle.dumps(res, protocol=pickle.HIGHEST_PROTOCOL)
        with os.fdopen(wfd, "wb", closefd=True) as w:
            w.write(blob)
    except KeyboardInterrupt:
        code = 130
    except BaseException:  # noqa: BLE001 - the parent reports a child without a result
        code = 70
    finally:
        try:
            sys.stderr.flush()
            sys.stdout.flush()
        except Exception:
            pass
        os._exit(code)


def run_isolated(spec: RunSpec, progress: bool = False) -> RunResult:
    """Run ``spec`` in a forked child; never raises except KeyboardInterrupt.

    Parameters
    ----------
    spec : RunSpec
    progress : bool
        Show the per-step tqdm bar (drawn by the child on the inherited stderr).

    Returns
    -------
    RunResult
        The child's result, or status ``error`` naming unit, call, time and signal if the child
        died without one, or naming call, unit and time if it passed its wall-clock limit
        (:func:`run_time_limit`; the child is then killed).
    """
    _prepare(spec)  # temporary directories belong to this process, which removes them at exit
    limit = run_time_limit(spec)
    crumb = breadcrumb.fresh()
    rfd, wfd = os.pipe()
    sys.stderr.flush()
    sys.stdout.flush()
    parent = os.getpid()
    pid = os.fork()
    if pid == 0:  # pragma: no cover - the child
        os.close(rfd)
        _child(spec, progress, wfd, parent)
    os.close(wfd)
    try:
        try:
            blob, finished = _receive(rfd, time.monotonic() + limit)
        finally:
            os.close(rfd)
        if not finished:  # past the limit: the breadcrumb says where it hangs
            message = timeout_message(spec, crumb, limit)
            _kill(pid)
            if progress:
                sys.stderr.write("\n")
            return RunResult(spec, "error", message=message)
        _, status = os.waitpid(pid, 0)
    except BaseException:
        _kill(pid)
        if progress:  # the killed child's progress bar was left mid-line
            sys.stderr.write("\n")
        raise
    if progress and not blob:  # the child's progress bar was left mid-line
        sys.stderr.write("\n")
    if os.WIFSIGNALED(status):
        sig = os.WTERMSIG(status)
        if sig in STOP_SIGNALS:  # a stop signal to the process group: the batch stops too
            raise BatchInterrupt(sig)
        return RunResult(spec, "error", message=crash_message(
            spec, crumb, f"was killed by {_signal_name(sig)}"))
    code = os.WEXITSTATUS(status)
    if code == 130:
        raise KeyboardInterrupt
    if code != 0 or not blob:
        return RunResult(spec, "error", message=crash_message(
            spec, crumb, f"exited with status {code} without a result"))
    try:
        return pickle.loads(blob)
    except Exception as exc:
        return RunResult(spec, "error", message=f"the run's result could not be read "
                                                f"({type(exc).__name__}: {exc})")


def _receive(rfd: int, deadline: float) -> tuple[bytes, bool]:
    """Read the pipe ``rfd`` until end of file or ``deadline`` (``time.monotonic``); returns the
    bytes read and whether the end of file was reached in time."""
    chunks: list[bytes] = []
    poller = select.poll()
    poller.register(rfd, select.POLLIN | select.POLLHUP | select.POLLERR)
    while True:
        left = deadline - time.monotonic()
        if left <= 0:
            return b"".join(chunks), False
        if not poller.poll(math.ceil(min(left, 1.0) * 1000)):
            continue
        chunk = os.read(rfd, 1 << 20)
        if not chunk:
            return b"".join(chunks), True
        chunks.append(chunk)


def _kill(pid: int) -> None:
    try:
        os.kill(pid, signal.SIGKILL)
    except ProcessLookupError:
        pass
    try:
        os.waitpid(pid, 0)
    except ChildProcessError:
        pass


def _prepare(spec: RunSpec) -> None:
    """Extract the system (and, for FMI, its FMUs: no binary is loaded) in this process, so that
    children share one copy and create no temporary directories of their own."""
    try:
        if spec.engine == "direct":
            load_system(spec.ssp, require_fmus=False)
        else:
            fmi.describe(spec.ssp)
    except Exception:  # the child reports it as the run's error
        pass


def _warm(spec: RunSpec) -> None:
    """Instantiate the FMUs of ``spec``'s configuration in this process (once); children then
    inherit fresh instances. Only called after a child ran the configuration without crashing."""
    key = (spec.engine, spec.ssp, tuple(sorted(spec.drop)))
    if spec.engine != "fmi" or key in _WARM:
        return
    _WARM.add(key)
    try:
        engine = fmi.get_engine(spec.ssp, tuple(spec.drop))
        for c in engine.system.components:
            fmi.acquire_unit(c)
    except Exception:  # children instantiate on their own
        pass


def run_in_worker(spec: RunSpec) -> bytes:
    """What a dask task runs: :func:`run_isolated`, result pickled (plain bytes for the cluster)."""
    res = run_isolated(spec)
    if res.status != "error":
        _warm(spec)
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
        tmp = folder / f".{target.name}.{os.getpid()}.tmp"
        tmp.write_bytes(data)
        os.replace(tmp, target)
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


class ClusterRunner:
    """Runs specs on the workers of an external cluster with the SSP shipped as data.

    Submitted as ``client.submit(pickle.loads, ClusterRunner().payload())`` once per batch; each
    run is then ``client.submit(operator.call, runner, RemoteRun(spec).payload(), ssp, digest)``
    with ``ssp`` a scattered future of the SSP's bytes. The scheduler sees only builtins
    (``pickle.loads``, ``operator.call``), bytes and futures, so it needs nothing but dask; a
    worker needs only an install of this project (no shared file system, no copy of the SSP).
    """

    def __call__(self, spec_payload: bytes, ssp: bytes, digest: str) -> bytes:
        """Run one spec (pickled :class:`RunSpec`) against the shipped SSP; pickled result."""
        spec = pickle.loads(spec_payload)
        if isinstance(spec, bytes):  # RemoteRun payloads unpickle to the worker's answer
            raise TypeError("ClusterRunner takes a pickled RunSpec")
        local = replace(spec, ssp=_materialize(ssp, digest, spec.ssp))
        res = run_isolated(local)
        if res.status != "error":
            _warm(local)
        res.spec = spec  # report the spec as the user gave it
        return pickle.dumps(res, protocol=pickle.HIGHEST_PROTOCOL)

    def payload(self) -> bytes:
        """Pickled self (unpickled on a worker by ``pickle.loads``)."""
        return pickle.dumps(self, protocol=pickle.HIGHEST_PROTOCOL)


class RemoteRun:
    """A run as plain data for a dask scheduler: ``pickle.loads(bytes)`` on a worker *calls*
    :func:`run_in_worker` (via ``__reduce__``), so the scheduler handles only the builtin
    ``pickle.loads`` and bytes and needs nothing but dask installed.

    Parameters
    ----------
    spec : RunSpec
    """

    def __init__(self, spec: RunSpec) -> None:
        self.spec = spec

    def __reduce__(self) -> tuple[Any, tuple[Any, ...]]:
        return (run_in_worker, (self.spec,))

    def payload(self) -> bytes:
        """The bytes to submit as ``client.submit(pickle.loads, payload)``."""
        return pickle.dumps(self, protocol=pickle.HIGHEST_PROTOCOL)
