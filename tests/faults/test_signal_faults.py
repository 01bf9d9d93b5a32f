"""Fault injection, stop signals: SIGTERM (``kill``, systemd, CI runners, ``timeout``) and SIGHUP
(terminal closed) end a batch as gracefully as Ctrl-C (:mod:`cosim.common.signals`).

Each case runs ``cosim/run.py`` in a subprocess (``harness.start_cli``) with a private ``TMPDIR``
that must be empty afterwards, sends the signal at a chosen moment and checks: the documented exit
status ``128 + signum`` (143, 129), no traceback, one outcome line naming the signal, the output
directory consistent (``harness.check_output_dir``, which also rejects a left-over staging
directory or lock) and no process the batch started (dask workers, forked run children) alive
after it ended (``harness.descendants`` / ``harness.survivors``).
"""

from __future__ import annotations

import os
import signal
import time

import pytest
from harness import (
    ROOT,
    RUN,
    _env,
    assert_clean_exit,
    check_campaign_dir,
    check_output_dir,
    descendants,
    kept_digests,
    outcome_line,
    start_cli,
    survivors,
    tree_digest,
    wait_for_handlers,
    wait_for_mapped,
)

from cosim.batch import outcome
from cosim.common import signals

PREVIOUS = {"II_baseline", "II_augmented", "III_baseline", "III_augmented"}
STATUS = {signal.SIGINT: 130, signal.SIGTERM: 143, signal.SIGHUP: 129}


def _word(signum: int) -> str:
    return signals.cause(signum)


@pytest.mark.parametrize("signum, group", [(signal.SIGTERM, False), (signal.SIGHUP, False),
                                           (signal.SIGINT, True), (signal.SIGHUP, True),
                                           (signal.SIGTERM, True)],
                         ids=["SIGTERM", "SIGHUP", "Ctrl-C in the terminal", "terminal closed",
                              "SIGTERM to the group"])
def test_stop_signal_mid_matrix_saves_what_finished(real_ssp, seeded, tmp_path, signum, group):
    """To the batch alone (``kill PID``, ``timeout``) or to its whole process group (Ctrl-C in a
    terminal, a closing terminal, systemd: the dask workers, multiprocessing's resource tracker
    and the run children get it too). Before the workers started with Ctrl-C and SIGHUP blocked
    (``cosim.common.signals.terminal_signals_kept_from_children``), a Ctrl-C printed each worker's
    ``KeyboardInterrupt`` traceback, and a hang-up killed the resource tracker, whose
    replacement printed ``KeyError`` tracebacks."""
    tmp = tmp_path / "tmp"
    # the FMI engine: a run of the compiled direct loop (about 30 ms) can end before a loaded
    # machine lets this process look for its child, and all six before the signal
    cli = start_cli(["--ssp", real_ssp, "--engine", "fmi", "--scenarios", "I,II,III",
                     "--t-end", "120", "--out", seeded, "--no-plots", "--workers", "2"], tmp,
                    new_session=group)
    cli.wait_for(r"^[IV]+_\w+: (ok|unstable|error)")
    deadline = time.monotonic() + 30.0
    started = descendants(cli.proc.pid)
    while not started and time.monotonic() < deadline:  # the next run's child, once forked
        started = descendants(cli.proc.pid)
    assert started, "no worker process seen"
    cli.send(signum, group=group)
    proc = cli.finish()
    line = assert_clean_exit(proc, STATUS[signum], [f"{_word(signum)}; saved"], tmp)
    st = check_output_dir(seeded, kept=kept_digests())
    assert st.state == "interrupted" and 1 <= len(st.runs) < 6 and st.t_end == 120.0
    assert f"saved {len(st.runs)} of 6 run(s)" in line
    assert st.meta["batch"]["signal"] == signal.Signals(signum).name
    readme = (seeded / "README.md").read_text()
    assert f"{outcome.title(signal.Signals(signum).name)} after {len(st.runs)} of 6" in readme
    assert not survivors(started), "worker or run processes outlived the batch"


@pytest.mark.parametrize("group", [False, True], ids=["to the batch", "to its process group"])
def test_sigterm_during_an_isolated_run_leaves_no_child(real_ssp, seeded, tmp_path, group):
    """One run, forked from the batch itself: SIGTERM to the batch alone (``kill PID``) or to the
    whole group (systemd): exit 143, the old directory unchanged, the run's child gone."""
    before = tree_digest(seeded)
    tmp = tmp_path / "tmp"
    cli = start_cli(["--ssp", real_ssp, "--engine", "direct", "--scenarios", "I",
                     "--controllers", "augmented", "--t-end", "300", "--out", seeded,
                     "--no-plots"], tmp, new_session=group)
    cli.wait_for(r"step/s")                           # the run's child is stepping
    started = descendants(cli.proc.pid)
    assert started, "no run child seen"
    cli.send(signal.SIGTERM, group=group)
    proc = cli.finish()
    assert_clean_exit(proc, 143, ["terminated (SIGTERM) before any run finished",
                                  "left unchanged"], tmp)
    assert "error" not in proc.stderr                # the killed child is not a failed run
    assert tree_digest(seeded) == before
    assert check_output_dir(seeded).runs.keys() == PREVIOUS
    assert not survivors(started), "the run's child outlived the batch"


@pytest.mark.parametrize("moment", ["imports", "cluster start"])
def test_sigterm_before_the_batch_starts_leaves_the_old_directory(real_ssp, seeded, tmp_path,
                                                                  moment):
    before = tree_digest(seeded)
    tmp = tmp_path / "tmp"
    cli = start_cli(["--ssp", real_ssp, "--engine", "direct", "--scenarios", "I,II",
                     "--t-end", "120", "--out", seeded, "--no-plots", "--workers", "2"], tmp)
    if moment == "imports":
        wait_for_handlers(cli.proc)                  # the start-up handler is in place
    else:
        cli.wait_for(r"^runs:")                     # cluster up, no run finished
    started = descendants(cli.proc.pid)
    cli.send(signal.SIGTERM)
    proc = cli.finish()
    line = assert_clean_exit(proc, 143, ["terminated (SIGTERM)"], tmp)
    if moment == "imports" or "saved" not in line:
        assert "nothing written" in line or "left unchanged" in line, line
        assert tree_digest(seeded) == before          # nothing finished: nothing replaced
        assert check_output_dir(seeded).runs.keys() == PREVIOUS
    else:  # as with Ctrl-C, dask can deliver the signal with the run in hand: that run is saved
        st = check_output_dir(seeded, kept=kept_digests())
        assert st.state == "interrupted" and set(st.runs) < {"I_baseline", "I_augmented",
                                                             "II_baseline", "II_augmented"}
        assert st.meta["batch"]["signal"] == "SIGTERM"
    assert not [p.name for p in seeded.parent.iterdir() if p.name.startswith(".res.")]
    assert not survivors(started), "processes outlived the batch"


def test_sigterm_during_a_campaign_keeps_the_finished_rows(real_ssp, seeded, tmp_path):
    before = check_output_dir(seeded)
    tmp = tmp_path / "tmp"
    cli = start_cli(["--ssp", real_ssp, "--engine", "direct", "--monte-carlo", "8", "--seed",
                     "100", "--scenarios", "II", "--t-end", "30", "--out", seeded, "--no-plots",
                     "--workers", "2"], tmp)
    cli.wait_for(r"^runs: .*\| *[1-9]\d*/16 ")
    started = descendants(cli.proc.pid)
    cli.send(signal.SIGTERM)
    proc = cli.finish()
    assert_clean_exit(proc, 143, ["terminated (SIGTERM);", "of 16 Monte-Carlo run(s)"], tmp)
    rows, summary = check_campaign_dir(seeded)
    assert 1 <= len(rows) < 16
    assert f"terminated (SIGTERM) after {len(rows)} of 16 planned runs" in summary
    after = check_output_dir(seeded, kept=kept_digests())   # the matrix batch is kept whole
    assert after.batch_id == before.batch_id and after.runs == before.runs
    assert not [p.name for p in seeded.parent.iterdir() if p.name.startswith(".res.")]
    assert not survivors(started), "worker or run processes outlived the campaign"


_ORPHAN = '''
import os, sys, time
import cosim.engine.dispatch
from cosim.runner.isolation import run_isolated
from cosim.common.types import RunSpec

def slow(spec, progress=None):
    with open(sys.argv[1] + ".tmp", "w") as f:
        f.write(str(os.getpid()))
    os.replace(sys.argv[1] + ".tmp", sys.argv[1])
    time.sleep(120)

cosim.engine.dispatch.run_one = slow
run_isolated(RunSpec(ssp="absent.ssp", scenario="I", controller="augmented", engine="direct"))
'''


def test_run_child_dies_with_a_killed_parent(tmp_path):
    """A process that forked a run and is then killed outright (SIGKILL: a dask worker killed by
    its nanny while the cluster shuts down) takes the run's child with it (PR_SET_PDEATHSIG)."""
    import subprocess
    import sys

    from harness import ROOT

    pid_file = tmp_path / "child.pid"
    parent = subprocess.Popen([sys.executable, "-c", _ORPHAN, str(pid_file)], cwd=ROOT)
    try:
        end = time.monotonic() + 120
        while not pid_file.exists():
            assert time.monotonic() < end and parent.poll() is None, "the run child never started"
            time.sleep(0.05)
        child = [p for p in descendants(parent.pid) if p[0] == int(pid_file.read_text())]
        assert child, "the run child is not below its parent"
    finally:
        parent.kill()
        parent.wait()
    left = survivors(child, timeout=30)
    for pid in left:  # do not leave it to sleep on
        os.kill(pid, signal.SIGKILL)
    assert not left, "the run child outlived its killed parent"


def test_sigterm_during_an_envelope_batch(real_ssp, seeded, tmp_path):
    """``--envelope`` starts a cluster per search level; SIGTERM after the first level (a cluster
    is closing or starting): exit 143, nothing written, no dask traceback after the last line."""
    before = tree_digest(seeded)
    tmp = tmp_path / "tmp"
    delay_ssp = real_ssp.with_name("HypersonicL1Delay.ssp")  # built with it (build_fmus.py)
    cli = start_cli(["--envelope", "--ssp", delay_ssp, "--engine", "direct", "--scenarios", "I",
                     "--t-end", "5", "--out", seeded, "--workers", "2"], tmp)
    cli.wait_for(r"delay margin: .*\| *[1-9]\d*/\d+ ")
    started = descendants(cli.proc.pid)
    cli.send(signal.SIGTERM)
    proc = cli.finish()
    assert proc.returncode == 143, proc.stderr[-3000:]     # its prefix is "cosim/run.py --envelope"
    assert "Traceback" not in proc.stderr, proc.stderr[-5000:]
    assert outcome_line(proc.stderr) == \
        "cosim/run.py --envelope: terminated (SIGTERM); nothing written"
    assert not list(tmp.iterdir()), "temporary files left in TMPDIR"
    assert tree_digest(seeded) == before and not (seeded / "envelope").exists()
    assert not [p.name for p in seeded.parent.iterdir() if p.name.startswith(".res.")]
    assert not survivors(started), "worker or run processes outlived the batch"


def _console_script() -> str:
    import sys
    from pathlib import Path

    script = Path(sys.executable).parent / "hsvl1-cosim"
    assert script.exists(), "hsvl1-cosim not installed (make venv)"
    return str(script)


@pytest.mark.parametrize("moment", ["handler installed", "numpy loading"])
def test_sigterm_while_the_console_script_starts_is_quiet(real_ssp, tmp_path, moment):
    """``hsvl1-cosim`` (the installed console script) stopped during its imports or start-up:
    exit 143, one line naming the signal, no traceback (its handler is installed before the
    master is imported, :mod:`cosim.console`). The signal is sent at a state seen from outside:
    the start-up handler caught (``SigCgt``), numpy's core library mapped (mid-imports)."""
    import subprocess

    out, tmp = tmp_path / "out", tmp_path / "tmp"
    proc = subprocess.Popen([_console_script(), "--ssp", str(real_ssp), "--scenarios", "I",
                             "--controllers", "baseline", "--t-end", "60", "--no-plots",
                             "--out", str(out)], stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, text=True, env=_env(tmp))
    try:
        wait_for_handlers(proc)
        if moment == "numpy loading":
            wait_for_mapped(proc, "_multiarray_umath")
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=300)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 143, err
    assert "Traceback" not in err and "Exception ignored" not in err, err
    line = outcome_line(err)
    assert "terminated (SIGTERM)" in line, err
    if "during start-up" in line:                  # else the batch had begun: its own ending
        assert err.strip() == "hsvl1-cosim: terminated (SIGTERM) during start-up; nothing written"
        assert not out.exists()
    assert not out.exists() or not (out / "timeseries").exists()
    assert not list(tmp.iterdir()), "temporary files left in TMPDIR"


#: Installed as ``sitecustomize`` (``PYTHONPATH``): when the CLI's start-up imports
#: ``cosim.cli.validation`` (through ``cosim.study.api``, after the start-up handler is in place),
#: SIGTERM is handled where Python drops the exception a handler raises.
_LOST_EXIT_HOOK = r"""
import signal
import sys
import weakref


def sigterm_where_an_exception_is_lost():
    how = {how!r}
    if how == "constant folding":   # compile() of a module without a .pyc: 2**31 in validation.py
        signal.signal(signal.SIGVTALRM, lambda s, f: signal.raise_signal(signal.SIGTERM))
        src = "\n".join(f"v{{i}} = [{{i}}, ({{i}}, 'x')]" for i in range(5000))
        signal.setitimer(signal.ITIMER_VIRTUAL, 0.001)   # CPU time: fires inside the parse
        compile(src + "\nLIMIT = 2**31 - 1\n", "<module without a .pyc>", "exec")
        signal.setitimer(signal.ITIMER_VIRTUAL, 0)
    elif how == "weakref callback":  # importlib drops each module lock through one
        class Lock:
            pass
        lock = Lock()
        ref = weakref.ref(lock, lambda r: signal.raise_signal(signal.SIGTERM))
        del lock
    else:                            # a library's catch-all around an optional import
        try:
            signal.raise_signal(signal.SIGTERM)
        except BaseException:
            pass


class Finder:
    done = False

    @classmethod
    def find_spec(cls, name, path=None, target=None):
        if name == "cosim.cli.validation" and not cls.done:
            cls.done = True
            sigterm_where_an_exception_is_lost()
        return None


sys.meta_path.insert(0, Finder)
"""


@pytest.mark.parametrize("how", ["constant folding", "weakref callback", "except BaseException"])
@pytest.mark.parametrize("entry", ["cosim/run.py", "hsvl1-cosim"])
def test_sigterm_during_start_up_ends_it_even_where_python_drops_the_exit(real_ssp, tmp_path,
                                                                          entry, how):
    """Once "terminated (SIGTERM) during start-up" is printed, the process exits 143 and nothing
    is written. A start-up handler that raised SystemExit lost it wherever Python discards what
    a signal handler raises: the AST optimizer's constant folding in ``compile()`` (every import
    without a usable ``.pyc``, ``PYTHONDONTWRITEBYTECODE``) clears it, an import's module-lock
    weakref callback reports it as "Exception ignored", a catch-all swallows it; the import
    went on and the batch ran to exit 0 after the line. The signal is delivered at that point
    deterministically by a ``sitecustomize`` hook on the real start-up imports."""
    import subprocess
    import sys

    hook_dir, out, tmp = tmp_path / "hook", tmp_path / "out", tmp_path / "tmp"
    hook_dir.mkdir()
    (hook_dir / "sitecustomize.py").write_text(_LOST_EXIT_HOOK.format(how=how))
    env = dict(_env(tmp), PYTHONPATH=str(hook_dir))
    cmd = [sys.executable, str(RUN)] if entry == "cosim/run.py" else [_console_script()]
    proc = subprocess.run(cmd + ["--ssp", str(real_ssp), "--scenarios", "I", "--controllers",
                                 "baseline", "--t-end", "1", "--no-plots", "--out", str(out)],
                          cwd=ROOT, env=env, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 143, proc.stderr[-3000:]
    assert proc.stderr == f"{entry}: terminated (SIGTERM) during start-up; nothing written\n", \
        proc.stderr[-3000:]
    assert not out.exists(), "the batch ran after its start-up was stopped"
    assert not list(tmp.iterdir()), "temporary files left in TMPDIR"
