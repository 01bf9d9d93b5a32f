"""The loss-of-control criterion on constructed time series (cosim/study/judgment.py)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from cosim.study.judgment import (
    DEPARTURE,
    HOLDS,
    OSCILLATION,
    TRACKING,
    WINDUP,
    Criterion,
    Floor,
    Limits,
    control_activity,
    first_sustained,
    judge,
    oscillation_amplitude,
    sensitivity,
)
from cosim.study.scenarios import load_scenarios

H = 0.01
T = np.arange(0.0, 120.0 + H / 2, H)
LIMITS = Limits(de_max=math.radians(30.0), Phi_min=0.0, Phi_max=1.2)
CRITERION = Criterion(window=5.0, detrend=2.0, sustain=20.0,
                      oscillation=(Floor("q", 2.0, "deg/s"), Floor("delta_e_c", 10.0, "deg"),
                                   Floor("Phi_c", 0.3)),
                      windup_time=5.0, tracking_time=10.0,
                      tracking=(Floor("V", 80.0, "ft/s", "V_ref"),
                                Floor("gamma", 1.0, "deg", "gamma_ref")))


def quiet() -> dict[str, np.ndarray]:
    """A trimmed cruise: nothing moves."""
    n = T.size
    return {"q": np.zeros(n), "delta_e_c": np.full(n, math.radians(12.0)),
            "Phi_c": np.full(n, 0.3), "delta_e": np.full(n, math.radians(12.0)),
            "V": np.full(n, 7702.0), "V_ref": np.full(n, 7702.0),
            "gamma": np.zeros(n), "gamma_ref": np.zeros(n)}


def pitch_oscillation(amplitude_deg_s: float, decay_per_s: float, start: float = 30.0,
                      period: float = 1.0) -> dict[str, np.ndarray]:
    cols = quiet()
    on = T >= start
    tau = T[on] - start
    cols["q"][on] = np.radians(amplitude_deg_s * np.exp(-decay_per_s * tau)
                               * np.sin(2 * np.pi * tau / period))
    return cols


def test_quiet_run_holds() -> None:
    assert judge(T, quiet(), LIMITS, CRITERION).reason == HOLDS


def test_decaying_oscillation_holds() -> None:
    # 5 deg/s, time constant 4 s: below 2 deg/s after about 4 s, long before the 20-s sustain
    v = judge(T, pitch_oscillation(5.0, 0.25), LIMITS, CRITERION)
    assert v.reason == HOLDS


def test_sustained_oscillation_does_not_hold() -> None:
    v = judge(T, pitch_oscillation(3.0, 0.0), LIMITS, CRITERION)
    assert v.reason == OSCILLATION and v.signal == "q"
    assert v.t_onset == pytest.approx(30.0, abs=1.0)   # within one period of the start
    assert v.t_decided == pytest.approx(v.t_onset + 20.0, abs=0.02)


def test_small_sustained_oscillation_below_the_floor_holds() -> None:
    assert judge(T, pitch_oscillation(1.5, 0.0), LIMITS, CRITERION).reason == HOLDS


def test_slow_manoeuvre_is_not_an_oscillation() -> None:
    # a pitch-rate excursion of 5 deg/s over 60 s is a manoeuvre, removed by the detrend
    cols = quiet()
    cols["q"] = np.radians(5.0 * np.sin(2 * np.pi * T / 60.0))
    assert judge(T, cols, LIMITS, CRITERION).reason == HOLDS


def test_brief_saturation_holds() -> None:
    cols = quiet()
    cols["delta_e_c"][(T >= 40) & (T < 43)] = math.radians(35.0)   # 3 s beyond 30 deg
    cols["Phi_c"][(T >= 60) & (T < 64)] = 1.5                       # 4 s beyond 1.2
    assert judge(T, cols, LIMITS, CRITERION).reason == HOLDS


def test_wound_up_command_does_not_hold() -> None:
    cols = quiet()
    cols["Phi_c"] = np.where(T >= 50, 1.2 + 0.1 * (T - 50), 0.3)    # winds up from 50 s
    v = judge(T, cols, LIMITS, CRITERION)
    assert v.reason == WINDUP and v.signal == "Phi_c"
    assert v.t_decided == pytest.approx(55.0, abs=0.02)


def test_elevator_wind_up_either_sign() -> None:
    cols = quiet()
    cols["delta_e_c"] = np.where(T >= 20, -math.radians(31.0), math.radians(12.0))
    assert judge(T, cols, LIMITS, CRITERION).signal == "delta_e_c"


def test_lost_track_does_not_hold_and_brief_error_holds() -> None:
    cols = quiet()
    cols["V"] = cols["V"] - np.where((T >= 10) & (T < 15), 100.0, 0.0)   # 5 s beyond 80 ft/s
    assert judge(T, cols, LIMITS, CRITERION).reason == HOLDS
    cols["gamma"] = np.where(T >= 30, math.radians(1.5), 0.0)            # 1.5 deg off for good
    v = judge(T, cols, LIMITS, CRITERION)
    assert (v.reason, v.signal) == (TRACKING, "gamma")
    assert v.t_decided == pytest.approx(40.0, abs=0.02)


def test_departure_is_the_verdict_unless_decided_earlier() -> None:
    assert judge(T, quiet(), LIMITS, CRITERION, t_departure=90.0).reason == DEPARTURE
    v = judge(T, pitch_oscillation(3.0, 0.0), LIMITS, CRITERION, t_departure=90.0)
    assert v.reason == OSCILLATION and v.t_decided < 90.0


def test_first_sustained_edges() -> None:
    t = np.arange(10) * 1.0
    assert first_sustained(np.array([0, 1, 1, 1, 0, 1, 1, 1, 1, 0], bool), t, 3.0) == (5.0, 8.0)
    assert first_sustained(np.zeros(10, bool), t, 1.0) is None
    assert first_sustained(np.ones(10, bool), t, 9.5) is None


def test_amplitude_of_a_sine() -> None:
    x = 2.0 * np.sin(2 * np.pi * T)
    amp = oscillation_amplitude(x, H, 5.0, 2.0)
    assert np.allclose(amp[(T > 10) & (T < 100)], 2.0, rtol=0.02)


def test_control_activity_values() -> None:
    cols = quiet()
    cols["delta_e_c"][T >= 60] = math.radians(33.0)
    cols["Phi_c"][T >= 90] = 1.25
    cols["delta_e"] = np.radians(0.5 * np.sin(2 * np.pi * T))       # rate amplitude pi deg/s
    a = control_activity(T, cols, LIMITS, CRITERION)
    assert a["delta_e_limit_fraction"] == pytest.approx(0.5, abs=1e-3)
    assert a["Phi_limit_fraction"] == pytest.approx(0.25, abs=1e-3)
    assert a["delta_e_c_peak_over_deg"] == pytest.approx(3.0)
    assert a["Phi_c_peak_over"] == pytest.approx(0.05)
    assert a["delta_e_rate_rms_deg_s"] == pytest.approx(math.pi / math.sqrt(2), rel=1e-3)
    assert a["q_oscillation_deg_s"] == 0.0


def test_sensitivity_halves_and_doubles_each_threshold() -> None:
    s = sensitivity(T, pitch_oscillation(3.0, 0.0), LIMITS, CRITERION)
    assert s["oscillation:q*2"] == HOLDS            # floor 4 deg/s: the 3-deg/s cycle passes
    assert s["oscillation:q*0.5"] == OSCILLATION
    assert s["sustain*2"] == OSCILLATION            # 40 s sustained inside a 90-s cycle
    assert len(s) == 2 * len(CRITERION.threshold_names())


def test_packaged_criterion_has_a_reason_for_every_threshold() -> None:
    import tomllib

    from cosim.study.scenarios import SCENARIO_FILE

    table = tomllib.loads(SCENARIO_FILE.read_text())["judgment"]
    for key in ("window", "detrend", "sustain", "windup_time", "tracking_time"):
        assert table["reasons"][key].strip(), key
    for entry in table["oscillation"] + table["tracking"]:
        assert entry["reason"].strip(), entry["signal"]
    assert load_scenarios().criterion.oscillation


def test_exposure_is_the_longest_time_beyond_each_threshold() -> None:
    from cosim.study.judgment import exposure

    cols = quiet()
    cols["Phi_c"][(T >= 40) & (T < 43)] = 1.5
    cols["Phi_c"][(T >= 50) & (T < 51)] = 1.5
    e = exposure(T, cols, LIMITS, CRITERION)
    assert e["wind-up:Phi_c"] == pytest.approx(3.0, abs=0.011)
    assert e["wind-up:delta_e_c"] == 0.0 and e["tracking:V"] == 0.0
    assert set(e) == {"oscillation:q", "oscillation:delta_e_c", "oscillation:Phi_c",
                      "wind-up:delta_e_c", "wind-up:Phi_c", "tracking:V", "tracking:gamma"}
