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
    FACTOR_SIGNALS,
    STATE_SIGNALS,
    classify,
    static_margins,
)
from hsvl1.parameters import PARAMETER_ENTRIES, VehicleParameters
from hsvl1.trim import solve_trim

NOMINAL = VehicleParameters.nominal()


def _constructed(start_values: dict, t_loss: float = 12.0, **signals: float) -> RunResult:
    """A lost run along the nominal trim condition (V_init, h_init, gamma 0, factors 1)."""
    base = {"V": PARAMETER_ENTRIES["V_init"].value, "h": PARAMETER_ENTRIES["h_init"].value,
            "gamma": 0.0, **{s: 1.0 for s in FACTOR_SIGNALS}, "m_t": NOMINAL.m,
            "Iyy_t": NOMINAL.Iyy, **signals}
    names = (*STATE_SIGNALS, *FACTOR_SIGNALS)
    time = np.arange(0, round(t_loss / 0.01) + 1) * 0.01
    data = np.array([[base[n] for n in names]] * len(time))
    spec = RunSpec(ssp="x.ssp", scenario="V", controller="augmented", start_values=start_values)
    return RunResult(spec, "unstable", t_unstable=t_loss, time=time, names=names, data=data)


FAULT = {"HypersonicVehicle.reduced_control": True,
         "HypersonicVehicle.delta_e_fault_time": 0.0}


def test_no_trim_within_the_effective_elevator_limit_is_authority_limited():
    need = abs(solve_trim(PARAMETER_ENTRIES["V_init"].value, PARAMETER_ENTRIES["h_init"].value,
                          0.0, NOMINAL).delta_e)
    eff = 0.8 * need / NOMINAL.de_max  # effective limit 20 % below the trim need
    a = classify(_constructed({**FAULT, "HypersonicVehicle.delta_e_effectiveness": eff}))
    assert a.verdict == AUTHORITY_LIMITED
    assert a.elevator_margin_at_loss == pytest.approx(-0.2 * need, rel=1e-6)
    assert a.margin_at_loss < 0 and a.margin_min_10s <= a.margin_min_1s <= a.margin_at_loss
    assert a.samples == 101 + 90  # every sample of the last second, every 10th before


def test_the_same_condition_with_full_effectiveness_is_controller_lost():
    a = classify(_constructed({}))
    need = abs(solve_trim(PARAMETER_ENTRIES["V_init"].value, PARAMETER_ENTRIES["h_init"].value,
                          0.0, NOMINAL).delta_e)
    assert a.verdict == CONTROLLER_LOST and a.margin_min_1s == pytest.approx(a.margin_at_loss)
    assert a.elevator_margin_at_loss == pytest.approx(NOMINAL.de_max - need, rel=1e-6)


def test_a_condition_without_any_trim_is_authority_limited_with_minus_inf_margin():
    el, en, trim = static_margins(3000.0, 85000.0, 0.0, {s: 1.0 for s in FACTOR_SIGNALS}
                                  | {"eps_CL_a": 1e-3, "eps_CL_de": 1e-3, "m_t": NOMINAL.m,
                                     "Iyy_t": NOMINAL.Iyy}, NOMINAL, (1.0, 1.0))
    assert trim is None and el == en == -math.inf
    a = classify(_constructed({}, eps_CL_a=1e-3, eps_CL_de=1e-3))
    assert a.verdict == AUTHORITY_LIMITED and a.margin_at_loss == -math.inf


def test_the_baseline_with_absurd_gains_is_controller_lost(build_dir):
    from hsvl1.baseline import BaselineController

    flip = {f"BaselineController.{p.name}": -5.0 * p.start for p in BaselineController.PARAMETERS
            if p.name.startswith("K[")}
    specs, _ = api.plan(["I"], ["baseline"], t_end=6.0, overrides=flip,
                        ssp=build_dir / "HypersonicL1.ssp", engine="direct")
    res = run_one(specs[0])
    assert res.status == "unstable" and 1.0 < res.t_unstable < 6.0
    a = classify(res)
    assert a.verdict == CONTROLLER_LOST and a.margin_at_loss > 0
    assert a.elevator_margin_min_10s <= a.elevator_margin_at_loss


def test_bad_input_is_a_one_line_config_error():
    ok = dataclasses.replace(_constructed({}), status="ok", t_unstable=None)
    with pytest.raises(ConfigError, match="did not leave the envelope"):
        classify(ok)
    r = _constructed({})
    with pytest.raises(ConfigError, match="stride"):
        classify(r, stride=0)
    empty = dataclasses.replace(r, time=np.zeros(0), data=np.zeros((0, len(r.names))))
    with pytest.raises(ConfigError, match="no time series"):
        classify(empty)
    short = dataclasses.replace(r, names=r.names[1:], data=r.data[:, 1:])
    with pytest.raises(ConfigError, match="signal.*V not logged"):
        classify(short)
