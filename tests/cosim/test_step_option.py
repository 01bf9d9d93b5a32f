"""``--step``: the FMI master with a communication step that divides the sample period.

A sampled unit stepped by ``h = T_s / n`` samples at the sample instants and holds in between
(``hsvl1.sampling``), so the only thing a finer step changes is the vehicle's RK4: with ``substeps``
RK4 substeps per communication step its internal step is ``h / substeps``. Hence two claims:

1. **Exact.** ``h = T_s / n`` with ``substeps = s`` is the ``h = T_s`` run with ``substeps = n s``
   (the same commands held over the same sample periods, the same RK4 steps): they agree to
   round-off, ``<= 1e-11 (range + 1)`` (measured about 1e-14). That shows that nothing else moves:
   no unit samples off its instants, the input disturbance keeps its grid, the faults switch at
   the same instant.
2. **Close.** Against the plain ``h = T_s`` run (``substeps = 2``, RK4 step 5 ms) the controller
   outputs at the sample instants differ by the RK4 error of that run, which is what claim 1
   leaves: measured over this 10-s run (reference steps, both faults, every random process) at most
   2.5e-7 of the signal's range + 1 (``Phi_c`` 4.5e-7, ``delta_e_c`` 4.0e-7 rad, ``delta_e_a``
   3.1e-7 rad, ``Phi_a`` 3.4e-7), for ``h = 0.001`` and ``0.005`` alike, and equal to the difference
   between ``substeps = 2`` and ``20`` at ``h = 0.01``. The tolerance :data:`RK4_TOL` = 5e-6 is
   twenty times that: it admits the RK4 error of the 0.01-s run (which depends on the transients
   a scenario excites), and it is far below what a timing mistake costs, measured on this run at
   ``h = 0.001`` with a deliberately broken build: a baseline that recomputes at every sub-step
   instead of holding moves the commands by 7e-3 to 9e-3 of the range, a disturbance drawn per
   communication step instead of per ``T_s`` by 1e-2 to 1.8e-2.
"""

from __future__ import annotations

import math
import re

import numpy as np
import pytest

from cosim.common.types import ConfigError
from cosim.study import api

T_S = 0.01
T_END = 10.0
#: Events inside the 10 s: reference steps, the engine fault (3 s), the elevator fault (5 s).
EARLY = {"ReferenceGenerator.V_step_time": 1.0, "ReferenceGenerator.gamma_step1_time": 1.0,
         "ReferenceGenerator.gamma_step2_time": 4.0, "ReferenceGenerator.gamma_step3_time": 7.0,
         "HypersonicVehicle.Phi_fault_time": 3.0, "HypersonicVehicle.delta_e_fault_time": 5.0}
CONTROLLER_OUTPUTS = ("V_ref", "gamma_ref", "Phi_a", "theta_c", "q_c", "delta_e_a", "q_h",
                      "Phi_c", "delta_e_c", "Phi_b", "delta_e_b")
VEHICLE_OUTPUTS = ("V", "gamma", "theta", "q", "h", "alpha", "Phi", "delta_e", "d_Phi",
                   "d_delta_e")
ROUND_OFF = 1e-11
RK4_TOL = 5e-6


def _run(real_ssp, h: float, substeps: int = 2) -> dict[str, np.ndarray]:
    sim = api.run("VI", "augmented", t_end=T_END, step=h, ssp=real_ssp,
                  overrides={**EARLY, "HypersonicVehicle.substeps": substeps})
    assert sim.status == "ok", sim.message
    return dict(sim.signals)


@pytest.fixture(scope="module")
def runs(real_ssp) -> dict[tuple[float, int], dict[str, np.ndarray]]:
    """``{(h, substeps): signals}``."""
    cases = [(0.01, 2), (0.01, 4), (0.01, 20), (0.005, 2), (0.001, 2)]
    return {c: _run(real_ssp, *c) for c in cases}


def _worst(fine: dict, coarse: dict, n: int, names: tuple[str, ...]) -> dict[str, float]:
    """``max |fine - coarse| / (range + 1)`` per signal at the sample instants (every n-th row
    of the fine run)."""
    out = {}
    for name in names:
        x, y = coarse[name], fine[name][::n]
        assert len(x) == len(y) == round(T_END / T_S) + 1
        out[name] = float(np.max(np.abs(x - y)) / (np.ptp(x) + 1.0))
    return out


@pytest.mark.parametrize("h, n", [(0.005, 2), (0.001, 10)])
def test_a_finer_step_is_the_sample_period_run_with_more_rk4_substeps(runs, h, n):
    worst = _worst(runs[(h, 2)], runs[(T_S, 2 * n)], n, CONTROLLER_OUTPUTS + VEHICLE_OUTPUTS)
    assert max(worst.values()) <= ROUND_OFF, worst


@pytest.mark.parametrize("h, n", [(0.005, 2), (0.001, 10)])
def test_a_finer_step_reproduces_the_controller_outputs_at_the_sample_instants(runs, h, n):
    worst = _worst(runs[(h, 2)], runs[(T_S, 2)], n, CONTROLLER_OUTPUTS)
    assert max(worst.values()) <= RK4_TOL, worst
    # the reference and the disturbance have no RK4 in them: exact
    exact = _worst(runs[(h, 2)], runs[(T_S, 2)], n, ("V_ref", "gamma_ref", "d_Phi", "d_delta_e"))
    assert max(exact.values()) == 0.0, exact
    # ... and the difference is the RK4's: the one between 2 and 2n substeps at T_s
    rk4 = _worst(runs[(T_S, 2 * n)], runs[(T_S, 2)], 1, CONTROLLER_OUTPUTS)
    assert max(rk4.values()) > 0.0
    for name, value in worst.items():
        assert value == pytest.approx(rk4[name], rel=1e-3, abs=ROUND_OFF), name


def test_between_the_sample_instants_the_controller_outputs_hold(runs):
    fine = runs[(0.001, 2)]
    for name in CONTROLLER_OUTPUTS:
        rows = fine[name][:-1].reshape(-1, 10)            # rows of one sample period each
        assert np.array_equal(rows, np.repeat(rows[:, :1], 10, axis=1)), name


def test_a_step_that_does_not_divide_the_sample_period_is_the_units_refusal(real_ssp):
    sim = api.run("I", "augmented", t_end=0.03, step=0.003, ssp=real_ssp)
    assert sim.status == "error"
    assert "communication step h=0.003 s does not divide the sample period T_s=0.01 s" in (
        sim.message), sim.message


def test_the_direct_engine_refuses_a_step_other_than_the_sample_period(real_ssp):
    with pytest.raises(ConfigError, match=r"--step 0\.001: the direct engine .* use --engine fmi"):
        api.plan("I", "augmented", t_end=1.0, step=0.001, ssp=real_ssp, engine="direct")
    specs, options = api.plan("I", "augmented", t_end=1.0, step=0.01, ssp=real_ssp,
                              engine="direct")
    assert specs[0].step == options["step"] == 0.01


@pytest.mark.parametrize("step, t_end, words", [
    ("0.01", 1.0, "--step '0.01'"), (True, 1.0, "--step True"),
    (-0.01, 1.0, "--step -0.01: the communication step must be a finite number of seconds > 0"),
    (0.0, 1.0, "--step 0.0: the communication step must be a finite number of seconds > 0"),
    (math.nan, 1.0, "--step nan: the communication step"),
    (0.003, 1.0, "not a multiple of the step 0.003 s"),
    (1e-6, 2.0, "--step 1e-06: 2 s would take 2e+06 steps, more than 1000000"),
])
def test_the_api_checks_step_like_the_command_line(real_ssp, step, t_end, words):
    with pytest.raises(ConfigError, match=re.escape(words)):
        api.plan("I", "augmented", t_end=t_end, step=step, ssp=real_ssp)


@pytest.mark.parametrize("args, words", [
    (["--step", "0.001", "--engine", "direct"], "use --engine fmi"),
    (["--step", "0"], "--step 0.0: the communication step must be a finite number of seconds > 0"),
])
def test_bad_step_options_exit_2_with_one_line(run_cli, real_ssp, args, words):
    proc = run_cli("--ssp", str(real_ssp), "--t-end", "1", "--scenarios", "I", *args)
    assert proc.returncode == 2, proc.stderr
    lines = [ln for ln in proc.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and words in lines[0], proc.stderr
