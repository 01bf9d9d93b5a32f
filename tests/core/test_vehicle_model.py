"""Core vehicle model: trim, hold at trim, linearization, flexible coupling (docs/spec.md, section
2)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hsvl1.linearization import appendix_matrices, finite_difference_matrices, full_jacobian
from hsvl1.model import Coefficients, derivatives, forces, pitch_and_modal_accelerations
from hsvl1.parameters import CruiseCondition, VehicleParameters
from hsvl1.trim import TRIM_TOLERANCE, TrimError, solve_trim
from hsvl1.vehicle import Vehicle

P = VehicleParameters.nominal()
CC = CruiseCondition()


@pytest.fixture(scope="module")
def trim():
    return solve_trim(CC.V_init, CC.h_init, CC.gamma_init, P)


def test_trim_residual_and_values(trim):
    assert trim.residual < 1e-10
    assert TRIM_TOLERANCE <= 1e-10
    assert math.degrees(trim.alpha) == pytest.approx(1.64, abs=0.01)
    assert trim.Phi == pytest.approx(0.268, abs=0.001)
    assert math.degrees(trim.delta_e) == pytest.approx(12.54, abs=0.01)
    dx = derivatives(trim.state, trim.Phi, trim.delta_e, P)
    assert max(abs(v) for v in dx) < 1e-9


def test_trim_refuses_impossible_condition():
    with pytest.raises(TrimError, match="trim did not converge"):
        solve_trim(50.0, CC.h_init, 0.0, P)


def test_trimmed_vehicle_with_trim_inputs_stays_put():
    v = Vehicle()
    v.initialize([])
    u = [v.trim.Phi, v.trim.delta_e]
    V0 = v.outputs()[0]
    for k in range(100):
        v.do_step(k * 0.01, 0.01, u)
    # docs/spec.md, section 2: drift < 1e-6 ft/s in 1 s
    assert abs(v.outputs()[0] - V0) < 1e-6
    assert max(abs(a - b) for a, b in zip(v.state, v.trim.state, strict=True)) < 1e-9


def test_appendix_matches_finite_differences_except_documented_pitch_row(trim):
    A, B = appendix_matrices(CC.V_init, 0.0, trim.alpha, CC.h_init, trim.Phi, trim.delta_e, P)
    Af, Bf = finite_difference_matrices(trim.state, P)
    rows = [0, 2, 3]                                               # theta, gamma, V rows agree
    np.testing.assert_allclose(A[rows], Af[rows], rtol=1e-5, atol=1e-12)
    np.testing.assert_allclose(B[rows], Bf[rows], rtol=1e-5, atol=1e-12)
    # Pitch row: the Appendix uses 1/Iyy where the coupled eq. 1 gives 1/(Iyy + psi1^2 + psi2^2)
    # (modal inertia), and its M_alpha also lacks the psi_i dN_i/dalpha terms.
    ratio = P.Iyy / (P.Iyy + P.psi1 ** 2 + P.psi2 ** 2)
    np.testing.assert_allclose(ratio * B[1], Bf[1], rtol=1e-5)
    assert ratio * A[1, 3] == pytest.approx(Af[1, 3], rel=1e-5)
    assert A[1, 0] == pytest.approx(2.987, rel=1e-3)
    assert Af[1, 0] == pytest.approx(2.300, rel=1e-3)


def test_appendix_as_printed_flips_only_gamma_row_signs(trim):
    args = (CC.V_init, 0.0, trim.alpha, CC.h_init, trim.Phi, trim.delta_e, P)
    A, B = appendix_matrices(*args)
    Ap, Bp = appendix_matrices(*args, as_printed=True)
    assert Ap[2, 3] == -A[2, 3] and np.all(Bp[2] == -B[2])
    np.testing.assert_array_equal(np.delete(Ap, 2, 0), np.delete(A, 2, 0))


def test_open_loop_short_period_unstable(trim):
    A, _ = appendix_matrices(CC.V_init, 0.0, trim.alpha, CC.h_init, trim.Phi, trim.delta_e, P)
    assert max(np.linalg.eigvals(A).real) > 1.0
    Afull, _ = full_jacobian(trim.state, (trim.Phi, trim.delta_e), P)
    assert max(np.linalg.eigvals(Afull).real) > 1.0


def test_flexible_coupling_solves_all_three_rows(trim):
    """The returned accelerations satisfy every row of eq. 1 simultaneously."""
    c = P
    M, N1, N2 = 1.2e5, 3.0, -2.0
    e1, e1d, e2, e2d = 0.7, -0.3, 0.4, 0.2
    q_dot, a1, a2 = pitch_and_modal_accelerations(M, e1, e1d, e2, e2d, N1, N2, c)
    assert q_dot == pytest.approx((M + c.psi1 * a1 + c.psi2 * a2) / c.Iyy, rel=1e-12)
    for a, e, ed, w, z, N, psi in ((a1, e1, e1d, c.omega1, c.zeta1, N1, c.psi1),
                                   (a2, e2, e2d, c.omega2, c.zeta2, N2, c.psi2)):
        assert a == pytest.approx(-2 * z * w * ed - w * w * e + N - psi * q_dot,
                                  rel=1e-10, abs=1e-10)


def test_modes_decoupled_when_psi_zero(trim):
    c = P.with_values(psi1=0.0, psi2=0.0)
    _, _, _, M, _, _ = forces(CC.V_init, trim.alpha, CC.h_init, trim.Phi, trim.delta_e, c)
    q_dot, _, _ = pitch_and_modal_accelerations(M, 1.0, 0.0, 1.0, 0.0, 0.0, 0.0, c)
    assert q_dot == pytest.approx(M / c.Iyy)


def test_coefficients_scale_from_nominal():
    c = Coefficients(P)
    c.scale(eps_CL_a=1.2, mass_factor=0.75)
    assert c.CL_a == pytest.approx(1.2 * P.CL_a)
    assert c.m == pytest.approx(0.75 * P.m)
    c.scale()
    assert c.CL_a == P.CL_a and c.m == P.m


def test_coefficients_declare_the_parameter_fields():
    """The annotations the type checker reads are the slots that exist, in the same order."""
    from dataclasses import fields

    assert list(Coefficients.__annotations__) == ["nominal"] + [f.name for f in fields(P)]
    assert set(Coefficients.__slots__) == set(Coefficients.__annotations__)


@pytest.mark.parametrize("substeps", [1, 2, 3])
@pytest.mark.parametrize("time_varying", [False, True])
def test_rk4_hold_is_bit_identical_to_rk4_step_on_derivatives(trim, substeps, time_varying):
    """The written-out vehicle integrator equals integrator.rk4_step(derivatives) bit for bit."""
    from hsvl1.integrator import rk4_step
    from hsvl1.model import rk4_hold
    from hsvl1.scenario_processes import ScenarioProcesses, ScenarioSettings

    rng = np.random.default_rng(3)
    proc = ScenarioProcesses(ScenarioSettings(aero_uncertainty=True, parametric_variation=True,
                                              seed=5))
    for trial in range(40):
        x = [v * (1.0 + 0.05 * rng.standard_normal()) + 1e-3 * rng.standard_normal()
             for v in trim.state]
        Phi_in = trim.Phi * (1.0 + 0.2 * rng.standard_normal())
        de_in = trim.delta_e * (1.0 + 0.2 * rng.standard_normal())
        t, h = 0.01 * trial * 7, 0.01
        c_ref, c_new = Coefficients(P), Coefficients(P)
        proc.apply(c_ref, t)
        proc.apply(c_new, t)

        def f(tau, xx, c_ref=c_ref, Phi_in=Phi_in, de_in=de_in):
            if time_varying:
                proc.apply(c_ref, tau)
            return derivatives(xx, Phi_in, de_in, c_ref)

        ref = list(x)
        dt = h / substeps
        for i in range(substeps):
            ref = rk4_step(f, t + i * dt, ref, dt)
        new = rk4_hold(x, Phi_in, de_in, c_new, t, h, substeps,
                       proc.apply if time_varying else None)
        assert np.array(new).tobytes() == np.array(ref).tobytes()


def test_rk4_hold_raises_like_the_reference(trim):
    from hsvl1.model import rk4_hold

    x = list(trim.state)
    x[0] = 0.0  # V = 0: division by zero in gamma_dot
    with pytest.raises(ZeroDivisionError):
        derivatives(x, trim.Phi, trim.delta_e, P)
    with pytest.raises(ZeroDivisionError):
        rk4_hold(x, trim.Phi, trim.delta_e, Coefficients(P), 0.0, 0.01, 2)
