"""Fixed-step classical Runge-Kutta integration (docs/spec.md, section 2: RK4 with substeps)."""

from __future__ import annotations

from collections.abc import Callable

Derivative = Callable[[float, list[float]], list[float]]


def rk4_step(f: Derivative, t: float, x: list[float], dt: float) -> list[float]:
    """One classical fourth-order Runge-Kutta step.

    Parameters
    ----------
    f : callable
        ``f(t, x) -> dx/dt`` on lists of floats.
    t : float
        Time at the start of the step [s].
    x : list of float
        State at ``t``.
    dt : float
        Step [s].

    Returns
    -------
    list of float
        State at ``t + dt``.
    """
    half = 0.5 * dt
    k1 = f(t, x)
    k2 = f(t + half, [xi + half * ki for xi, ki in zip(x, k1, strict=True)])
    k3 = f(t + half, [xi + half * ki for xi, ki in zip(x, k2, strict=True)])
    k4 = f(t + dt, [xi + dt * ki for xi, ki in zip(x, k3, strict=True)])
    sixth = dt / 6.0
    return [xi + sixth * (a + 2.0 * b + 2.0 * c + d)
            for xi, a, b, c, d in zip(x, k1, k2, k3, k4, strict=True)]


def rk4_integrate(f: Derivative, t: float, x: list[float], h: float, substeps: int) -> list[float]:
    """Advance ``x`` from ``t`` to ``t + h`` with ``substeps`` equal RK4 steps."""
    dt = h / substeps
    for i in range(substeps):
        x = rk4_step(f, t + i * dt, x, dt)
    return x
