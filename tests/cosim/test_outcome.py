"""The ending of a batch (:class:`cosim.batch.outcome.BatchOutcome`): exit status and last line
of the matrix batch, the Monte-Carlo campaign and the envelope batch, word for word as
cosim/README.md, "Exit codes", states them."""

from __future__ import annotations

import signal

import pytest

from cosim.batch.outcome import Attempt, BatchOutcome
from cosim.common.signals import BatchInterrupt
from cosim.runner.execution import ClusterLost

MC = "Monte-Carlo run(s)"


@pytest.mark.parametrize("end, summary, status, line", [
    (BatchOutcome("p", "OUT/montecarlo", 16, 16, noun=MC), "16 of 16 " + MC, 0,
     "16 of 16 Monte-Carlo run(s); results in OUT/montecarlo"),
    (BatchOutcome("p", "OUT/montecarlo", 16, 16, 2, noun=MC), "16 of 16 " + MC, 1,
     "16 of 16 Monte-Carlo run(s); results in OUT/montecarlo; 2 failed"),
    (BatchOutcome("p", "OUT/montecarlo", 16, 5, 1, signal.SIGTERM, noun=MC), "", 143,
     "p: terminated (SIGTERM); saved 5 of 16 Monte-Carlo run(s) in OUT/montecarlo; 1 failed"),
    (BatchOutcome("p", "OUT/montecarlo", 16, 5, 1, error="lost the connection", noun=MC), "", 1,
     "p: error: lost the connection; saved 5 of 16 Monte-Carlo run(s) in OUT/montecarlo; "
     "1 failed"),
    (BatchOutcome("p", "OUT", 6, 6, 0, signal.SIGHUP), "", 129,
     "p: terminated (SIGHUP); saved 6 of 6 run(s) in OUT"),
    (BatchOutcome("p --envelope", "OUT/envelope", 40, 40), "p --envelope: 40 runs", 0,
     "p --envelope: 40 runs; results in OUT/envelope"),
])
def test_committed_batch(end, summary, status, line):
    assert end.status == status and end.line(summary) == line


def test_a_matrix_names_its_first_failure_and_leaves_failures_uncounted_on_an_error():
    end = BatchOutcome("p", "OUT", 3, 2, 1)
    assert end.line("2 run(s)", first_failure="I_augmented: boom", note=" (figures ...)") == \
        "p: error: 1 of 2 run(s) failed, first I_augmented: boom; results in OUT (figures ...)"
    lost = BatchOutcome("p", "OUT", 3, 2, 1, error="E")
    assert lost.line("", count_failed_on_error=False) == "p: error: E; saved 2 of 3 run(s) in OUT"


@pytest.mark.parametrize("end, status, unchanged, written", [
    (BatchOutcome("p", "OUT", signum=signal.SIGTERM), 143,
     "p: terminated (SIGTERM) before any run finished; OUT left unchanged",
     "p: terminated (SIGTERM); nothing written"),
    (BatchOutcome("p", "OUT"), 130, "p: interrupted before any run finished; OUT left unchanged",
     "p: error: ; nothing written"),
    (BatchOutcome("p", "OUT", error="unreachable"), 1,
     "p: error: unreachable; no run finished, OUT left unchanged",
     "p: error: unreachable; nothing written"),
])
def test_nothing_finished_or_written(end, status, unchanged, written):
    assert end.nothing_finished_status == status
    assert end.nothing_finished() == unchanged and end.nothing_written() == written


@pytest.mark.parametrize("raised, stop, error", [
    (BatchInterrupt(signal.SIGHUP), signal.SIGHUP, ""), (KeyboardInterrupt(), signal.SIGINT, ""),
    (ClusterLost("lost the connection to the dask scheduler X"), None,
     "lost the connection to the dask scheduler X"),
    (OSError("Timed out"), None, "OSError: Timed out")])
def test_attempt_says_how_the_runs_ended(raised, stop, error):
    with Attempt() as runs:
        raise raised
    assert (runs.stop, runs.error) == (stop, error)


def test_attempt_lets_other_exits_through():
    with pytest.raises(SystemExit), Attempt():
        raise SystemExit(3)
