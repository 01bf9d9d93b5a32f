"""Fault injection, output side (issue 10): however a batch ends, the output directory tells the
truth and the CLI ends with its documented status, one outcome line and no traceback.

Every case runs ``cosim/run.py`` in a subprocess (``harness.run_cli``/``start_cli``) with a private
``TMPDIR`` that must be empty afterwards (unpacked SSP/FMUs removed on every exit path), mostly into
a copy of an earlier batch (``seeded``: scenarios II, III, 2 s, figures, plus files of other
commands) so that anything left of that batch is caught by ``harness.check_output_dir``.
"""

from __future__ import annotations

import hashlib
import os
import time

import psutil
import pytest

from harness import (assert_clean_exit, check_campaign_dir, check_output_dir, kept_digests,
                     readme_runs, run_cli, start_cli, tree_digest)
from harness import wait_for_handlers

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
    second = run_cli(["--ssp", real_ssp, "--scenarios", "III", "--t-end", "1", "--out", seeded,
                      "--no-plots"], tmp_path / "tmp2")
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
    # found up front (cosim/validation.py), before anything is simulated or staged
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
    from cosim.montecarlo import seed_ranges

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
