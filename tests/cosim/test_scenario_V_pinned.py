"""Scenario V (reduced control functionality) pinned to the committed results, like scenario I.

``tests/cosim/test_freshness.py`` reruns scenario I through the command line (slow); scenario V's
two faults, the engine's at 120 s and the elevator's at 200 s (``cosim/study/scenarios.toml``), are
pinned here with the in-process direct engine (the same core arithmetic as the FMUs, bit for bit:
about a second a run), over the whole 300 s: the baseline goes unstable after the elevator fault, so
both switching instants are inside both runs. A fault applied one step early or late, or a wrong
effectiveness, moves the metrics and the logged signals at the switching rows.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from cosim.study import api
from cosim.study.report import read_metrics
from cosim.study.results_io import read_timeseries

RESULTS = Path(__file__).resolve().parent.parent.parent / "results"
#: Rows around the switching instants t = 120 s and t = 200 s (row k is t_k = k h, h = 0.01 s).
SWITCH_ROWS = (11998, 11999, 12000, 12001, 12002, 12010, 19998, 19999, 20000, 20001, 20002, 20010)
#: Signals compared at those rows: the actuators, their commands and the tracked states.
SIGNALS = ("Phi", "delta_e", "Phi_c", "delta_e_c", "V", "gamma", "q")


@pytest.fixture(scope="module")
def committed():
    return read_metrics(RESULTS / "metrics.csv")


@pytest.fixture(scope="module", params=["baseline", "augmented"])
def run_V(request, real_ssp):
    return request.param, api.run("V", request.param, ssp=real_ssp, engine="direct")


def test_scenario_V_reproduces_the_committed_metrics(run_V, committed):
    """Status, instability time and the four eq. 28 metrics as committed (1e-9 relative)."""
    ctrl, sim = run_V
    rows = {k[2:]: v for k, v in committed.items() if k[:2] == ("V", ctrl)}
    assert len(rows) == 4
    for (var, metric), row in rows.items():
        assert sim.status == row["status"], (ctrl, sim.status, sim.message)
        value = sim.metrics[(var, metric)]
        assert math.isclose(value, row["value"], rel_tol=1e-9, abs_tol=1e-12), \
            (ctrl, var, metric, value, row["value"])
    if sim.status == "unstable":
        assert sim.result.t_unstable == pytest.approx(rows[("V", "Linf")]["t_unstable"],
                                                      abs=5e-3)


def test_scenario_V_covers_both_faults(run_V):
    """Both switching instants lie inside the run (the baseline's instability comes after the
    elevator fault at 200 s, ``cosim/study/scenarios.toml``)."""
    ctrl, sim = run_V
    assert sim.time[-1] > 200.0 + 1.0, (ctrl, sim.time[-1])
    assert sim.time[12000] == 120.0 and sim.time[20000] == 200.0


def test_scenario_V_signals_at_the_switching_rows_are_the_committed_ones(run_V):
    """The logged actuators, commands and states around t = 120 s and t = 200 s equal the
    committed time series (written with 12 significant digits)."""
    ctrl, sim = run_V
    ts = read_timeseries(RESULTS / "timeseries" / f"V_{ctrl}.csv")
    for name in SIGNALS:
        ours = np.array([sim[name][k] for k in SWITCH_ROWS])
        theirs = np.array([ts[name][k] for k in SWITCH_ROWS])
        np.testing.assert_allclose(ours, theirs, rtol=2e-12, atol=1e-13, err_msg=f"{ctrl} {name}")
