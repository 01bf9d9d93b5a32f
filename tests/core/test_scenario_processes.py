"""Seeded scenario processes (docs/spec.md, section 4): statistics, clipping, correlation,
reproducibility."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hsvl1.scenario_processes import AERO_CLIP, GEOMETRY_CLIP, ScenarioProcesses, ScenarioSettings

ALL_ON = dict(aero_uncertainty=True, input_disturbance=True, parametric_variation=True,
              reduced_control=True)


def test_everything_off_is_nominal():
    p = ScenarioProcesses(ScenarioSettings())
    assert p.aero_factors(12.3) == (1.0,) * 5
    assert p.disturbances(7) == (0.0, 0.0)
    assert p.mass_inertia_factor(150.0) == 1.0
    assert p.geometry_factors == (1.0, 1.0, 1.0)
    assert p.effectiveness(250.0) == (1.0, 1.0)
    assert not p.time_varying


def test_aero_factors_mean_sigma_clip():
    p = ScenarioProcesses(ScenarioSettings(aero_uncertainty=True, seed=11))
    samples = np.array([p.aero_factors(float(j)) for j in range(20000)])   # at the sample times
    assert samples.mean() == pytest.approx(1.0, abs=0.005)
    assert samples.std() == pytest.approx(0.1, rel=0.03)
    wide = ScenarioProcesses(ScenarioSettings(aero_uncertainty=True, aero_sigma=0.5, seed=2))
    s = np.array([wide.aero_factors(float(j)) for j in range(2000)])
    assert s.min() == AERO_CLIP[0] and s.max() == AERO_CLIP[1]


def test_aero_factors_interpolate_linearly_between_samples():
    p = ScenarioProcesses(ScenarioSettings(aero_uncertainty=True, aero_corr_time=2.0, seed=5))
    a, b = np.array(p.aero_factors(4.0)), np.array(p.aero_factors(6.0))
    np.testing.assert_allclose(p.aero_factors(4.5), a + 0.25 * (b - a), rtol=1e-14)


def test_aero_correlation_time():
    """Samples spaced T = aero_corr_time, linearly interpolated: values T/2 apart are strongly
    correlated, values 2T apart share no sample and are uncorrelated."""
    p = ScenarioProcesses(ScenarioSettings(aero_uncertainty=True, seed=3))
    t = np.arange(0.0, 4000.0, 0.5)
    x = np.array([p.aero_factors(ti)[0] for ti in t]) - 1.0
    def rho(lag):
        return float(np.corrcoef(x[:-lag], x[lag:])[0, 1])
    assert rho(1) > 0.6          # 0.5 s apart
    assert abs(rho(4)) < 0.05    # 2 s apart


def test_disturbance_sigma_and_clip():
    s = ScenarioSettings(input_disturbance=True, seed=9)
    p = ScenarioProcesses(s)
    d = np.array([p.disturbances(k) for k in range(30000)])
    assert d[:, 0].std() == pytest.approx(0.02, rel=0.03)
    assert d[:, 1].std() == pytest.approx(math.radians(0.2) / 3, rel=0.03)
    assert np.abs(d[:, 0]).max() <= 0.06 and np.abs(d[:, 1]).max() <= math.radians(0.2)
    assert abs(float(np.corrcoef(d[:-1, 0], d[1:, 0])[0, 1])) < 0.03   # white step to step


def test_parametric_variation():
    p = ScenarioProcesses(ScenarioSettings(parametric_variation=True, seed=4))
    assert p.mass_inertia_factor(0.0) == 1.0
    assert p.mass_inertia_factor(300.0) == pytest.approx(0.75)
    assert all(GEOMETRY_CLIP[0] <= g <= GEOMETRY_CLIP[1] for g in p.geometry_factors)
    draws = np.array([ScenarioProcesses(ScenarioSettings(parametric_variation=True, seed=s))
                      .geometry_factors for s in range(3000)])
    assert draws.std() == pytest.approx(0.2 / 3, rel=0.05)


def test_effectiveness_schedule():
    p = ScenarioProcesses(ScenarioSettings(reduced_control=True))
    assert p.effectiveness(119.99) == (1.0, 1.0)
    assert p.effectiveness(120.0) == (0.8, 1.0)
    assert p.effectiveness(200.0) == (0.8, 0.5)


def test_same_seed_same_sequence_bit_for_bit_any_read_order():
    a = ScenarioProcesses(ScenarioSettings(**ALL_ON, seed=42))
    b = ScenarioProcesses(ScenarioSettings(**ALL_ON, seed=42))
    late = b.disturbances(5000), b.aero_factors(900.5)              # read b out of order
    seq_a = [(a.aero_factors(0.37 * k), a.disturbances(k)) for k in range(6000)]
    seq_b = [(b.aero_factors(0.37 * k), b.disturbances(k)) for k in range(6000)]
    assert seq_a == seq_b
    assert late == (a.disturbances(5000), a.aero_factors(900.5))
    assert a.geometry_factors == b.geometry_factors
    c = ScenarioProcesses(ScenarioSettings(**ALL_ON, seed=43))
    assert c.disturbances(0) != a.disturbances(0)


def test_processes_independent_of_other_switches():
    a = ScenarioProcesses(ScenarioSettings(input_disturbance=True, seed=1))
    b = ScenarioProcesses(ScenarioSettings(**ALL_ON, seed=1))
    assert [a.disturbances(k) for k in range(100)] == [b.disturbances(k) for k in range(100)]


def test_state_round_trip():
    a = ScenarioProcesses(ScenarioSettings(**ALL_ON, seed=8))
    a.disturbances(10)
    state = a.get_state()
    later = [a.disturbances(k) for k in range(600, 1200)]
    b = ScenarioProcesses(ScenarioSettings(**ALL_ON, seed=99))
    b.set_state(state)
    assert [b.disturbances(k) for k in range(600, 1200)] == later


@pytest.mark.parametrize("name,value", [("aero_sigma", -0.1), ("aero_corr_time", 0.0),
                                        ("Phi_effectiveness", 0.0), ("delta_e_effectiveness", 1.5),
                                        ("mass_loss_fraction", 1.0), ("T_sim", math.inf)])
def test_invalid_settings_named(name, value):
    with pytest.raises(ValueError, match=name):
        ScenarioProcesses(ScenarioSettings(**{name: value}))


def test_seeded_draws_are_pinned():
    """The random streams the scenario results depend on (II, III, IV, VI), pinned for seed 0:
    a change of the generator, the stream split, the draw shapes or the scaling shows here
    (the statistical tests above would not see a reordering or a re-drawing)."""
    p = ScenarioProcesses(ScenarioSettings(aero_uncertainty=True, input_disturbance=True,
                                           parametric_variation=True, seed=0))
    expected_d = {0: (0.01610178944748471, -0.0022247819225542386),
                  1: (-0.06, 0.001086502006714927),                  # clipped at 3 sigma
                  2: (0.02587268613545812, -0.00040485898134698595),
                  1000: (0.020049526344496044, -0.0011615241651072004)}
    for k, d in expected_d.items():
        assert p.disturbances(k) == pytest.approx(d, rel=1e-14, abs=1e-17), k
    expected_a = {0.0: (1.1443690954698125, 0.9104054023614259, 1.0735955670177038,
                        1.0005877040405093, 1.0853381789726193),
                  2.5: (0.9596188765805617, 1.0554912823706857, 0.9587448963136328,
                        1.0042348326994508, 1.0374508230301438)}
    for t, a in expected_a.items():
        assert p.aero_factors(t) == pytest.approx(a, rel=1e-14), t
    assert p.geometry_factors == pytest.approx(
        (1.0628066002518402, 0.9534338319694559, 1.1059003824014302), rel=1e-14)


def test_disturbances_have_zero_mean_and_independent_channels():
    p = ScenarioProcesses(ScenarioSettings(input_disturbance=True, seed=12))
    d = np.array([p.disturbances(k) for k in range(30000)])
    assert abs(d[:, 0].mean()) < 0.03 * 0.02 and abs(d[:, 1].mean()) < 0.03 * d[:, 1].std()
    assert abs(float(np.corrcoef(d[:, 0], d[:, 1])[0, 1])) < 0.03
