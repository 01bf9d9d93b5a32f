"""One scenario-matrix batch: execute the runs, write their files, replace ``--out`` at the end.

The output model is :mod:`cosim.batch.output_dir`. In short: every file goes to a private staging
directory; time series as each run arrives, the rest when the batch ends; the staging directory then
replaces the batch's own files in ``--out`` at once. How the batch ends decides what is committed:

===============================  ==========================================================  ====
ending                           ``--out`` afterwards                                        exit
===============================  ==========================================================  ====
all runs finished ok/unstable    this batch, ``state = complete``                            0
some runs ended in ``error``     this batch, their rows ``status = error`` with the reason   1
stop signal after N of M runs    this batch's N runs, ``interrupted`` (N = M: ``complete``)  130*
batch error (cluster lost, ...)  this batch's N runs, ``state = failed`` with the reason     1
no run finished (signal, error)  unchanged: the previous batch stays whole                   130*/1
writing failed (disk full, ...)  unchanged                                                   1
===============================  ==========================================================  ====

(*) A stop signal (:mod:`cosim.common.signals`, seen through :mod:`cosim.batch.outcome`) ends
the batch with ``128 + signum``: 130 for SIGINT (Ctrl-C), 143 for SIGTERM, 129 for SIGHUP;
``run_metadata.json["batch"]["signal"]`` names it. One that comes while the batch writes its files
stops the figures only; the files are committed and the exit status is still ``128 + signum``.
The status and the last line are computed by :class:`cosim.batch.outcome.BatchOutcome`.

``run_metadata.json["batch"]`` and the README's section "This batch" say which it was. A run is
listed (``metrics.csv``, metadata, README) exactly when its time series, if it has data, is in the
staging directory: files are reconciled with the list of finished runs just before the commit, so a
Ctrl-C between writing a time series and recording its run cannot make them disagree.
"""

from __future__ import annotations

import shutil
import sys
import time
import uuid
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from cosim.batch.outcome import (
    CTRL_C,
    Attempt,
    BatchOutcome,
    stop_of_status,
)
from cosim.batch.output_dir import CAMPAIGN_OWNED, MATRIX_OWNED, BatchOutput, OutputError
from cosim.common.signals import STOP, signal_name
from cosim.common.types import RunResult, RunSpec

# modules, not names: the tests replace single functions of them (monkeypatch). cosim.study.plots,
# cosim.study.montecarlo and tqdm are imported where used: a run without figures, a matrix, a batch
# without a progress bar do not pay for them.
from cosim.runner import execution, progress
from cosim.runner.execution import Runner
from cosim.study import report, results_io

if TYPE_CHECKING:
    from cosim.study.montecarlo import Campaign


def _say(line: str) -> None:
    """A phase line (:func:`cosim.runner.progress.say`: nothing under ``--quiet``)."""
    progress.say(line)


def run_line(res: RunResult) -> str:
    """The one-line progress report of a finished run."""
    line = f"{res.spec.name}: {res.status}"
    if res.message:
        line += f" ({res.message})"
    wall = res.info.get("wall_time_s")
    if isinstance(wall, int | float):
        line += f" [{wall:.1f} s]"
    return line


def reconcile_timeseries(stage: Path, done: Sequence[RunResult], full: bool,
                         formats: Sequence[str] = ("csv",)) -> None:
    """Make ``stage/timeseries`` hold exactly one file per format per finished run that has
    data."""
    wanted = {n: r for r in done if results_io.has_timeseries(r)
              for n in results_io.timeseries_files(r.spec.name, formats)}
    ts = stage / "timeseries"
    if ts.is_dir():
        for p in ts.iterdir():
            if p.name not in wanted:
                p.unlink()
    for name, r in wanted.items():
        if not (ts / name).is_file():
            results_io.write_timeseries(stage, r, full=full, formats=[name.rpartition(".")[2]])


def _figures(stage: Path, done: Sequence[RunResult], options: dict[str, Any]) -> str:
    from cosim.study import plots

    try:
        paths = plots.plot_all(done, stage, options.get("scenario_names"),
                               stop=STOP.is_set)
    except plots.PlotsInterrupted:
        shutil.rmtree(stage / "figures", ignore_errors=True)
        return "not written (interrupted while plotting)"
    except Exception as exc:  # a figure must not cost the tables
        shutil.rmtree(stage / "figures", ignore_errors=True)
        why = f"{type(exc).__name__}: {exc}".strip().splitlines()[0]
        return f"not written (plotting failed: {why})"
    return f"{len(paths)} written" if paths else "none (no run with data)"


def write_batch(bo: BatchOutput, done: Sequence[RunResult], options: dict[str, Any],
                batch: dict[str, Any], *, skip_figures: str, full: bool) -> None:
    """Write tables, metadata, figures and README into the staging directory and commit it.

    ``skip_figures`` is the reason not to draw figures (``""``: draw them). ``batch``
    (``run_metadata.json["batch"]``) gets its ``figures`` entry here.
    """
    stage = bo.staging
    reconcile_timeseries(stage, done, full, options.get("formats") or ("csv",))
    if skip_figures:
        batch["figures"] = f"not written ({skip_figures})"
    else:  # up to half a minute for a full batch: said, timed and counted in the last line
        _say(f"drawing the figures of {len(done)} run(s) ...")
        t0 = time.perf_counter()
        batch["figures"] = _figures(stage, done, options)
        batch["figures_wall_s"] = time.perf_counter() - t0
    results_io.write_metrics(stage, done)
    results_io.write_metadata(stage, done, {"options": options, "batch": batch,
                                 "interrupted": batch["state"] == "interrupted"})
    bo.carry_over()
    report.write_report(stage)
    bo.commit()


def outcome(batch: Mapping[str, Any], done: Sequence[RunResult], planned: int, out: str,
            prog: str, interrupted: bool, signum: int = CTRL_C
            ) -> tuple[int, str]:
    """Exit status and the one-line outcome message of a committed batch (``cosim/README.md``,
    "Exit codes"); ``interrupted``: stopped by the signal ``signum``."""
    failed = [r for r in done if r.status == "error"]
    first = None
    if failed:
        why = failed[0].message.splitlines()[0] if failed[0].message else "no message"
        first = f"{failed[0].spec.name}: {why}"
    end = BatchOutcome(prog, out, planned, len(done), len(failed),
                       signum if interrupted else None,
                       str(batch.get("error")) if batch.get("state") == "failed" else "")
    wall = batch.get("wall_time_total_s")
    took = f" in {wall:.1f} s" if isinstance(wall, int | float) else ""
    figs = batch.get("figures_wall_s")
    took += f", figures {figs:.1f} s" if isinstance(figs, int | float) else ""
    return end.status, end.line(f"{len(done)} run(s){took}", first_failure=first,
                                note=figures_note(batch), count_failed_on_error=False)


def figures_note(batch: Mapping[str, Any]) -> str:
    """`` (figures not written: <reason>)`` when the figures were asked for and could not be
    written (``run_metadata.json["batch"]["figures"]``); empty otherwise."""
    figures = str(batch.get("figures", ""))
    if not figures.startswith("not written (") or figures == "not written (--no-plots)":
        return ""
    return f" (figures not written: {figures[len('not written ('):].removesuffix(')')})"


def run_matrix(specs: Sequence[RunSpec], options: dict[str, Any], out: str | Path, *,
               workers: int | None, scheduler: str | None, plots: bool, full_timeseries: bool,
               prog: str = "cosim/run.py", protect: Sequence[str | Path] = (),
               runner: Runner | None = None) -> int:
    """Run the batch ``specs`` into ``out`` (see the module docstring) on ``runner`` (default:
    :func:`cosim.runner.execution.pick_runner`); returns the exit status (2, one line on stderr:
    ``out`` cannot be used, checked before any simulation)."""
    runner = runner or execution.pick_runner(workers, scheduler)
    try:
        with BatchOutput(out, MATRIX_OWNED, protect=protect) as bo:
            return _matrix(bo, specs, options, runner, str(out), plots, full_timeseries, prog)
    except OutputError as exc:
        print(f"{prog}: error: {exc}", file=sys.stderr)
        return 2


def _matrix(bo: BatchOutput, specs: Sequence[RunSpec], options: dict[str, Any], runner: Runner,
            out: str, plots: bool, full_timeseries: bool, prog: str) -> int:
    batch: dict[str, Any] = {"id": uuid.uuid4().hex[:12], "runs_planned": len(specs),
                             "state": "complete", "error": ""}
    done: list[RunResult] = []

    formats = options.get("formats") or ("csv",)

    def on_result(res: RunResult) -> None:
        if res.data.size:
            results_io.write_timeseries(bo.staging, res, full=full_timeseries, formats=formats)
        done.append(res)
        _say(run_line(res))

    t0 = time.perf_counter()
    with Attempt() as runs:
        runner.run(specs, on_result)
    stop = runs.stop
    if runs.error:
        batch["state"] = "failed"
        batch["error"] = runs.error
    if stop is not None:
        batch["state"] = "interrupted"
        batch["signal"] = signal_name(stop)
    if not done:
        return _nothing_finished(bo, BatchOutcome(
            prog, out, signum=stop, error=batch["error"] if batch["state"] == "failed" else ""))
    if stop is not None and len(done) == len(specs):  # the signal came after the last run
        batch["state"] = "complete"
    order = {s.name: i for i, s in enumerate(specs)}
    done.sort(key=lambda r: order.get(r.spec.name, len(order)))
    options = {**options, "wall_time_total_s": time.perf_counter() - t0}
    batch["wall_time_total_s"] = options["wall_time_total_s"]
    batch["runs_finished"] = len(done)
    batch["runs_failed"] = sum(r.status == "error" for r in done)
    try:
        skip = ("--no-plots" if not plots else "batch interrupted" if stop is not None
                else "" if batch["state"] == "complete" else f"batch {batch['state']}")
        write_batch(bo, done, options, batch, skip_figures=skip, full=full_timeseries)
    except Exception as exc:  # disk full, permissions changed under us, ...
        bo.discard()
        print(f"{prog}: error: cannot write the results: {type(exc).__name__}: {exc}; "
              f"{out} left unchanged", file=sys.stderr)
        return 1
    if stop is None:  # one while the files were written: committed, and the batch stops
        stop = STOP.signum
    status, line = outcome(batch, done, len(specs), out, prog, stop is not None,
                           stop if stop is not None else CTRL_C)
    print(line, file=sys.stderr)
    return status


def run_campaign_batch(specs: Sequence[RunSpec], n: int, base_seed: int,
                       options: dict[str, Any], out: str | Path, *, workers: int | None,
                       scheduler: str | None, plots: bool, prog: str = "cosim/run.py",
                       protect: Sequence[str | Path] = ()) -> int:
    """A Monte-Carlo campaign (:func:`cosim.study.montecarlo.run_campaign`) as one batch that owns
    ``out/montecarlo`` (:data:`cosim.batch.output_dir.CAMPAIGN_OWNED`); returns the exit status.

    The campaign is staged like a matrix batch; when the kept matrix files are present the README
    is re-rendered, so that its campaign section is this campaign's summary. Exit status 2 (one
    line on stderr): ``out`` cannot be used (checked before any simulation).
    """
    from cosim.study import montecarlo

    try:
        with BatchOutput(out, CAMPAIGN_OWNED, protect=protect) as bo:
            ran = montecarlo.run_campaign(specs, n, base_seed, bo.staging, options,
                                          workers=workers, scheduler=scheduler, plots=plots)
            return _campaign(bo, *ran, len(specs) * n, out, prog)
    except OutputError as exc:
        print(f"{prog}: error: {exc}", file=sys.stderr)
        return 2


def _campaign(bo: BatchOutput, status: int, campaign: Campaign, planned: int, out: str | Path,
              prog: str) -> int:
    """Commit a campaign that ran (:func:`run_campaign_batch`); its exit status."""
    where = Path(out) / "montecarlo"
    stop = stop_of_status(status)
    n_err = sum(r.status == "error" for r in campaign.rows)
    end = BatchOutcome(prog, str(where), planned, len(campaign.rows), n_err, stop,
                       campaign.error, noun="Monte-Carlo run(s)")
    if not campaign.rows:
        return _nothing_finished(bo, end)
    try:
        from cosim.study.timeseries_formats import parquet_beside_csv

        parquet_beside_csv(bo.staging / "montecarlo")  # the campaign's tables for large campaigns
        bo.carry_over()
        stage = bo.staging
        if (stage / "metrics.csv").is_file() and (stage / "run_metadata.json").is_file():
            try:
                report.write_report(stage)
            except Exception as exc:  # an old matrix batch we cannot read: keep its README
                _say(f"{prog}: warning: README.md not re-rendered: "
                     f"{type(exc).__name__}: {exc}")
        bo.commit()
    except Exception as exc:
        bo.discard()
        print(f"{prog}: error: cannot write the results: {type(exc).__name__}: {exc}; "
              f"{where} left unchanged", file=sys.stderr)
        return 1
    late = STOP.signum
    if stop is None and late is not None:  # while the files were written
        end = BatchOutcome(prog, str(where), end.planned, end.finished, n_err, late,
                           campaign.error, noun=end.noun)
    print(end.line(f"{end.finished} of {end.planned} {end.noun}"), file=sys.stderr)
    return end.status


def _nothing_finished(bo: BatchOutput, end: BatchOutcome) -> int:
    """No run finished: discard the staging, leave ``end.where`` unchanged and say why (exit 1
    for an error, ``128 + signum`` for a stop signal)."""
    bo.discard()
    print(end.nothing_finished(), file=sys.stderr)
    return end.nothing_finished_status
