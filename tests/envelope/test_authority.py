"""Authority test of lost runs (cosim.study.authority)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from cosim.common.types import ConfigError, RunResult, RunSpec
from cosim.engine.dispatch import run_one
from cosim.study import api
from cosim.study.authority import (
    AUTHORITY_LIMITED,
    CONTROLLER_LOST,
    NO_TRIM_SUSTAIN,
    classify,
    static_margins,
)
from cosim.study.no_return import FACTOR_SIGNALS, STATE_SIGNALS
from hsvl1.parameters import PARAMETER_ENTRIES, VehicleParameters
from hsvl1.trim import solve_trim

NOMINAL = VehicleParameters.nominal()


def _trim_run(start_values: dict, t_loss: float = 12.0, **signals: float) -> RunResult:
    """A constructed lost run that sits at the nominal trim (V_init, h_init, gamma 0, factors 1)
    until the loss: every sample recoverable, so the point of no return is the loss itself."""
    tp = solve_trim(PARAMETER_ENTRIES["V_init"].value, PARAMETER_ENTRIES["h_init"].value, 0.0,
                    NOMINAL)
    x = tp.state
    base = {"V": x[0], "gamma": x[1], "theta": x[2], "q": 0.0, "h": x[4], "eta1": x[5],
            "eta1_dot": 0.0, "eta2": x[7], "eta2_dot": 0.0, "Phi": tp.Phi,
            "delta_e": tp.delta_e, **{s: 1.0 for s in FACTOR_SIGNALS}, "m_t": NOMINAL.m,
            "Iyy_t": NOMINAL.Iyy, **signals}
    names = tuple(dict.fromkeys((*STATE_SIGNALS, *FACTOR_SIGNALS)))
    time = np.arange(0, round(t_loss / 0.01) + 1) * 0.01
    data = np.array([[base[n] for n in names]] * len(time))
    spec = RunSpec(ssp="x.ssp", scenario="V", controller="augmented", start_values=start_values)
    return RunResult(spec, "unstable", t_unstable=t_loss, time=time, names=names, data=data)


def _lost(build_dir, scenario: str, controller: str, t_end: float, overrides: dict,
          ssp: str = "HypersonicL1.ssp") -> RunResult:
    specs, _ = api.plan([scenario], [controller], t_end=t_end, overrides=overrides,
                        ssp=build_dir / ssp, engine="direct")
    res = run_one(specs[0])
    assert res.status == "unstable", res.message
    return res


def test_elevator_effectiveness_0_2_is_authority_limited_and_not_recoverable(build_dir):
    # scenario V's elevator fault, 80 % of the deflection lost at 5 s: the trim need exceeds
    # the remaining range at once, and no restoring pitch moment is left from the fault on
    res = _lost(build_dir, "V", "augmented", 15.0,
                {"HypersonicVehicle.delta_e_effectiveness": 0.2,
                 "HypersonicVehicle.delta_e_fault_time": 5.0})
    a = classify(res)
    assert a.verdict == AUTHORITY_LIMITED
    assert a.t_no_return == pytest.approx(5.0, abs=0.02) and a.t_no_return < a.t_loss
    assert a.no_trim_s >= NO_TRIM_SUSTAIN and a.elevator_margin_min < 0
    assert not a.recovery_holds


def test_a_controller_induced_divergence_with_ample_authority_is_controller_lost(build_dir):
    from hsvl1.baseline import BaselineController

    flip = {f"BaselineController.{p.name}": -5.0 * p.start for p in BaselineController.PARAMETERS
            if p.name.startswith("K[")}
    res = _lost(build_dir, "I", "baseline", 6.0, flip)
    a = classify(res)
    assert a.verdict == CONTROLLER_LOST and a.no_trim_s == 0.0
    assert a.elevator_margin_min > math.radians(10.0)
    assert a.t_no_return < a.t_loss


def test_a_loss_the_recovery_law_recovers(build_dir):
    # the L1 augmentation past its delay margin (0.04 s of command delay): lost near 57 s with
    # the whole actuator range; the recovery law, from 1 s before the point of no return, holds
    res = _lost(build_dir, "I", "augmented", 60.0, {"TransportDelay.delay": 0.04},
                ssp="HypersonicL1Delay.ssp")
    a = classify(res)
    assert a.verdict == CONTROLLER_LOST and a.recovery_holds
    assert a.t_loss - 5.0 < a.t_no_return < a.t_loss


def test_no_trim_within_the_effective_elevator_limit_is_authority_limited():
    need = abs(solve_trim(PARAMETER_ENTRIES["V_init"].value, PARAMETER_ENTRIES["h_init"].value,
                          0.0, NOMINAL).delta_e)
    eff = 0.8 * need / NOMINAL.de_max  # effective limit 20 % below the trim need
    a = classify(_trim_run({**FAULT, "HypersonicVehicle.delta_e_effectiveness": eff}))
    assert a.verdict == AUTHORITY_LIMITED
    assert a.elevator_margin_min == pytest.approx(-0.2 * need, rel=1e-6)
    assert a.t_no_return <= a.t_loss


def test_the_same_condition_with_full_effectiveness_is_controller_lost():
    a = classify(_trim_run({}))
    need = abs(solve_trim(PARAMETER_ENTRIES["V_init"].value, PARAMETER_ENTRIES["h_init"].value,
                          0.0, NOMINAL).delta_e)
    assert a.verdict == CONTROLLER_LOST and a.t_no_return == pytest.approx(a.t_loss)
    assert a.elevator_margin_min == pytest.approx(NOMINAL.de_max - need, rel=1e-6)
    assert a.samples == 101  # every 10th sample of [t_nr - 10 s, t_nr]


FAULT = {"HypersonicVehicle.reduced_control": True,
         "HypersonicVehicle.delta_e_fault_time": 0.0}


def test_a_condition_without_any_trim_is_authority_limited_with_minus_inf_margin():
    el, en, trim = static_margins(3000.0, 85000.0, 0.0, {s: 1.0 for s in FACTOR_SIGNALS}
                                  | {"eps_CL_a": 1e-3, "eps_CL_de": 1e-3, "m_t": NOMINAL.m,
                                     "Iyy_t": NOMINAL.Iyy}, NOMINAL, (1.0, 1.0))
    assert trim is None and el == en == -math.inf
    a = classify(_trim_run({}, eps_CL_a=1e-3, eps_CL_de=1e-3))
    assert a.verdict == AUTHORITY_LIMITED and a.elevator_margin_min == -math.inf


def test_bad_input_is_a_one_line_config_error():
    ok = dataclasses.replace(_trim_run({}), status="ok", t_unstable=None)
    with pytest.raises(ConfigError, match="did not leave the envelope"):
        classify(ok)
    r = _trim_run({})
    with pytest.raises(ConfigError, match="stride"):
        classify(r, stride=0)
    empty = dataclasses.replace(r, time=np.zeros(0), data=np.zeros((0, len(r.names))))
    with pytest.raises(ConfigError, match="no time series"):
        classify(empty)
    short = dataclasses.replace(r, names=r.names[1:], data=r.data[:, 1:])
    with pytest.raises(ConfigError, match="signal.*V not logged"):
        classify(short)
