"""Linear margins of the sampled loop (cosim/study/envelope/linear.py)."""

from __future__ import annotations

import math

import control
import numpy as np
import pytest

from cosim.study.envelope import linear


def test_integrator_loop_known_margins() -> None:
    """ZOH integrator k/s -> L(z) = kT/(z - 1): |L| = kT/(2 sin(wT/2)), phase -(pi/2 + wT/2)."""
    k, T = 2.0, 0.01
    L = control.tf([k * T], [1.0, -1.0], T)
    m = linear.margins_of(L)
    wc = 2.0 / T * math.asin(k * T / 2.0)
    pm = math.pi / 2.0 - wc * T / 2.0
    assert m["crossover_rad_s"] == pytest.approx(wc, rel=1e-4)
    assert m["phase_margin_deg"] == pytest.approx(math.degrees(pm), rel=1e-4)
    assert m["delay_margin_s"] == pytest.approx(pm / wc, rel=1e-4)
    assert m["delay_margin_steps"] == pytest.approx(pm / wc / T, rel=1e-4)
    # continuous-time limit pi/(2 k) within the ZOH half-step
    assert abs(m["delay_margin_s"] - math.pi / (2 * k)) < T


def test_first_order_loop_infinite_gain_margin() -> None:
    """k/(s + a), k > a: w_c = sqrt(k^2 - a^2), PM = pi - atan(w_c / a), no phase crossover."""
    k, a = 3.0, 1.0
    L = control.sample_system(control.tf([k], [1.0, a]), 0.001, method="zoh")
    m = linear.margins_of(L)
    wc = math.sqrt(k * k - a * a)
    assert m["crossover_rad_s"] == pytest.approx(wc, rel=1e-3)
    # ZOH adds about wT/2 of phase lag
    assert m["phase_margin_deg"] == pytest.approx(
        math.degrees(math.pi - math.atan(wc / a) - wc * 0.001 / 2), rel=1e-3)


def test_baseline_nominal_loop_matches_design_eigenvalues() -> None:
    A, B, C = linear.loop_model("nominal", "baseline", "delta_e")
    z = np.linalg.eigvals(A + np.outer(B, C))
    assert np.abs(z).max() < 1.0
    assert np.abs(z).max() == pytest.approx(math.exp(-0.0155 * 0.01), abs=2e-7)
    s = np.log(z[np.abs(z) > 1e-6].astype(complex)) / 0.01
    # design.md section 2: first bending mode -0.231 +- 20.14j (sampled loop, ZOH: close)
    bend = s[np.argmin(np.abs(s - (-0.231 + 20.14j)))]
    assert abs(bend - (-0.231 + 20.14j)) < 0.1


def test_rows_and_csv(tmp_path) -> None:
    rows = linear.linear_margins(conditions=("nominal",), controllers=("baseline",),
                                 loops=("Phi",))
    assert len(rows) == 1 and rows[0]["closed_loop_stable"] is True
    path = linear.write_linear_margins(tmp_path, rows)
    text = path.read_text().splitlines()
    assert text[0].split(",") == list(linear.CSV_FIELDS)
    assert text[1].startswith("nominal,baseline,Phi,")


@pytest.mark.parametrize("kw, word", [({"condition": "nowhere"}, "condition"),
                                      ({"controller": "pid"}, "controller"),
                                      ({"loop": "q"}, "loop")])
def test_bad_input_names_it(kw, word) -> None:
    args = {"condition": "nominal", "controller": "baseline", "loop": "Phi", **kw}
    with pytest.raises(linear.LinearMarginError, match=word):
        linear.build_loop(**args)


def test_delay_margin_agrees_with_delayed_linear_loop() -> None:
    """The loop with floor(DM) whole steps of delay is stable, with ceil(DM) + 1 it is not."""
    A, B, C = linear.loop_model("nominal", "baseline", "delta_e")
    m = linear.margins_of(control.ss(A, B, -C, 0.0, linear.T_S))
    d = m["delay_margin_steps"]
    assert 1.0 < d < 100.0

    def rad(k):
        return np.abs(np.linalg.eigvals(linear.delayed_closed_loop(A, B, C, k))).max()

    assert rad(math.floor(d)) < 1.0
    assert rad(math.ceil(d) + 1) > 1.0
    assert linear.linear_delay_steps(A, B, C) in (math.ceil(d), math.ceil(d) + 1)


def test_delayed_closed_loop_register_and_bad_delay() -> None:
    """Scalar plant x+ = a x + b u, y = c x with u = y delayed by 2: z^3 - a z^2 - b c = 0."""
    A, B, C = np.array([[0.5]]), np.array([[1.0]]), np.array([[0.3]])
    M = linear.delayed_closed_loop(A, B, C, 2)
    assert np.allclose(np.sort_complex(np.linalg.eigvals(M)),
                       np.sort_complex(np.roots([1.0, -0.5, 0.0, -0.3])))
    with pytest.raises(linear.LinearMarginError, match="delay"):
        linear.delayed_closed_loop(A, B, C, -1)


def test_margins_need_discrete_loop() -> None:
    with pytest.raises(linear.LinearMarginError, match="dt"):
        linear.margins_of(control.tf([1.0], [1.0, 1.0]))


@pytest.mark.parametrize("controller, loop", [("augmented", "delta_e"), ("baseline", "Phi")])
def test_linear_model_predicts_the_sampled_loop(controller, loop) -> None:
    """A small pulse at the broken input: the nonlinear sampled loop (closed after the pulse)
    and the linear model give the same command deviations over 2 s."""
    sl = linear.build_loop("nominal", controller, loop)
    x, y, f = linear.equilibrium(sl)
    A, B, C = linear.jacobians(f, x, y)
    eps = 1e-4 * max(1.0, abs(y[0]))
    xn, _ = f(x, y + eps)
    xl = B[:, 0] * eps
    dev_nl, dev_l = [], []
    for _ in range(200):
        xn, yn = f(xn, None)
        dev_nl.append(yn[0] - y[0])
        dev_l.append(C[0] @ xl)
        xl = (A + B @ C) @ xl
    dev_nl, dev_l = np.array(dev_nl), np.array(dev_l)
    assert np.abs(dev_nl).max() > 1e-3 * eps            # the pulse does reach the command
    assert np.abs(dev_nl - dev_l).max() < 1e-3 * np.abs(dev_nl).max()


def test_delayed_linear_loop_predicts_delayed_sampled_loop() -> None:
    """Both inputs delayed by d = 3 steps (u_k = y_{k-d}): the shift-register model and the
    nonlinear sampled loop with the same delay agree on the command deviations over 1.5 s."""
    d = 3
    sl = linear.build_loop("nominal", "augmented", tuple(linear.LOOPS))
    x, y, f = linear.equilibrium(sl)
    A, B, C = linear.jacobians(f, x, y)
    n, m = B.shape
    eps = np.array([1e-6, 1e-6])
    M = linear.delayed_closed_loop(A, B, C, d)
    z = np.zeros(n + d * m)
    z[:n] = B @ eps                              # the pulse u_0 = y* + eps
    xn, y0 = f(x, y + eps)
    ys = [y0]
    dev_nl, dev_l = [], []
    for k in range(1, 150):
        u = ys[k - d] if k >= d else y
        xn, yk = f(xn, u)
        ys.append(yk)
        dev_nl.append(yk - y)
        dev_l.append(C @ z[:n])
        z = M @ z
    dev_nl, dev_l = np.array(dev_nl), np.array(dev_l)
    scale = np.abs(dev_nl).max()
    assert scale > 1e-9
    assert np.abs(dev_nl - dev_l).max() < 1e-3 * scale


def test_unbuildable_loop_is_one_clear_error() -> None:
    with pytest.raises(linear.LinearMarginError, match="cannot be set up.*V_init"):
        linear.build_loop("custom", "baseline", "Phi", {"HypersonicVehicle.V_init": -1.0})


def test_no_equilibrium_is_reported() -> None:
    """With no Newton step from the loop's start, a corner that is not at the design trim (the
    baseline's trim feed-forward is the nominal one) is refused, not linearized off-equilibrium."""
    sl = linear.build_loop("CM_a+30%_ce-30%", "baseline", "Phi")
    with pytest.raises(linear.LinearMarginError, match="no closed-loop equilibrium"):
        linear.equilibrium(sl, newton=0)
