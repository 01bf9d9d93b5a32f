"""The stop-signal mechanism (:mod:`cosim.common.signals`): SIGINT, SIGTERM and SIGHUP are
recorded alike, the loops that wait poll the record, the exit status is ``128 + signum``."""

from __future__ import annotations

import os
import signal
import threading
import time

import pytest

from cosim.batch import outcome
from cosim.common import signals
from cosim.common.signals import STOP, BatchInterrupt


@pytest.fixture
def handlers():
    """Restore the handlers of the stop signals and forget received signals after the test."""
    saved = {s: signal.getsignal(s) for s in signals.STOP_SIGNALS}
    yield
    for s, h in saved.items():
        signal.signal(s, h)
    STOP.clear()


@pytest.mark.parametrize("signum, status, cause, title", [
    (signal.SIGINT, 130, "interrupted", "Interrupted (Ctrl-C)"),
    (signal.SIGTERM, 143, "terminated (SIGTERM)", "Terminated (SIGTERM)"),
    (signal.SIGHUP, 129, "terminated (SIGHUP)", "Terminated (SIGHUP)")])
def test_wording_and_status(signum, status, cause, title):
    assert signals.exit_status(signum) == status and signals.is_stop_status(status)
    assert signals.cause(signum) == cause
    assert outcome.title(signal.Signals(signum).name) == title
    assert signals.signum_of(BatchInterrupt(signum)) == signum


def test_plain_keyboard_interrupt_and_old_records_mean_ctrl_c():
    assert signals.signum_of(KeyboardInterrupt()) == signal.SIGINT
    assert outcome.title(None) == "Interrupted (Ctrl-C)"
    assert not signals.is_stop_status(1) and not signals.is_stop_status(2)
    assert isinstance(BatchInterrupt(signal.SIGTERM), KeyboardInterrupt)


@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGHUP, signal.SIGINT])
def test_installed_handler_only_records(handlers, signum):
    """The batch's handler raises nothing: the code it lands in goes on; the signal is in STOP."""
    signals.install_stop_handlers()
    os.kill(os.getpid(), signum)
    signal.sigtimedwait([], 0)  # let the handler run (it runs between bytecodes)
    went_on = True
    assert went_on and STOP.signum == signum and STOP.is_set()
    with pytest.raises(BatchInterrupt) as info:
        STOP.raise_if_set()
    assert info.value.signum == signum


def test_first_signal_wins_until_cleared(handlers):
    STOP.record(signal.SIGTERM)
    STOP.record(signal.SIGINT)
    assert STOP.signum == signal.SIGTERM
    STOP.clear()
    assert STOP.signum is None and not STOP.is_set()
    STOP.raise_if_set()  # nothing recorded: no exception


_EARLY = r"""
import os, signal, sys, weakref
from cosim.common.signals import install_early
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
    """The start-up handler (:func:`cosim.common.signals.install_early`): one line, exit
    ``128 + signum``, and nothing after it, even where Python drops an exception a handler
    raises (a SystemExit was lost there and start-up went on) and when a second stop signal
    comes while the first one is acted upon (it printed a second line and took its status)."""
    import subprocess
    import sys

    proc = subprocess.run([sys.executable, "-c", _EARLY, how], capture_output=True, text=True,
                          timeout=120)
    assert (proc.returncode, proc.stdout) == (status, ""), proc.stderr
    assert proc.stderr == f"prog: terminated ({name}) during start-up; nothing written\n"


def test_run_child_killed_by_sigterm_stops_the_batch(handlers, monkeypatch):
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


_SLOW_RUN = """
def slow(spec, progress=None):
    import os, time
    with open(os.environ["PID_DIR"] + "/" + str(os.getpid()), "w"):
        pass
    time.sleep(120)
"""


def test_a_stop_while_the_local_runner_waits_ends_its_children(handlers, monkeypatch, tmp_path):
    """The local runner polls the stop flag while its children run: a stop recorded then (as
    the batch's handler does) kills every child within a few poll periods and raises
    BatchInterrupt, with no result for the runs cut short."""
    import cosim.engine.dispatch
    from cosim.common.types import RunSpec
    from cosim.runner.isolation import LocalRunner

    namespace: dict = {}
    exec(_SLOW_RUN, namespace)
    monkeypatch.setenv("PID_DIR", str(tmp_path))
    monkeypatch.setattr(cosim.engine.dispatch, "run_one", namespace["slow"])  # forked children
    specs = [RunSpec(ssp="absent.ssp", scenario="I", controller=c, t_end=0.05, engine="direct")
             for c in ("baseline", "augmented")]

    def stop_when_both_run() -> None:
        end = time.monotonic() + 120
        while len(list(tmp_path.iterdir())) < 2 and time.monotonic() < end:
            time.sleep(0.05)
        STOP.record(signal.SIGTERM)

    got: list = []
    threading.Thread(target=stop_when_both_run, daemon=True).start()
    t0 = time.monotonic()
    with pytest.raises(BatchInterrupt) as info:
        LocalRunner(workers=2, progress=False).run(specs, on_result=got.append)
    assert info.value.signum == signal.SIGTERM and got == []
    assert time.monotonic() - t0 < 100
    for pid in (int(p.name) for p in tmp_path.iterdir()):
        with pytest.raises(ChildProcessError):
            os.waitpid(pid, os.WNOHANG)  # reaped already
        with pytest.raises(ProcessLookupError):
            os.kill(pid, 0)


def test_execute_raises_at_once_when_a_stop_is_recorded(handlers, monkeypatch):
    """A stop recorded before a list of runs starts (between two levels of a margin search):
    nothing is forked."""
    from cosim.common.types import RunSpec
    from cosim.runner import isolation
    from cosim.runner.execution import execute

    monkeypatch.setattr(isolation, "Child", None)  # any fork would fail with a TypeError
    STOP.record(signal.SIGHUP)
    with pytest.raises(BatchInterrupt) as info:
        execute([RunSpec(ssp="absent.ssp", scenario="I", controller="baseline", t_end=0.05)],
                progress=False)
    assert info.value.signum == signal.SIGHUP


def test_stop_signal_as_the_batch_handlers_take_over_is_the_batch_ending(handlers, monkeypatch,
                                                                          capsys):
    """A stop signal handled as soon as :func:`cosim.run.main` has installed the batch's handlers
    (before anything exists): exit ``128 + signum`` and one line, not a KeyboardInterrupt
    traceback out of ``main``."""
    import cosim.run

    def installed_then_signalled() -> None:
        signals.install_stop_handlers()
        os.kill(os.getpid(), signal.SIGTERM)

    monkeypatch.setattr(cosim.run, "install_stop_handlers", installed_then_signalled)
    try:
        status = cosim.run.main(["--t-end", "1"])
    except KeyboardInterrupt as exc:
        pytest.fail(f"{exc!r} escaped cosim.run.main")
    assert status == 143
    assert capsys.readouterr().err == "cosim/run.py: terminated (SIGTERM)\n"
