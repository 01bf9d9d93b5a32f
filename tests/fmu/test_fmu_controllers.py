"""The five controller FMUs alone through fmpy: each L1 unit closed around a scalar plant
written here with a large constant matched disturbance tracks its command; the baseline's outputs
are ``-K chi`` plus trim plus augmentation; the reference generator follows the analytic step
responses of its filters (eqs. 22-25)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from fmu_harness import H
from scipy import signal

from hsvl1.l1_blocks import b_flight_path, b_pitch, b_velocity
from hsvl1.reference import filter_transfer_function

V0, H0, A0, PHI0 = 7702.0808, 85000.0, 0.0287, 0.268


def _zoh(x: float, u: float, sigma: float, a: float, b: float) -> float:
    """Exact step of the test plant x' = a x + b (u + sigma) with u held over H."""
    e = math.exp(a * H)
    return e * x + (e - 1.0) / a * b * (u + sigma)


def _row(inst, values: dict[str, float]) -> list[float]:
    return [values[n] for n in inst.inputs]


def test_l1_velocity_fmu_tracks_despite_large_disturbance(make_instance):
    inst = make_instance("L1Velocity", "l1v_plant")
    sig = {"V": V0, "V_ref": V0, "alpha": A0, "h": H0, "Phi": PHI0, "Phi_c": PHI0,
           "delta_e_c": 0.2}
    inst.initialize(inputs=sig)
    b, V = b_velocity(A0), V0
    for k in range(3000):
        y = inst.step(k, _row(inst, {**sig, "V": V, "V_ref": V0 + 10.0}))
        out = dict(zip(inst.outputs, y, strict=True))
        V = V0 + _zoh(V - V0, out["Phi_a"], 0.2, -0.01, b)     # sigma = 0.2: ~75 % of trim Phi
    assert V == pytest.approx(V0 + 10.0, abs=1e-3)


def test_l1_pitch_fmu_tracks_despite_large_disturbance(make_instance):
    inst = make_instance("L1Pitch", "l1p_plant")
    sig = {"q": 0.0, "q_c": 0.0, "V": V0, "h": H0, "delta_e_c": 0.2}
    inst.initialize(inputs=sig)
    b, q = b_pitch(V0, H0), 0.0
    for k in range(1500):
        y = inst.step(k, _row(inst, {**sig, "q": q, "q_c": 0.01}))
        out = dict(zip(inst.outputs, y, strict=True))
        q = _zoh(q, out["delta_e_a"], 0.1, -0.5, b)            # 0.1 rad elevator-equivalent
    assert q == pytest.approx(0.01, abs=1e-6)


def test_l1_flight_path_fmu_tracks_despite_large_disturbance(make_instance):
    inst = make_instance("L1FlightPath", "l1g_plant")
    sig = {"gamma": 0.0, "gamma_ref": 0.0, "V": V0, "alpha": A0, "h": H0, "Phi": PHI0,
           "q_h": 0.0}
    inst.initialize(inputs=sig)
    b, g = b_flight_path(V0, A0, H0, PHI0), 0.0
    for k in range(6000):
        out = dict(zip(inst.outputs, inst.step(k, _row(inst, {**sig, "gamma": g,
                                                                "gamma_ref": 0.005})), strict=True))
        g = _zoh(g, out["theta_c"] - A0, 0.05, -0.07, b)       # 0.05 rad pitch-equivalent
    assert g == pytest.approx(0.005, abs=1e-6)


@pytest.mark.parametrize("aware", [False, True])
def test_l1_pitch_fmu_saturation_inputs(make_instance, aware):
    """Saturation-aware law: the FMU's input delta_e_c (the baseline's total command) and output
    q_h. Around
    a plant whose elevator saturates at +-de_max and that needs 0.7 rad > de_max, the paper's law
    (saturation_aware false: delta_e_c unused, q_h = 0) winds sigma_hat up; the saturation-aware
    law keeps sigma_hat at the true uncertainty and reports the hedge q_h."""
    inst = make_instance("L1Pitch", f"l1p_sat_{aware}")
    sig = {"q": 0.0, "q_c": 0.0, "V": V0, "h": H0, "delta_e_c": 0.0}
    inst.initialize(inputs=sig, parameters={"saturation_aware": aware,
                                            "hedge_reference": False})
    b, q, de_c, A_m = b_pitch(V0, H0), 0.0, 0.0, -8.0
    # the unit's delta_e_max (docs/spec.md, section 2: 30 deg)
    de_max = 0.5236
    for k in range(1500):
        y = inst.step(k, _row(inst, {**sig, "q": q, "delta_e_c": de_c}))
        out = dict(zip(inst.outputs, y, strict=True))
        de_c = out["delta_e_a"]                                  # the baseline adds nothing here
        q = _zoh(q, min(max(de_c, -de_max), de_max), -0.7, A_m, b)
    if aware:
        assert out["sigma_hat"] == pytest.approx(-0.7, abs=1e-6)
        assert out["q_h"] > 0.0
    else:
        assert abs(out["sigma_hat"]) > 5.0 and out["q_h"] == 0.0


def test_baseline_fmu_outputs_are_minus_K_chi_plus_trim_plus_augmentation(make_instance):
    inst = make_instance("BaselineController", "base_law")
    pnames = [f"K[{i},{j}]" for i in (1, 2) for j in (1, 2, 3, 4)] + [
        "Phi_trim", "delta_e_trim", "alpha_trim"]
    inst.initialize()
    p = dict(zip(pnames, inst.get(pnames), strict=True))
    K = np.array([[p[f"K[{i},{j}]"] for j in (1, 2, 3, 4)] for i in (1, 2)])
    rng = np.random.default_rng(0)
    for k in range(20):
        sig = {"V": V0 + rng.normal(0, 5), "gamma": rng.normal(0, 1e-3),
               "theta": A0 + rng.normal(0, 1e-3), "q": rng.normal(0, 1e-3),
               "V_ref": V0 + rng.normal(0, 5), "gamma_ref": rng.normal(0, 1e-3),
               "Phi_a": rng.normal(0, 0.01), "delta_e_a": rng.normal(0, 0.01)}
        out = dict(zip(inst.outputs, inst.step(k, _row(inst, sig)), strict=True))
        chi = np.array([sig["theta"] - (sig["gamma_ref"] + p["alpha_trim"]), sig["q"],
                        sig["gamma"] - sig["gamma_ref"], sig["V"] - sig["V_ref"]])
        du = -K @ chi                                                   # eq. 11
        assert out["Phi_b"] == pytest.approx(du[0], rel=1e-12, abs=1e-15)
        assert out["delta_e_b"] == pytest.approx(du[1], rel=1e-12, abs=1e-15)
        assert out["Phi_c"] == pytest.approx(p["Phi_trim"] + du[0] + sig["Phi_a"], rel=1e-12)
        assert out["delta_e_c"] == pytest.approx(p["delta_e_trim"] + du[1] + sig["delta_e_a"],
                                                 rel=1e-12)


def test_reference_generator_fmu_matches_analytic_step_responses(make_instance):
    inst = make_instance("ReferenceGenerator", "ref_steps")
    inst.initialize(parameters={"V_step_time": 1.0, "gamma_step1_time": 1.0,
                                "gamma_step2_time": 400.0, "gamma_step3_time": 400.0})
    n = 6000
    rows = np.array([inst.step(k) for k in range(n)])
    out = dict(zip(inst.outputs, rows.T, strict=True))
    t = np.arange(n) * H
    for name, base, size, (w1, w2, eps) in (
            ("V_ref", V0, 800.0, (1.0, 0.04, 0.8)),
            ("gamma_ref", 0.0, math.radians(0.35), (2.0, 0.12, 0.9))):
        num, den = filter_transfer_function(w1, w2, eps)
        keep = t >= 1.0
        _, y = signal.step(signal.lti(num, den), T=t[keep] - 1.0)
        expected = base + size * y
        assert np.max(np.abs(out[name][keep] - expected)) < 1e-6 * size, name
        assert np.all(out[name][~keep] == base)
