"""Fault injection, output side: however a batch ends, the output directory tells the
truth and the CLI ends with its documented status, one outcome line and no traceback.

Every case runs ``cosim/run.py`` in a subprocess (``harness.run_cli``/``start_cli``) with a private
``TMPDIR`` that must be empty afterwards (unpacked SSP/FMUs removed on every exit path), mostly into
a copy of an earlier batch (``seeded``: scenarios II, III, 2 s, figures, plus files of other
commands) so that anything left of that batch is caught by ``harness.check_output_dir``.
"""

from __future__ import annotations

import hashlib
import os
import signal
import time

import psutil
import pytest
from harness import (
    assert_clean_exit,
    check_campaign_dir,
    check_output_dir,
    kept_digests,
    readme_runs,
    run_cli,
    start_cli,
    tree_digest,
    wait_for_handlers,
)

PREVIOUS = {"II_baseline", "II_augmented", "III_baseline", "III_augmented"}


def _gone(pids: list[psutil.Process], timeout: float = 30.0) -> list[int]:
    end = time.monotonic() + timeout
    alive = pids
    while time.monotonic() < end:
        alive = [p for p in alive if p.is_running() and p.status() != psutil.STATUS_ZOMBIE]
        if not alive:
            return []
        time.sleep(0.2)
    return [p.pid for p in alive]


# -- runs that end in error -------------------------------------------------------------------

def test_failed_run_keeps_its_rows_and_the_rest_is_reported(faulty, seeded, tmp_path):
    proc = run_cli(["--ssp", faulty, "--scenarios", "I", "--t-end", "1", "--out", seeded,
                    "--workers", "2"], tmp_path / "tmp")
    assert_clean_exit(proc, 1, ["1 of 2 run(s) failed", "I_augmented", "L1Pitch"],
                      tmp_path / "tmp")
    st = check_output_dir(seeded, kept=kept_digests())
    assert st.runs == {"I_baseline": "ok", "I_augmented": "error"} and st.state == "complete"
    assert (seeded / "figures" / "fig05_I_tracking.png").is_file()  # figures of what finished
    why = readme_runs((seeded / "README.md").read_text())["I_augmented"][1]
    assert "L1Pitch" in why and "t = 0.50 s" in why
    assert "failed:" in (seeded / "metrics.md").read_text()


def test_failed_single_run_in_process(faulty, seeded, tmp_path):
    proc = run_cli(["--ssp", faulty, "--scenarios", "I", "--controllers", "augmented",
                    "--t-end", "1", "--out", seeded], tmp_path / "tmp")
    assert_clean_exit(proc, 1, ["1 of 1 run(s) failed", "I_augmented"], tmp_path / "tmp")
    st = check_output_dir(seeded, kept=kept_digests())
    assert st.runs == {"I_augmented": "error"}
    assert not (seeded / "figures").exists()       # no usable run: no figure of the old batch


# -- Ctrl-C -----------------------------------------------------------------------------------

@pytest.mark.parametrize("moment", ["imports", "cluster start"])
def test_ctrl_c_during_start_up_leaves_the_old_directory(real_ssp, seeded, tmp_path, moment):
    before = tree_digest(seeded)
    cli = start_cli(["--ssp", real_ssp, "--scenarios", "I,II", "--t-end", "30", "--out", seeded,
                     "--no-plots", "--workers", "2"], tmp_path / "tmp")
    if moment == "imports":
        wait_for_handlers(cli.proc)                 # the start-up handler is in place
    else:
        cli.wait_for(r"^runs:")                     # cluster up, no run finished
    cli.interrupt()
    proc = cli.finish()
    assert_clean_exit(proc, 130, ["interrupted"], tmp_path / "tmp")
    if moment == "imports" or "before any run finished" in proc.stderr:
        assert tree_digest(seeded) == before          # nothing finished: nothing replaced
        assert check_output_dir(seeded).runs.keys() == PREVIOUS
    else:  # dask delivers the interrupt with the run in hand: that run is saved, nothing else
        st = check_output_dir(seeded, kept=kept_digests())
        assert st.state == "interrupted" and set(st.runs) < {"I_baseline", "I_augmented",
                                                             "II_baseline", "II_augmented"}


def test_ctrl_c_mid_batch_with_two_workers(real_ssp, seeded, tmp_path):
    cli = start_cli(["--ssp", real_ssp, "--scenarios", "I,II,III", "--t-end", "30", "--out",
                     seeded, "--no-plots", "--workers", "2"], tmp_path / "tmp")
    cli.wait_for(r"^[IV]+_\w+: (ok|unstable|error)")
    children = psutil.Process(cli.proc.pid).children(recursive=True)
    cli.interrupt()
    proc = cli.finish()
    line = assert_clean_exit(proc, 130, ["interrupted; saved"], tmp_path / "tmp")
    st = check_output_dir(seeded, kept=kept_digests())
    assert st.state == "interrupted" and 1 <= len(st.runs) < 6 and st.t_end == 30.0
    assert f"saved {len(st.runs)} of 6 run(s)" in line
    assert "Interrupted (Ctrl-C) after" in (seeded / "README.md").read_text()
    assert not _gone(children), "worker processes outlived the batch"


def test_ctrl_c_while_writing_the_results(real_ssp, seeded, tmp_path):
    cli = start_cli(["--ssp", real_ssp, "--scenarios", "I", "--controllers", "augmented",
                     "--t-end", "5", "--out", seeded], tmp_path / "tmp")
    cli.wait_for(r"^I_augmented: ok")               # the run is done: figures and tables next
    cli.interrupt()
    proc = cli.finish()
    assert_clean_exit(proc, 130, ["interrupted"], tmp_path / "tmp")
    st = check_output_dir(seeded, kept=kept_digests())
    assert st.runs == {"I_augmented": "ok"} and st.t_end == 5.0
    assert st.state == "complete"                   # its one run finished before the Ctrl-C
    assert st.meta["batch"]["figures"] in ("not written (batch interrupted)",
                                           "not written (interrupted while plotting)")


def test_killed_batch_leaves_out_unchanged_and_the_next_one_cleans_up(real_ssp, seeded,
                                                                       tmp_path):
    before = tree_digest(seeded)
    tmp = tmp_path / "tmp"
    cli = start_cli(["--ssp", real_ssp, "--scenarios", "I,II", "--t-end", "30", "--out", seeded,
                     "--no-plots", "--workers", "2"], tmp)
    cli.wait_for(r"^[IV]+_\w+: (ok|unstable|error)")
    children = psutil.Process(cli.proc.pid).children(recursive=True)
    cli.proc.kill()                                  # SIGKILL: no handler runs
    cli.finish()
    assert not _gone(children), "worker processes outlived the killed batch"
    assert tree_digest(seeded) == before             # nothing was committed
    left = [p.name for p in seeded.parent.iterdir() if p.name.startswith(".res.")]
    assert f".res.staging-{cli.proc.pid}" in left and list(tmp.iterdir())
    proc = run_cli(["--ssp", real_ssp, "--scenarios", "I", "--controllers", "baseline",
                    "--t-end", "1", "--out", seeded, "--no-plots"], tmp)
    assert_clean_exit(proc, 0, ["1 run(s)"], tmp)    # TMPDIR empty again: stale root removed
    assert check_output_dir(seeded, kept=kept_digests()).runs == {"I_baseline": "ok"}


# -- concurrency and locks -------------------------------------------------------------------

def test_second_batch_into_the_same_out_is_refused(real_ssp, seeded, tmp_path):
    lock = seeded.parent / f".{seeded.name}.lock"
    first = start_cli(["--ssp", real_ssp, "--scenarios", "I,V", "--t-end", "20", "--out",
                       seeded, "--no-plots", "--workers", "2"], tmp_path / "tmp1")
    end = time.monotonic() + 120
    while time.monotonic() < end:  # created, locked, then its holder's pid written
        if lock.exists() and lock.read_text().strip() == str(first.proc.pid):
            break
        time.sleep(0.05)
    assert lock.read_text().strip() == str(first.proc.pid)
    # the first batch is held (SIGSTOP) while the second one starts, so it holds the lock however
    # fast it would have finished; it goes on afterwards (SIGCONT)
    os.kill(first.proc.pid, signal.SIGSTOP)
    try:
        second = run_cli(["--ssp", real_ssp, "--scenarios", "III", "--t-end", "1", "--out",
                          seeded, "--no-plots"], tmp_path / "tmp2")
    finally:
        os.kill(first.proc.pid, signal.SIGCONT)
    assert_clean_exit(second, 2, ["another batch is writing it", f"pid {first.proc.pid}"],
                      tmp_path / "tmp2")
    assert_clean_exit(first.finish(), 0, tmpdir=tmp_path / "tmp1")
    st = check_output_dir(seeded, kept=kept_digests())
    assert set(st.runs) == {"I_baseline", "I_augmented", "V_baseline", "V_augmented"}
    assert st.t_end == 20.0 and not lock.exists()


def test_stale_lock_of_a_dead_process_is_taken_over(real_ssp, seeded, tmp_path):
    dead = psutil.Popen(["true"])
    dead.wait()
    lock = seeded.parent / f".{seeded.name}.lock"
    lock.write_text(f"{dead.pid}\n")
    (seeded.parent / f".{seeded.name}.staging-{dead.pid}").mkdir()   # its abandoned staging
    proc = run_cli(["--ssp", real_ssp, "--scenarios", "I", "--controllers", "baseline",
                    "--t-end", "1", "--out", seeded, "--no-plots"], tmp_path / "tmp")
    assert_clean_exit(proc, 0, ["1 run(s)"], tmp_path / "tmp")
    assert check_output_dir(seeded, kept=kept_digests()).runs == {"I_baseline": "ok"}


# -- unusable --out: refused before any simulation -------------------------------------------

def test_out_is_a_file(real_ssp, tmp_path):
    target = tmp_path / "results.txt"
    target.write_text("not a directory\n")
    proc = run_cli(["--ssp", real_ssp, "--scenarios", "I", "--t-end", "1", "--out", target],
                   tmp_path / "tmp")
    assert_clean_exit(proc, 2, [str(target), "is a file"], tmp_path / "tmp")
    assert target.read_text() == "not a directory\n"
    assert ": ok" not in proc.stderr                # refused before simulating


def test_out_below_a_file(real_ssp, tmp_path):
    (tmp_path / "plain").write_text("x")
    target = tmp_path / "plain" / "res"
    proc = run_cli(["--ssp", real_ssp, "--scenarios", "I", "--t-end", "1", "--out", target],
                   tmp_path / "tmp")
    assert_clean_exit(proc, 2, [str(target), f"{tmp_path / 'plain'} is a file"],
                      tmp_path / "tmp")


def test_out_in_a_read_only_directory(real_ssp, tmp_path):
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o555)
    try:
        if os.access(ro, os.W_OK):
            pytest.skip("running with privileges that bypass file permissions (root)")
        proc = run_cli(["--ssp", real_ssp, "--scenarios", "I", "--t-end", "1", "--out",
                        ro / "res"], tmp_path / "tmp")
        assert_clean_exit(proc, 2, ["Permission denied"], tmp_path / "tmp")
    finally:
        ro.chmod(0o755)


def test_out_containing_the_working_directory_is_refused(real_ssp, tmp_path):
    proc = run_cli(["--ssp", real_ssp, "--scenarios", "I", "--t-end", "1", "--out", "."],
                   tmp_path / "tmp")
    assert_clean_exit(proc, 2, ["--out .", "directory of its own"], tmp_path / "tmp")


# -- schedulers, reruns ---------------------------------------------------------------------

def test_unreachable_scheduler_leaves_the_old_directory(real_ssp, seeded, tmp_path):
    before = tree_digest(seeded)
    proc = run_cli(["--ssp", real_ssp, "--scenarios", "I", "--t-end", "1", "--out", seeded,
                    "--scheduler", "tcp://127.0.0.1:9"], tmp_path / "tmp", timeout=120)
    # found up front (cosim/cli/validation.py), before anything is simulated or staged
    assert_clean_exit(proc, 2, ["--scheduler tcp://127.0.0.1:9", "cannot connect"],
                      tmp_path / "tmp")
    assert tree_digest(seeded) == before


def test_partial_rerun_replaces_a_longer_batch(real_ssp, seeded, tmp_path):
    proc = run_cli(["--ssp", real_ssp, "--scenarios", "I", "--t-end", "1", "--out", seeded,
                    "--no-plots", "--workers", "2"], tmp_path / "tmp")
    assert_clean_exit(proc, 0, ["2 run(s)"], tmp_path / "tmp")
    st = check_output_dir(seeded, kept=kept_digests())
    assert st.runs == {"I_baseline": "ok", "I_augmented": "ok"} and st.state == "complete"
    assert not (seeded / "figures").exists()        # --no-plots: the old figures went too


def test_matrix_batch_keeps_the_campaign_and_reports_it(real_ssp, seeded, tmp_path):
    summary = "# Monte-Carlo campaign\n\nSeeds 1..3 (marker 7f3a).\n"
    (seeded / "montecarlo").mkdir()
    (seeded / "montecarlo" / "summary.md").write_text(summary)
    proc = run_cli(["--ssp", real_ssp, "--scenarios", "I", "--controllers", "baseline",
                    "--t-end", "1", "--out", seeded, "--no-plots"], tmp_path / "tmp")
    assert_clean_exit(proc, 0, ["1 run(s)"], tmp_path / "tmp")
    check_output_dir(seeded, kept={**kept_digests(), "montecarlo/summary.md":
                                   hashlib.sha256(summary.encode()).hexdigest()})
    assert "Seeds 1..3 (marker 7f3a)." in (seeded / "README.md").read_text()


# -- Monte-Carlo ------------------------------------------------------------------------------

def test_interrupted_campaign_summary_names_the_seeds_that_ran(real_ssp, seeded, tmp_path):
    before = check_output_dir(seeded)
    cli = start_cli(["--ssp", real_ssp, "--monte-carlo", "8", "--seed", "100", "--scenarios",
                     "II", "--t-end", "10", "--out", seeded, "--no-plots", "--workers", "2"],
                    tmp_path / "tmp")
    cli.wait_for(r"^runs: .*\| *[1-9]\d*/16 ")
    cli.interrupt()
    proc = cli.finish()
    assert_clean_exit(proc, 130, ["interrupted", "of 16 Monte-Carlo run(s)"], tmp_path / "tmp")
    rows, summary = check_campaign_dir(seeded)
    assert 1 <= len(rows) < 16
    ran = sorted({int(r["seed"]) for r in rows})
    assert "Seeds planned 100..107" in summary
    assert f"after {len(rows)} of 16 planned runs" in summary
    from cosim.study.montecarlo import seed_ranges

    assert f"Seeds that ran: {seed_ranges(ran)};" in summary
    after = check_output_dir(seeded, kept=kept_digests())   # the matrix batch is kept whole
    assert after.batch_id == before.batch_id and after.runs == before.runs
    assert "Not the full campaign" in (seeded / "README.md").read_text()


# -- options whose record would lie ------------------------------------------------------------

def test_seed_given_by_set_is_refused(real_ssp, tmp_path):
    proc = run_cli(["--ssp", real_ssp, "--scenarios", "II", "--t-end", "1", "--set",
                    "HypersonicVehicle.seed=7", "--out", tmp_path / "res"], tmp_path / "tmp")
    assert_clean_exit(proc, 2, ["HypersonicVehicle.seed=7", "conflicts", "--seed (default 1)"],
                      tmp_path / "tmp")
    assert not (tmp_path / "res").exists()


# -- ownership of --out: a batch replaces only a directory a batch wrote ---------------------------

#: Fast options of each kind of batch (the matrix, a Monte-Carlo campaign, the envelope).
BATCHES = {
    "matrix": ["--scenarios", "I", "--controllers", "baseline", "--t-end", "1", "--no-plots"],
    "campaign": ["--monte-carlo", "1", "--scenarios", "II", "--controllers", "baseline",
                 "--t-end", "1", "--no-plots"],
    "envelope": ["--envelope", "--scenarios", "I", "--controllers", "baseline", "--t-end", "1",
                 "--delay-limit", "0.02", "--no-linear", "--no-maps", "--no-progress"],
}


def _clean_exit(proc, code, words, tmpdir, kind):
    """:func:`harness.assert_clean_exit`; the envelope command's lines start with its own name
    (``cosim/run.py --envelope:``), checked here the same way."""
    if kind != "envelope":
        return assert_clean_exit(proc, code, words, tmpdir)
    from harness import outcome_line

    assert proc.returncode == code, f"exit {proc.returncode}, expected {code}:\n{proc.stderr}"
    assert "Traceback" not in proc.stderr, proc.stderr[-5000:]
    line = outcome_line(proc.stderr)
    assert line.startswith("cosim/run.py --envelope: ") or not code, line
    for w in words:
        assert w in line, f"{w!r} not in the outcome line {line!r}"
    assert not list(tmpdir.iterdir()), f"temporary files left in TMPDIR: {list(tmpdir.iterdir())}"
    return line


def _marker_text() -> str:
    from cosim.batch.output_dir import MARKER_TEXT

    return MARKER_TEXT


def _user_folder(path):
    path.mkdir()
    (path / "notes.txt").write_text("my notes\n")
    (path / "diagram.png").write_bytes(b"\x89PNG\r\n\x1a\n not a batch's figure")
    return path


def _listing(path):
    return sorted(p.name for p in path.iterdir())


@pytest.mark.parametrize("kind", sorted(BATCHES))
def test_a_users_folder_is_refused_and_left_byte_identical(real_ssp, tmp_path, kind):
    folder = _user_folder(tmp_path / "mine")
    before, beside = tree_digest(folder), _listing(tmp_path)
    ssp = [] if kind == "envelope" else ["--ssp", real_ssp]
    proc = run_cli([*ssp, *BATCHES[kind], "--out", folder], tmp_path / "tmp")
    _clean_exit(proc, 2, [f"--out {folder}", "not a directory a batch wrote", "notes.txt"],
                tmp_path / "tmp", kind)
    assert tree_digest(folder) == before and _listing(folder) == ["diagram.png", "notes.txt"]
    assert _listing(tmp_path) == beside + ["tmp"]     # no lock, no staging beside it
    assert ": ok" not in proc.stderr                  # refused before anything ran


def test_the_package_directory_is_refused(real_ssp, tmp_path):
    from harness import ROOT

    pkg = ROOT / "cosim"
    readme, names = (pkg / "README.md").read_bytes(), _listing(pkg)
    proc = run_cli(["--ssp", real_ssp, *BATCHES["matrix"], "--out", "cosim"], tmp_path / "tmp")
    assert_clean_exit(proc, 2, ["--out cosim", "not a directory a batch wrote"],
                      tmp_path / "tmp")
    assert (pkg / "README.md").read_bytes() == readme
    assert [n for n in _listing(pkg) if n != "__pycache__"] == \
        [n for n in names if n != "__pycache__"]


@pytest.mark.parametrize("where", ["empty", "new"])
def test_an_empty_or_new_directory_is_accepted_and_marked(real_ssp, tmp_path, where):
    out = tmp_path / "res" if where == "empty" else tmp_path / "new" / "deeper" / "res"
    if where == "empty":
        out.mkdir()
    proc = run_cli(["--ssp", real_ssp, *BATCHES["matrix"], "--out", out], tmp_path / "tmp")
    assert_clean_exit(proc, 0, ["1 run(s)", f"results in {out}"], tmp_path / "tmp")
    assert check_output_dir(out).runs == {"I_baseline": "ok"}
    assert (out / ".hsvl1-batch.json").read_text() == _marker_text()


@pytest.mark.parametrize("kind", sorted(BATCHES))
def test_an_owned_directory_is_reused_and_a_foreign_file_in_it_kept(real_ssp, seeded, tmp_path,
                                                                    kind):
    assert (seeded / ".hsvl1-batch.json").read_text() == _marker_text()  # the earlier batch's
    (seeded / "notes.txt").write_text("my notes\n")
    (seeded / "mine").mkdir()
    (seeded / "mine" / "diagram.png").write_bytes(b"not a batch's figure")
    ssp = [] if kind == "envelope" else ["--ssp", real_ssp]
    proc = run_cli([*ssp, *BATCHES[kind], "--out", seeded], tmp_path / "tmp")
    _clean_exit(proc, 0, [f"{seeded}"], tmp_path / "tmp", kind)
    assert (seeded / "notes.txt").read_text() == "my notes\n"
    assert (seeded / "mine" / "diagram.png").read_bytes() == b"not a batch's figure"
    assert (seeded / ".hsvl1-batch.json").read_text() == _marker_text()
    st = check_output_dir(seeded, kept=kept_digests())
    if kind == "matrix":
        assert st.runs == {"I_baseline": "ok"}
    else:  # the matrix batch is kept whole beside the campaign's or the envelope's files
        assert st.runs.keys() == PREVIOUS and (seeded / kind.replace("campaign",
                                                                    "montecarlo")).is_dir()


@pytest.mark.parametrize("entry", ["figures", "timeseries"])
def test_a_foreign_file_inside_an_owned_entry_is_refused(real_ssp, seeded, tmp_path, entry):
    (seeded / entry / "notes.txt").write_text("my notes\n")
    before = tree_digest(seeded)
    proc = run_cli(["--ssp", real_ssp, *BATCHES["matrix"], "--out", seeded], tmp_path / "tmp")
    assert_clean_exit(proc, 2, [f"{entry}/notes.txt is not a file a batch writes"],
                      tmp_path / "tmp")
    assert tree_digest(seeded) == before


def test_a_directory_with_a_foreign_marker_is_refused(real_ssp, tmp_path):
    folder = _user_folder(tmp_path / "mine")
    (folder / ".hsvl1-batch.json").write_text('{"written_by": "someone else"}\n')
    before = tree_digest(folder)
    proc = run_cli(["--ssp", real_ssp, *BATCHES["matrix"], "--out", folder], tmp_path / "tmp")
    assert_clean_exit(proc, 2, ["is not the marker of a batch of this project"], tmp_path / "tmp")
    assert tree_digest(folder) == before


def test_the_committed_results_directory_has_the_marker():
    from harness import ROOT

    assert (ROOT / "results" / ".hsvl1-batch.json").read_text() == _marker_text()


# -- small things around a batch ------------------------------------------------------------------

def test_an_unusable_home_leaves_no_atexit_traceback(real_ssp, tmp_path, monkeypatch):
    """A read-only or missing ``HOME``: matplotlib cannot make its configuration directory. Below
    a regular file even root cannot create it (file permissions would not stop root)."""
    (tmp_path / "plain").write_text("a file, not a directory\n")
    monkeypatch.setenv("HOME", str(tmp_path / "plain" / "home"))
    for var in ("MPLCONFIGDIR", "XDG_CONFIG_HOME", "XDG_CACHE_HOME"):
        monkeypatch.delenv(var, raising=False)
    out = tmp_path / "res"
    proc = run_cli(["--ssp", real_ssp, "--scenarios", "I", "--controllers", "baseline",
                    "--t-end", "1", "--out", out], tmp_path / "tmp")
    assert_clean_exit(proc, 0, ["1 run(s)"], tmp_path / "tmp")
    assert "Exception ignored" not in proc.stderr and "matplotlib" not in proc.stderr
    assert check_output_dir(out).meta["batch"]["figures"] == "3 written"


def test_figures_that_could_not_be_written_are_named_in_the_success_line(real_ssp, tmp_path,
                                                                         monkeypatch):
    """A user's matplotlibrc asks for LaTeX text, and there is no LaTeX: the tables are written,
    the figures are not, and the last line says so."""
    import shutil

    if shutil.which("latex"):
        pytest.skip("LaTeX is installed: text.usetex would work")
    conf = tmp_path / "mplconfig"
    conf.mkdir()
    (conf / "matplotlibrc").write_text("text.usetex: True\n")
    monkeypatch.setenv("MPLCONFIGDIR", str(conf))
    out = tmp_path / "res"
    proc = run_cli(["--ssp", real_ssp, "--scenarios", "I", "--controllers", "baseline",
                    "--t-end", "1", "--out", out], tmp_path / "tmp")
    line = assert_clean_exit(proc, 0, [f"results in {out} (figures not written: plotting "
                                       "failed: RuntimeError"], tmp_path / "tmp")
    st = check_output_dir(out)
    assert st.meta["batch"]["figures"].startswith("not written (plotting failed")
    assert line.endswith(")") and not (out / "figures").exists()


def test_no_module_changes_the_process_umask_and_files_get_the_usual_mode(real_ssp, tmp_path):
    """Importing the master must not set the umask (``os.umask(0)`` at import, even restored
    at once, gives files made meanwhile by other threads mode 0666); written files still get
    ``0666`` less the umask."""
    import subprocess
    import sys

    from harness import ROOT

    probe = ("import os, sys\n"
             "calls = []\n"
             "real = os.umask\n"
             "os.umask = lambda m: (calls.append(m), real(m))[1]\n"
             "import cosim.run, cosim.study.batches, cosim.study.montecarlo, "
             "cosim.study.envelope.command\n"
             "sys.exit(f'os.umask called with {calls}' if calls else 0)\n")
    proc = subprocess.run([sys.executable, "-c", probe], cwd=ROOT, capture_output=True,
                          text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr[-2000:]
    out = tmp_path / "res"
    old = os.umask(0o027)
    try:
        proc = run_cli(["--ssp", real_ssp, *BATCHES["matrix"], "--out", out], tmp_path / "tmp")
    finally:
        os.umask(old)
    assert_clean_exit(proc, 0, ["1 run(s)"], tmp_path / "tmp")
    modes = {p.name: p.stat().st_mode & 0o777 for p in out.rglob("*") if p.is_file()}
    assert modes and set(modes.values()) == {0o640}, modes


def test_envelope_delay_limit_beyond_the_declared_range_is_refused(tmp_path):
    out = tmp_path / "o"
    args = [a if a != "0.02" else "150" for a in BATCHES["envelope"]]
    proc = run_cli([*args, "--out", out], tmp_path / "tmp")
    _clean_exit(proc, 2, ["--delay-limit 150 s", ".delay = 150", "out of range", "[0, 100]"],
                tmp_path / "tmp", "envelope")
    assert not out.exists() and "delay margin" not in proc.stderr
