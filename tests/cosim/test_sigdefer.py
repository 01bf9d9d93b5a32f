"""The stop-signal mechanism (:mod:`cosim.common.sigdefer`): SIGINT, SIGTERM and SIGHUP raise, defer
and report alike; the exit status is ``128 + signum``."""

from __future__ import annotations

import os
import signal

import pytest

from cosim.common import sigdefer
from cosim.common.sigdefer import BatchInterrupt, deferred_sigint


@pytest.fixture
def handlers():
    """Restore the handlers of the stop signals and forget received signals after the test."""
    saved = {s: signal.getsignal(s) for s in sigdefer.STOP_SIGNALS}
    yield
    for s, h in saved.items():
        signal.signal(s, h)
    sigdefer.reset()


@pytest.mark.parametrize("signum, status, cause, title", [
    (signal.SIGINT, 130, "interrupted", "Interrupted (Ctrl-C)"),
    (signal.SIGTERM, 143, "terminated (SIGTERM)", "Terminated (SIGTERM)"),
    (signal.SIGHUP, 129, "terminated (SIGHUP)", "Terminated (SIGHUP)")])
def test_wording_and_status(signum, status, cause, title):
    assert sigdefer.exit_status(signum) == status and sigdefer.is_stop_status(status)
    assert sigdefer.cause(signum) == cause
    assert sigdefer.title(signal.Signals(signum).name) == title
    assert sigdefer.signum_of(BatchInterrupt(signum)) == signum


def test_plain_keyboard_interrupt_and_old_records_mean_ctrl_c():
    assert sigdefer.signum_of(KeyboardInterrupt()) == signal.SIGINT
    assert sigdefer.title(None) == "Interrupted (Ctrl-C)"
    assert not sigdefer.is_stop_status(1) and not sigdefer.is_stop_status(2)
    assert isinstance(BatchInterrupt(signal.SIGTERM), KeyboardInterrupt)


@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGHUP, signal.SIGINT])
def test_installed_handler_raises_and_records(handlers, signum):
    sigdefer.install_stop_handlers()
    with pytest.raises(BatchInterrupt) as info:
        os.kill(os.getpid(), signum)
        signal.sigtimedwait([], 0)  # let the handler run (it runs between bytecodes)
    assert info.value.signum == signum
    assert sigdefer.received() == signum and sigdefer.INTERRUPTED.is_set()


def test_first_signal_wins_until_reset(handlers):
    sigdefer.note(signal.SIGTERM)
    sigdefer.note(signal.SIGINT)
    assert sigdefer.received() == signal.SIGTERM
    sigdefer.reset()
    assert sigdefer.received() is None and not sigdefer.INTERRUPTED.is_set()


def test_deferred_block_records_sigterm_and_restores_the_handler(handlers):
    sigdefer.install_stop_handlers()
    before = signal.getsignal(signal.SIGTERM)
    with deferred_sigint() as sig:
        os.kill(os.getpid(), signal.SIGHUP)
        os.kill(os.getpid(), signal.SIGTERM)
        signal.sigtimedwait([], 0)
        assert sig.received and sig.signum == signal.SIGHUP   # the first one
    assert signal.getsignal(signal.SIGTERM) is before
    assert sigdefer.received() == signal.SIGHUP


_EARLY = r"""
import os, signal, sys, weakref
from cosim.common.sigdefer import install_early
install_early("prog")
how = sys.argv[1]
if how == "plain":
    os.kill(os.getpid(), signal.SIGTERM)
elif how == "weakref callback":      # what Python reports as "Exception ignored"
    class Obj:
        pass
    obj = Obj()
    ref = weakref.ref(obj, lambda r: os.kill(os.getpid(), signal.SIGTERM))
    del obj
elif how == "except BaseException":
    try:
        os.kill(os.getpid(), signal.SIGTERM)
    except BaseException:
        pass
elif how == "constant folding":      # the AST optimizer clears what a handler raises
    signal.signal(signal.SIGVTALRM, lambda s, f: os.kill(os.getpid(), signal.SIGTERM))
    src = "\n".join(f"v{i} = [{i}, ({i}, 'x')]" for i in range(5000)) + "\nM = 2**31 - 1\n"
    signal.setitimer(signal.ITIMER_VIRTUAL, 0.001)   # CPU time: fires inside the parse
    compile(src, "m", "exec")
elif how == "two signals":           # SIGHUP, then SIGTERM while the exit unwinds
    both = {signal.SIGHUP, signal.SIGTERM}
    signal.pthread_sigmask(signal.SIG_BLOCK, both)
    os.kill(os.getpid(), signal.SIGTERM)
    os.kill(os.getpid(), signal.SIGHUP)
    try:
        signal.pthread_sigmask(signal.SIG_UNBLOCK, both)   # SIGHUP's handler first
    finally:                         # Python code on the way out (the imports' finally blocks)
        sum(len(str(n)) for n in range(1000))
print("went on", flush=True)
"""


@pytest.mark.parametrize("how, status, name", [
    ("plain", 143, "SIGTERM"), ("weakref callback", 143, "SIGTERM"),
    ("except BaseException", 143, "SIGTERM"), ("constant folding", 143, "SIGTERM"),
    ("two signals", 129, "SIGHUP")])
def test_early_handler_ends_the_process_wherever_the_signal_lands(how, status, name):
    """The start-up handler (:func:`cosim.common.sigdefer.install_early`): one line, exit
    ``128 + signum``, and nothing after it, even where Python drops an exception a handler
    raises (a SystemExit was lost there and start-up went on) and when a second stop signal
    comes while the first one is acted upon (it printed a second line and took its status)."""
    import subprocess
    import sys

    proc = subprocess.run([sys.executable, "-c", _EARLY, how], capture_output=True, text=True,
                          timeout=120)
    assert (proc.returncode, proc.stdout) == (status, ""), proc.stderr
    assert proc.stderr == f"prog: terminated ({name}) during start-up; nothing written\n"


def test_run_child_killed_by_sigterm_stops_the_batch(monkeypatch):
    """A SIGTERM to the process group kills the run's child (default action): that is the batch
    being stopped, not a failed run."""
    import cosim.engine.dispatch
    from cosim.common.types import RunSpec
    from cosim.runner.isolation import run_isolated

    def killed(spec, progress=None):
        os.kill(os.getpid(), signal.SIGTERM)

    monkeypatch.setattr(cosim.engine.dispatch, "run_one", killed)  # inherited by the forked child
    spec = RunSpec(ssp="absent.ssp", scenario="I", controller="augmented", t_end=0.05,
                   engine="direct")
    with pytest.raises(BatchInterrupt) as info:
        run_isolated(spec)
    assert info.value.signum == signal.SIGTERM


def test_stop_signal_while_the_cluster_closes_does_not_cut_the_close_short(handlers):
    """SIGTERM while the client closes: the cluster is still closed, the signal is returned (and
    :func:`cosim.runner.execution.execute` then raises it)."""
    from cosim.runner.execution import _close_quietly

    closed = []

    class Thing:
        def __init__(self, name, signum=None):
            self.name, self.signum = name, signum

        def close(self, timeout=None):
            if self.signum:
                os.kill(os.getpid(), self.signum)
                signal.sigtimedwait([], 0)
            closed.append(self.name)

    sigdefer.install_stop_handlers()
    assert _close_quietly(Thing("client", signal.SIGTERM), Thing("cluster")) == signal.SIGTERM
    assert closed == ["client", "cluster"] and sigdefer.received() == signal.SIGTERM
    assert _close_quietly(Thing("client"), None) is None


def test_terminal_signals_are_kept_from_threads_and_processes_started_inside():
    """What a child inherits (the blocked mask, read from /proc), what a signal meanwhile
    becomes (recorded, not raised) and that the mask is restored on exit."""
    import subprocess
    import threading

    def blocked(status: str) -> set[int]:
        mask = int(next(ln.split()[1] for ln in status.splitlines() if ln.startswith("SigBlk")), 16)
        return {n for n in range(1, 64) if mask >> (n - 1) & 1}

    before = signal.pthread_sigmask(signal.SIG_BLOCK, [])
    seen: dict[str, set[int]] = {}
    with sigdefer.deferred_sigint() as held:
        with sigdefer.terminal_signals_kept_from_children(held):
            t = threading.Thread(target=lambda: seen.update(
                thread=set(signal.pthread_sigmask(signal.SIG_BLOCK, []))))
            t.start()
            t.join()
            child = subprocess.run(["cat", "/proc/self/status"], capture_output=True, text=True,
                                   check=True).stdout
            signal.pthread_kill(threading.main_thread().ident, signal.SIGINT)  # stays pending
            assert not held.received
        assert held.received and held.signum == signal.SIGINT
    assert {signal.SIGINT, signal.SIGHUP} <= seen["thread"]
    assert {int(signal.SIGINT), int(signal.SIGHUP)} <= blocked(child)
    assert int(signal.SIGTERM) not in blocked(child)
    assert signal.pthread_sigmask(signal.SIG_BLOCK, []) == before
    sigdefer.reset()


def test_stop_signal_as_the_batch_handlers_take_over_is_the_batch_ending(handlers, monkeypatch,
                                                                          capsys):
    """A stop signal handled as soon as :func:`cosim.run.main` has installed the batch's handlers
    (before anything exists): exit ``128 + signum`` and one line, not a KeyboardInterrupt
    traceback out of ``main``."""
    import cosim.run

    def installed_then_signalled() -> None:
        sigdefer.install_stop_handlers()
        os.kill(os.getpid(), signal.SIGTERM)

    monkeypatch.setattr(cosim.run, "install_interrupt_flag", installed_then_signalled)
    try:
        status = cosim.run.main(["--t-end", "1"])
    except KeyboardInterrupt as exc:
        pytest.fail(f"{exc!r} escaped cosim.run.main")
    assert status == 143
    assert capsys.readouterr().err == "cosim/run.py: terminated (SIGTERM)\n"
