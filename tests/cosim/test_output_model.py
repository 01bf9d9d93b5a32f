"""The output model in-process: lock, staging, carry-over, commit, the writing flow of a
batch with a stand-in runner, the scratch root, and the texts that must not lie."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import tempfile
import textwrap
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import pytest

from cosim.batch import output_dir as od
from cosim.batch.output_dir import MATRIX_OWNED, BatchOutput, OutputBusy, OutputError
from cosim.common import signals
from cosim.common.scratch import PREFIX, ScratchRoot, remove_stale_roots
from cosim.common.types import RunResult, RunSpec
from cosim.engine.schedule import exceeds
from cosim.study.batches import reconcile_timeseries, run_matrix
from cosim.study.montecarlo import RunRow, seed_coverage, seed_ranges, summary_markdown

ROOT = Path(__file__).resolve().parents[2]
NAMES = ("V", "V_ref", "gamma", "gamma_ref", "theta", "q", "h", "alpha", "Phi", "delta_e",
         "Phi_c", "delta_e_c")


def _result(scen: str, ctrl: str, status: str = "ok", n: int = 11) -> RunResult:
    spec = RunSpec(ssp="x.ssp", scenario=scen, controller=ctrl, t_end=0.1)
    if status == "error" and n == 0:
        return RunResult(spec, "error", message="L1Pitch: fmi2DoStep at t = 0.00 s failed")
    t = np.arange(n) * 0.01
    data = np.zeros((n, len(NAMES)))
    data[:, 0] = 7000.0 + np.sin(t)
    data[:, 1] = 7000.0
    data[:, 2] = 0.01 * t
    return RunResult(spec, status, t[-1] if status == "unstable" else None,
                     "boom" if status == "error" else "", t, NAMES, data,
                     info={"wall_time_s": 0.5} if status != "error" else {})


def _dir(path: Path, files: dict[str, str]) -> Path:
    for rel, text in files.items():
        p = path / rel
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_text(text)
    return path


def _owned(path: Path, files: dict[str, str]) -> Path:
    """:func:`_dir` with the marker of a batch: an output directory a batch may replace."""
    return _dir(path, {**files, od.MARKER: od.MARKER_TEXT})


# -- BatchOutput ------------------------------------------------------------------------------

def test_commit_replaces_owned_entries_and_keeps_the_others(tmp_path):
    out = _owned(tmp_path / "res", {"metrics.csv": "old", "timeseries/VI_baseline.csv": "old",
                                  "performance.md": "perf", "montecarlo/runs.csv": "mc",
                                  ".metrics.csv.a1b2c3d4.tmp": "junk"})
    with BatchOutput(out, MATRIX_OWNED) as bo:
        assert bo.staging.parent == tmp_path and bo.lock_path.read_text() == f"{os.getpid()}\n"
        _dir(bo.staging, {"metrics.csv": "new", "timeseries/I_baseline.csv": "new"})
        assert sorted(bo.carry_over()) == ["montecarlo", "performance.md"]
        bo.commit()
    files = sorted(str(p.relative_to(out)) for p in out.rglob("*") if p.is_file())
    assert files == [od.MARKER, "metrics.csv", "montecarlo/runs.csv", "performance.md",
                     "timeseries/I_baseline.csv"]
    assert (out / "metrics.csv").read_text() == "new"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["res"]   # no lock, no staging left


def test_commit_without_rename_exchange(tmp_path, monkeypatch):
    monkeypatch.setattr(od, "_exchange", lambda a, b: False)
    out = _owned(tmp_path / "res", {"metrics.csv": "old"})
    with BatchOutput(out, MATRIX_OWNED) as bo:
        _dir(bo.staging, {"metrics.csv": "new"})
        bo.commit()
    assert (out / "metrics.csv").read_text() == "new"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["res"]


def test_commit_swaps_out_in_one_step_where_the_kernel_can(tmp_path, monkeypatch):
    """What the ``renameat2`` exchange buys (cosim/batch/output_dir.py): ``out`` exists at every
    instant of the commit, holding the old batch or the new one; the commit never renames
    ``out`` away, as the two-rename fallback does (a reader between those renames finds no
    ``out``): the staging directory itself becomes ``out``."""
    a, b = tmp_path / "probe-a", tmp_path / "probe-b"
    a.mkdir()
    b.mkdir()
    if not od._exchange(a, b):
        pytest.skip("no RENAME_EXCHANGE on this kernel or file system")
    out = _owned(tmp_path / "res", {"metrics.csv": "old"})
    real = os.rename

    def rename(src, dst, *args, **kw):
        assert Path(src) != out, "out renamed away: a moment without it"
        return real(src, dst, *args, **kw)

    monkeypatch.setattr(od.os, "rename", rename)
    with BatchOutput(out, MATRIX_OWNED) as bo:
        _dir(bo.staging, {"metrics.csv": "new"})
        staged = bo.staging.stat().st_ino
        bo.commit()
    assert out.stat().st_ino == staged and (out / "metrics.csv").read_text() == "new"


def test_abandoned_batch_leaves_the_target_untouched(tmp_path):
    out = _owned(tmp_path / "res", {"metrics.csv": "old"})
    with pytest.raises(KeyboardInterrupt):
        with BatchOutput(out, MATRIX_OWNED) as bo:
            _dir(bo.staging, {"metrics.csv": "new"})
            raise KeyboardInterrupt
    assert (out / "metrics.csv").read_text() == "old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["res"]


def test_lock_held_by_a_live_process_is_refused(tmp_path):
    out = tmp_path / "res"
    holder = subprocess.Popen(
        [sys.executable, "-c", textwrap.dedent(f"""
            import time
            from cosim.batch.output_dir import BatchOutput
            with BatchOutput({str(out)!r}, ["metrics.csv"]):
                print("locked", flush=True)
                time.sleep(60)
        """)], stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "locked"
        with pytest.raises(OutputBusy, match=f"another batch is writing it \\(pid {holder.pid},"):
            BatchOutput(out, MATRIX_OWNED).open()
        assert (tmp_path / ".res.lock").read_text().strip() == str(holder.pid)
    finally:
        holder.kill()
        holder.wait()
    with BatchOutput(out, MATRIX_OWNED) as bo:   # the kernel dropped the dead holder's lock
        assert bo.lock_path.read_text().strip() == str(os.getpid())


def test_a_forked_child_of_a_killed_batch_does_not_keep_the_lock(tmp_path):
    """The lock is the batch process's alone: a forked child (a run) closes its inherited copy
    (filelock's fork hook), so a child still alive after its batch was killed does not block the
    next batch (with a bare ``flock`` it held the lock for as long as it lived)."""
    out = tmp_path / "res"
    holder = subprocess.Popen(
        [sys.executable, "-c", textwrap.dedent(f"""
            import os, sys, time
            from cosim.batch.output_dir import BatchOutput
            bo = BatchOutput({str(out)!r}, ["metrics.csv"]).open()
            ready_r, ready_w = os.pipe()
            child = os.fork()
            if child == 0:            # a run child that outlives its batch
                os.write(ready_w, b"1")   # running its own code: the fork hooks have run
                time.sleep(120)
                os._exit(0)
            os.read(ready_r, 1)       # not before the child runs (a loaded machine may delay it)
            print(child, flush=True)
            os._exit(0)               # the batch dies without releasing anything (as SIGKILL)
        """)], stdout=subprocess.PIPE, text=True)
    child = int(holder.stdout.readline())
    holder.wait()
    try:
        os.kill(child, 0)  # still alive
        with BatchOutput(out, MATRIX_OWNED) as bo:
            assert bo.lock_path.read_text() == f"{os.getpid()}\n"
    finally:
        os.kill(child, signal.SIGKILL)


def test_stale_lock_and_staging_of_a_dead_pid_are_taken_over(tmp_path):
    dead = subprocess.Popen(["true"])
    dead.wait()
    (tmp_path / ".res.lock").write_text(f"{dead.pid}\n")
    _dir(tmp_path / f".res.staging-{dead.pid}", {"metrics.csv": "half"})
    with BatchOutput(tmp_path / "res", MATRIX_OWNED) as bo:
        assert bo.lock_path.read_text() == f"{os.getpid()}\n"
        assert not (tmp_path / f".res.staging-{dead.pid}").exists()
    assert not (tmp_path / ".res.lock").exists()


@pytest.mark.parametrize("case, words", [
    ("file", "is a file, not a directory"),
    ("below-file", "f is a file, not a directory"),
    ("cwd", "directory of its own"),
    ("protected", "directory of its own"),
])
def test_unusable_out_is_refused_before_anything_is_written(tmp_path, monkeypatch, case, words):
    (tmp_path / "f").write_text("x")
    protect: list[Path] = []
    target = {"file": tmp_path / "f", "below-file": tmp_path / "f" / "res",
              "cwd": tmp_path, "protected": tmp_path / "p"}[case]
    if case == "cwd":
        monkeypatch.chdir(tmp_path / "..")
        target = Path(os.getcwd())
    if case == "protected":
        (tmp_path / "p" / "repo").mkdir(parents=True)
        protect = [tmp_path / "p" / "repo"]
    with pytest.raises(OutputError, match=words):
        BatchOutput(target, MATRIX_OWNED, protect=protect).open()
    assert not list(tmp_path.glob(".*"))


# -- the writing flow of a batch --------------------------------------------------------------

def _specs(*names: str) -> list[RunSpec]:
    return [RunSpec(ssp="x.ssp", scenario=n.split("_")[0], controller=n.split("_")[1], t_end=0.1)
            for n in names]


OPTIONS = {"engine": "fmi", "scheme": "gauss-seidel", "seed": 1, "t_end": 0.1, "step": 0.01,
           "overrides": {}, "scenarios": ["I"], "controllers": ["baseline", "augmented"]}


class _FakeRunner:
    """A stand-in runner: delivers ``results``, then raises ``then``."""

    def __init__(self, results, then=None):
        self.results, self.then = results, then

    def run(self, specs, on_result=None):
        for r in self.results:
            on_result(r)
        if self.then is not None:
            raise self.then
        return self.results


def _fake_execute(results, then=None):
    def execute(specs, *, workers, scheduler, progress, on_result, keep=True):
        return _FakeRunner(results, then).run(specs, on_result)
    return execute


def test_batch_with_an_error_run_writes_report_and_rows(tmp_path, capsys):
    out = tmp_path / "res"
    res = [_result("I", "baseline"), _result("I", "augmented", "error", n=0)]
    status = run_matrix(_specs("I_baseline", "I_augmented"), OPTIONS, out, workers=None,
                        scheduler=None, plots=False, full_timeseries=False,
                        runner=_FakeRunner(res))
    assert status == 1
    assert "1 of 2 run(s) failed, first I_augmented" in capsys.readouterr().err
    rows = (out / "metrics.csv").read_text().splitlines()
    # header, the ok run's four tracking and six activity rows, the failed run's four
    assert "I,augmented,V,Linf,nan,error,,," in rows and len(rows) == 1 + 10 + 4
    readme = (out / "README.md").read_text()
    assert "| I_augmented | error | - | none | L1Pitch: fmi2DoStep" in readme
    meta = json.loads((out / "run_metadata.json").read_text())
    assert meta["batch"]["state"] == "complete" and meta["batch"]["runs_failed"] == 1
    assert [p.name for p in (out / "timeseries").iterdir()] == ["I_baseline.csv"]


def test_interrupted_batch_is_committed_with_what_finished(tmp_path):
    out = _owned(tmp_path / "res", {"timeseries/VI_baseline.csv": "old", "metrics.csv": "old"})
    status = run_matrix(_specs("I_baseline", "I_augmented", "V_baseline"), OPTIONS, out,
                        workers=None, scheduler=None, plots=True, full_timeseries=False,
                        runner=_FakeRunner([_result("I", "baseline")], KeyboardInterrupt()))
    assert status == 130
    meta = json.loads((out / "run_metadata.json").read_text())
    assert meta["interrupted"] is True and meta["batch"]["state"] == "interrupted"
    assert meta["batch"]["figures"] == "not written (batch interrupted)"
    assert sorted(p.name for p in (out / "timeseries").iterdir()) == ["I_baseline.csv"]
    assert "Interrupted (Ctrl-C) after 1 of 3 planned run(s)" in (out / "README.md").read_text()


@pytest.mark.parametrize("signum, status, word", [(signal.SIGTERM, 143, "Terminated (SIGTERM)"),
                                                  (signal.SIGHUP, 129, "Terminated (SIGHUP)")])
def test_batch_stopped_by_sigterm_or_sighup_names_the_signal(tmp_path, capsys, signum, status,
                                                             word):
    from cosim.common.signals import BatchInterrupt

    out = tmp_path / "res"
    got = run_matrix(_specs("I_baseline", "I_augmented"), OPTIONS, out, workers=None,
                     scheduler=None, plots=True, full_timeseries=False,
                     runner=_FakeRunner([_result("I", "baseline")], BatchInterrupt(signum)))
    assert got == status
    assert capsys.readouterr().err.strip().endswith(
        f"cosim/run.py: {word[0].lower()}{word[1:]}; saved 1 of 2 run(s) in {out}")
    meta = json.loads((out / "run_metadata.json").read_text())
    assert meta["batch"]["state"] == "interrupted"
    assert meta["batch"]["signal"] == signal.Signals(signum).name
    assert f"{word} after 1 of 2 planned run(s)" in (out / "README.md").read_text()


def test_sigterm_before_any_run_finished_leaves_out_unchanged(tmp_path, capsys):
    from cosim.common.signals import BatchInterrupt

    out = _owned(tmp_path / "res", {"metrics.csv": "old"})
    got = run_matrix(_specs("I_baseline"), OPTIONS, out, workers=None, scheduler=None,
                     plots=False, full_timeseries=False,
                     runner=_FakeRunner([], BatchInterrupt(signal.SIGTERM)))
    assert got == 143
    assert "terminated (SIGTERM) before any run finished" in capsys.readouterr().err
    assert sorted(p.name for p in out.iterdir()) == [od.MARKER, "metrics.csv"]


@pytest.mark.parametrize("ending, status", [(KeyboardInterrupt(), 130),
                                            (OSError("Timed out trying to connect"), 1)])
def test_batch_without_a_finished_run_leaves_out_unchanged(tmp_path, capsys, ending, status):
    out = _owned(tmp_path / "res", {"metrics.csv": "old"})
    got = run_matrix(_specs("I_baseline"), OPTIONS, out, workers=None, scheduler="tcp://x:1",
                     plots=False, full_timeseries=False, runner=_FakeRunner([], ending))
    assert got == status and "left unchanged" in capsys.readouterr().err
    assert sorted(p.name for p in out.iterdir()) == [od.MARKER, "metrics.csv"]
    assert (out / "metrics.csv").read_text() == "old"


def test_ctrl_c_between_time_series_and_record_cannot_list_a_run_without_data(tmp_path,
                                                                               monkeypatch):
    """The race: the interrupt arrives after the file is written but before the run
    is recorded; the run is then not listed and its file is not kept."""
    import cosim.study.results_io as rio

    real = rio.write_timeseries
    calls = []

    def write_then_interrupt(out, res, full=False, **kw):
        path = real(out, res, full, **kw)
        calls.append(res.spec.name)
        if len(calls) == 2:
            raise KeyboardInterrupt
        return path

    monkeypatch.setattr(rio, "write_timeseries", write_then_interrupt)
    out = tmp_path / "res"
    status = run_matrix(_specs("I_baseline", "I_augmented"), OPTIONS, out, workers=None,
                        scheduler=None, plots=False, full_timeseries=False,
                        runner=_FakeRunner([_result("I", "baseline"),
                                               _result("I", "augmented")]))
    assert status == 130
    meta = json.loads((out / "run_metadata.json").read_text())
    assert [r["name"] for r in meta["runs"]] == ["I_baseline"]
    assert [p.name for p in (out / "timeseries").iterdir()] == ["I_baseline.csv"]
    assert {ln.split(",")[1] for ln in (out / "metrics.csv").read_text().splitlines()[1:]} == \
        {"baseline"}


def test_reconcile_timeseries(tmp_path):
    _dir(tmp_path, {"timeseries/stale.csv": "x"})
    reconcile_timeseries(tmp_path, [_result("I", "baseline"), _result("I", "augmented",
                                                                      "error", n=0)], False)
    assert [p.name for p in (tmp_path / "timeseries").iterdir()] == ["I_baseline.csv"]


# -- scratch root -----------------------------------------------------------------------------

def test_scratch_root_is_removed_and_tmpdir_restored(tmp_path, monkeypatch):
    monkeypatch.setenv("TMPDIR", str(tmp_path))
    monkeypatch.setattr(tempfile, "tempdir", None)
    dead = subprocess.Popen(["true"])
    dead.wait()
    stale = tmp_path / f"{PREFIX}{dead.pid}-abc"
    _dir(stale, {"hsvl1-ssp-x/SystemStructure.ssd": "x"})
    with pytest.raises(RuntimeError):
        with ScratchRoot() as root:
            assert not stale.exists()
            assert os.environ["TMPDIR"] == str(root.path) == tempfile.gettempdir()
            Path(tempfile.mkdtemp(prefix="hsvl1-ssp-")).joinpath("f").write_text("x")
            raise RuntimeError("a batch that fails")
    assert os.environ["TMPDIR"] == str(tmp_path) and list(tmp_path.iterdir()) == []


def test_stale_roots_of_live_processes_are_kept(tmp_path):
    live = tmp_path / f"{PREFIX}{os.getpid()}-abc"
    live.mkdir()
    assert remove_stale_roots(tmp_path) == [] and live.exists()


# -- texts that must not lie ------------------------------------------------------------------

def test_envelope_message_shows_the_difference():
    assert exceeds(20.0000412, 20.0, "deg", 3) == "20.00004 deg > 20 deg"
    assert exceeds(35.21, 20.0, "deg", 3) == "35.2 deg > 20 deg"
    assert exceeds(2000.31, 2000.0, "ft/s") == "2000.3 ft/s > 2000 ft/s"


def test_interrupted_campaign_summary_says_which_seeds_ran():
    def row(seed, scen, ctrl):
        return RunRow(seed, scen, ctrl, {"V_Linf": 1.0, "V_L2": 1.0, "gamma_Linf": 1.0,
                                         "gamma_L2": 1.0}, "ok", None, 1.0, "")
    rows = [row(5, "II", "baseline"), row(5, "II", "augmented"), row(6, "II", "baseline"),
            row(8, "II", "augmented")]
    assert seed_ranges([9, 5, 6, 7, 12]) == "5..7, 9, 12"
    assert seed_coverage(rows, 2) == {"ran": "5..6, 8", "complete": "5"}
    opts = {"seed_first": 5, "seed_last": 14, "n_seeds": 10, "runs_planned": 20,
            "interrupted": True, "groups": 2, "t_end": 1.0}
    text = summary_markdown(rows, opts)
    assert "Seeds planned 5..14" in text
    assert ("interrupted (Ctrl-C) after 4 of 20 planned runs. Seeds that ran: 5..6, 8; of "
            "these, complete (every scenario and controller): 5.") in text
    full = summary_markdown(rows, {**opts, "runs_planned": 4, "interrupted": False})
    assert "Not the full campaign" not in full and "Seeds 5..14" in full


def test_report_of_error_rows_and_missing_wall_time(tmp_path):
    from cosim.study.report import write_report
    from cosim.study.results_io import write_metadata, write_metrics

    res = [_result("V", "baseline", "unstable"), _result("V", "augmented", "error", n=0)]
    write_metrics(tmp_path, res)
    write_metadata(tmp_path, res, {"options": OPTIONS})
    text = write_report(tmp_path).read_text()
    assert ("| V | baseline unstable at 0.10 s, augmented failed (error) | baseline unstable, "
            "augmented stable | n/a (a run failed) |") in text
    assert "| V_augmented | error | - | none |" in text
    assert "| V | V [ft/s] | Linf | 0.0998 (unstable at 0.10 s) | failed |" in text


def test_failure_while_writing_leaves_out_unchanged(tmp_path, monkeypatch, capsys):
    import cosim.study.report as report

    def disk_full(out):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(report, "write_report", disk_full)
    out = _owned(tmp_path / "res", {"metrics.csv": "old"})
    status = run_matrix(_specs("I_baseline"), OPTIONS, out, workers=None, scheduler=None,
                        plots=False, full_timeseries=False,
                        runner=_FakeRunner([_result("I", "baseline")]))
    assert status == 1
    assert "cannot write the results: OSError: [Errno 28] No space left on device" in \
        capsys.readouterr().err
    assert sorted(p.name for p in out.iterdir()) == [od.MARKER, "metrics.csv"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["res"]


@pytest.mark.parametrize("ending, status, words", [
    (OSError("Timed out trying to connect to tcp://x:1"), 1, "error: OSError: Timed out"),
    (KeyboardInterrupt(), 130, "interrupted before any run finished")])
def test_campaign_without_a_finished_run_leaves_montecarlo_unchanged(tmp_path, monkeypatch,
                                                                      capsys, ending, status,
                                                                      words):
    import cosim.runner.execution
    from cosim.study.batches import run_campaign_batch

    monkeypatch.setattr(cosim.runner.execution, "execute", _fake_execute([], ending))
    out = _owned(tmp_path / "res", {"montecarlo/runs.csv": "old", "metrics.csv": "old"})
    spec = RunSpec(ssp="x.ssp", scenario="II", controller="baseline", t_end=0.1)
    got = run_campaign_batch([spec], 3, 1, OPTIONS, out, workers=None, scheduler="tcp://x:1",
                             plots=False)
    err = capsys.readouterr().err
    assert got == status and words in err and "left unchanged" in err
    assert (out / "montecarlo" / "runs.csv").read_text() == "old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["res"]


def test_interrupted_campaign_is_committed_and_keeps_the_matrix_files(tmp_path, monkeypatch):
    import cosim.runner.execution
    from cosim.study.batches import run_campaign_batch

    spec = RunSpec(ssp="x.ssp", scenario="II", controller="baseline", t_end=0.1)
    first = _result("II", "baseline")
    first.spec = RunSpec(ssp="x.ssp", scenario="II", controller="baseline", t_end=0.1, seed=4)
    monkeypatch.setattr(cosim.runner.execution, "execute",
                        _fake_execute([first], KeyboardInterrupt()))
    out = _owned(tmp_path / "res", {"montecarlo/box_II.png": "old campaign", "performance.md": "p"})
    assert run_campaign_batch([spec], 3, 4, OPTIONS, out, workers=None, scheduler=None,
                              plots=True) == 130
    mc = out / "montecarlo"
    assert sorted(p.name for p in mc.iterdir()) == [
        "campaign.json", "judgment_sensitivity.csv", "judgment_sensitivity.parquet", "runs.csv",
        "runs.parquet", "summary.md"]
    summary = (mc / "summary.md").read_text()
    assert "after 1 of 3 planned runs. Seeds that ran: 4;" in summary
    assert json.loads((mc / "campaign.json").read_text())["options"]["seeds_run"] == "4"
    assert (out / "performance.md").read_text() == "p"


@pytest.mark.parametrize("batch, statuses, interrupted, code, line", [
    ({"state": "complete", "wall_time_total_s": 2.04}, ["ok", "unstable"], False, 0,
     "2 run(s) in 2.0 s; results in OUT"),
    ({"state": "complete"}, ["ok", "error"], False, 1,
     "cosim/run.py: error: 1 of 2 run(s) failed, first I_augmented: boom; results in OUT"),
    ({"state": "failed", "error": "CommClosedError: lost"}, ["ok"], False, 1,
     "cosim/run.py: error: CommClosedError: lost; saved 1 of 3 run(s) in OUT"),
    ({"state": "interrupted"}, ["ok", "error"], True, 130,
     "cosim/run.py: interrupted; saved 2 of 3 run(s) in OUT; 1 failed"),
])
def test_outcome_line(batch, statuses, interrupted, code, line):
    from cosim.study.batches import outcome

    # one status per run done, fewer than the two controllers when the batch stopped early
    done = [_result("I", c, st) for c, st in zip(("baseline", "augmented"), statuses, strict=False)]
    assert outcome(batch, done, 3 if batch["state"] != "complete" else 2, "OUT",
                   "cosim/run.py", interrupted) == (code, line)


def test_failed_fallback_swap_puts_the_previous_batch_back(tmp_path, monkeypatch):
    monkeypatch.setattr(od, "_exchange", lambda a, b: False)
    real = os.rename

    def rename(a, b):
        if Path(a).name.startswith(".res.staging-") and not Path(a).name.endswith("-old"):
            raise OSError(5, "Input/output error")
        return real(a, b)

    monkeypatch.setattr(od.os, "rename", rename)
    out = _owned(tmp_path / "res", {"metrics.csv": "old"})
    with pytest.raises(OSError, match="Input/output error"):
        with BatchOutput(out, MATRIX_OWNED) as bo:
            _dir(bo.staging, {"metrics.csv": "new"})
            bo.commit()
    assert (out / "metrics.csv").read_text() == "old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["res"]


def test_batch_stopped_by_a_cluster_error_is_committed_as_failed(tmp_path, capsys):
    out = tmp_path / "res"
    status = run_matrix(_specs("I_baseline", "I_augmented"), OPTIONS, out, workers=None,
                        scheduler="tcp://x:1", plots=True, full_timeseries=False,
                        runner=_FakeRunner([_result("I", "baseline")],
                                              RuntimeError("scheduler lost\nmore lines")))
    assert status == 1
    assert capsys.readouterr().err.strip().splitlines()[-1] == (
        f"cosim/run.py: error: RuntimeError: scheduler lost; saved 1 of 2 run(s) in {out}")
    meta = json.loads((out / "run_metadata.json").read_text())
    assert meta["batch"]["state"] == "failed" and meta["batch"]["figures"] == \
        "not written (batch failed)"
    readme = (out / "README.md").read_text()
    assert "Stopped by an error after 1 of 2 planned run(s)" in readme
    assert "Batch error: RuntimeError: scheduler lost" in readme


@pytest.mark.parametrize("exchange", [True, False])
def test_mount_point_out_is_committed_entry_by_entry(tmp_path, monkeypatch, exchange):
    out = _owned(tmp_path / "vol", {"metrics.csv": "old", "figures/fig05_I_tracking.png": "old",
                                  "timeseries/VI_baseline.csv": "old", "performance.md": "p"})
    real_ismount = os.path.ismount
    monkeypatch.setattr(od.os.path, "ismount", lambda p: Path(p) == out or real_ismount(p))
    if not exchange:
        monkeypatch.setattr(od, "_exchange", lambda a, b: False)
    with BatchOutput(out, MATRIX_OWNED) as bo:
        assert bo.inplace and bo.staging.parent == out and bo.lock_path.parent == out
        _dir(bo.staging, {"metrics.csv": "new", "timeseries/I_baseline.csv": "new"})
        assert bo.carry_over() == ["performance.md"]
        bo.commit()
    files = sorted(str(p.relative_to(out)) for p in out.rglob("*"))
    assert files == [od.MARKER, "metrics.csv", "performance.md", "timeseries",
                     "timeseries/I_baseline.csv"]
    assert (out / "metrics.csv").read_text() == "new"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["vol"]


@contextmanager
def _sigterm_inside(monkeypatch, name: str, directory: Path) -> Iterator[list]:
    """SIGTERM to this process from inside ``os.<name>`` (``open``, ``mkdir``) of a path in
    ``directory``, right after the real call: the handler of the batch (installed here) runs
    before the caller can hold what was created, the worst moment for a leak. Yields the list
    of calls that sent it (one)."""
    real = getattr(os, name)
    sent: list = []

    def call_then_signal(path, *args, **kwargs):
        out = real(path, *args, **kwargs)
        if not sent and Path(path).parent == directory:
            sent.append(path)
            os.kill(os.getpid(), signal.SIGTERM)
        return out

    previous = {s: signal.getsignal(s) for s in signals.STOP_SIGNALS}
    signals.install_stop_handlers()
    monkeypatch.setattr(os, name, call_then_signal)
    try:
        yield sent
    finally:
        monkeypatch.setattr(os, name, real)
        for s, handler in previous.items():
            signal.signal(s, handler)
        signals.STOP.clear()
    assert sent, f"os.{name} was not called in {directory}"


@pytest.mark.parametrize("where", ["open", "mkdir"])
def test_a_stop_signal_while_the_scratch_root_is_made_leaks_nothing(tmp_path, monkeypatch, where):
    """The race of a CI run: SIGTERM just after the first ``gettempdir`` of the process created
    its probe file (``os.open``) left that file in TMPDIR; just after ``mkdtemp`` made the root
    (``os.mkdir``) it would leave the root."""
    monkeypatch.setenv("TMPDIR", str(tmp_path))
    monkeypatch.setattr(tempfile, "tempdir", None)
    with _sigterm_inside(monkeypatch, where, tmp_path):
        with pytest.raises(signals.BatchInterrupt) as caught:
            with ScratchRoot():
                raise AssertionError("the batch must not start after the signal")
    assert caught.value.signum == signal.SIGTERM
    assert os.environ["TMPDIR"] == str(tmp_path) and list(tmp_path.iterdir()) == []


def test_a_stop_signal_while_the_output_is_opened_leaks_nothing(tmp_path, monkeypatch):
    """SIGTERM just after the staging directory was made: no lock file, no staging directory
    left beside ``out``, and ``out`` untouched."""
    out = _owned(tmp_path / "res", {"metrics.csv": "old"})
    with _sigterm_inside(monkeypatch, "mkdir", tmp_path):
        with pytest.raises(signals.BatchInterrupt):
            with BatchOutput(out, MATRIX_OWNED):
                raise AssertionError("the batch must not start after the signal")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["res"]
    assert (out / "metrics.csv").read_text() == "old"


def test_a_stop_signal_while_out_is_probed_leaks_nothing(tmp_path, monkeypatch):
    """SIGTERM just after the writability probe of ``--out`` was made (planning): no
    ``.hsvl1-probe-*`` is left in the user's directory."""
    from cosim.cli.validation import check_output_dir

    with _sigterm_inside(monkeypatch, "mkdir", tmp_path):
        with pytest.raises(signals.BatchInterrupt):
            check_output_dir(tmp_path / "res")
    assert list(tmp_path.iterdir()) == []
