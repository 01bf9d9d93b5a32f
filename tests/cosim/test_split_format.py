"""Formatting a long table on two cores (:mod:`cosim.batch.split_format`, issue 14): the same text
as one call, and every failure of the child falls back to formatting its half in this process."""

from __future__ import annotations

import os
import signal
from functools import partial

import numpy as np
import pytest

from cosim.batch import split_format
from cosim.batch.split_format import format_rows_split
from cosim.study.results_io import format_rows

FORMATS = ["%.10g", "%.12g", "%.12g"]
ROWS = partial(format_rows, formats=FORMATS)


def _table(n: int) -> np.ndarray:
    rng = np.random.default_rng(n)
    t = rng.normal(size=(n, 3)) * 1e3
    t[:, 0] = np.arange(n) * 0.01
    return t


@pytest.fixture
def two_cpus(monkeypatch):
    monkeypatch.setattr(split_format, "usable_cpus", lambda: 2)


@pytest.mark.parametrize("n", [0, 1, 7, 5000, 5001, 30001])
def test_split_text_is_the_one_call_text(n, two_cpus):
    table = _table(n)
    assert format_rows_split(ROWS, table) == ROWS(table)


def test_a_long_table_is_split_into_a_child(monkeypatch, two_cpus):
    forks = []
    real_fork = os.fork

    def counting_fork():
        forks.append(1)
        return real_fork()

    monkeypatch.setattr(os, "fork", counting_fork)
    format_rows_split(ROWS, _table(6000))
    assert forks == [1]
    format_rows_split(ROWS, _table(100))           # short: no fork
    assert forks == [1]


def test_one_cpu_or_no_fork_formats_here(monkeypatch):
    def no_fork():
        raise AssertionError("forked")

    monkeypatch.setattr(os, "fork", no_fork)
    monkeypatch.setattr(split_format, "usable_cpus", lambda: 1)
    table = _table(6000)
    assert format_rows_split(ROWS, table) == ROWS(table)


def test_a_refused_fork_falls_back(monkeypatch, two_cpus):
    def refused():
        raise OSError(11, "Resource temporarily unavailable")

    monkeypatch.setattr(os, "fork", refused)
    table = _table(6000)
    assert format_rows_split(ROWS, table) == ROWS(table)


@pytest.mark.parametrize("how", ["raises", "killed", "exits"])
def test_a_failing_child_falls_back(how, two_cpus):
    parent = os.getpid()

    def rows(block):
        if os.getpid() != parent:                  # only in the child
            if how == "raises":
                raise RuntimeError("child failed")
            if how == "killed":
                os.kill(os.getpid(), signal.SIGKILL)
            os._exit(0)                            # no output at all
        return ROWS(block)

    table = _table(6000)
    assert format_rows_split(rows, table) == ROWS(table)
