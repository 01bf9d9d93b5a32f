"""Small stand-ins for the six core blocks, with the real model names and variable names.

They follow the :mod:`hsvl1.block` interface and timing convention (the vehicle is continuous, the
others are sampled) with cheap, deterministic dynamics, so that the master can be tested end to
end through FMI and in-process in a few seconds. Not a model of anything.
"""

from __future__ import annotations

import math

import numpy as np

from hsvl1.block import Block, BlockInputError, Variable

V0 = 7702.0808
PHI_TRIM = 0.25
DE_TRIM = 0.2


def _r(name: str, start: float = 0.0, unit: str = "-") -> Variable:
    return Variable(name, unit, name, start)


class DummyVehicle(Block):
    """Linear 'vehicle': actuator lags and a damped pitch/path/speed response."""

    MODEL_NAME = "HypersonicVehicle"
    INPUTS = (_r("Phi_c", PHI_TRIM), _r("delta_e_c", DE_TRIM, "rad"))
    OUTPUTS = tuple(_r(n) for n in ("V", "gamma", "theta", "q", "h", "alpha", "Phi", "delta_e"))
    PARAMETERS = (
        _r("V_init", V0, "ft/s"), _r("h_init", 85000.0, "ft"),
        Variable("aero_uncertainty", "-", "", 0.0, "boolean"),
        Variable("input_disturbance", "-", "", 0.0, "boolean"),
        Variable("parametric_variation", "-", "", 0.0, "boolean"),
        Variable("reduced_control", "-", "", 0.0, "boolean"),
        Variable("seed", "-", "", 1, "integer"),
        Variable("substeps", "-", "", 4, "integer"),
        _r("blowup_time", 1e9, "s"), _r("fail_time", 1e9, "s"),
    )
    CALCULATED = (_r("Phi_trim"), _r("delta_e_trim", unit="rad"))

    def initialize(self, inputs):
        p = self.parameters
        self.x = [p["V_init"], 0.0, 0.02, 0.0, p["h_init"], PHI_TRIM, DE_TRIM]
        self.rng = np.random.default_rng(p["seed"])

    def outputs(self):
        V, g, th, q, h, phi, de = self.x
        return [V, g, th, q, h, th - g, phi, de]

    def calculated(self):
        return [PHI_TRIM, DE_TRIM]

    def _f(self, x, u):
        V, g, th, q, h, phi, de = x
        eff = 0.5 if self.parameters["reduced_control"] else 1.0
        return [400.0 * (phi - PHI_TRIM) - 0.01 * (V - self.parameters["V_init"]),
                0.5 * (th - g - 0.02) - 0.2 * g,
                q,
                -2.0 * q - 4.0 * (th - g - 0.02) + 3.0 * eff * (de - DE_TRIM),
                V * math.sin(g),
                5.0 * (u[0] - phi),
                20.0 * (u[1] - de)]

    def do_step(self, t, h, inputs):
        self.check_inputs(inputs)
        if t >= self.parameters["fail_time"]:
            raise BlockInputError(f"{self.MODEL_NAME}: refused the step at t = {t:.2f} s (test)")
        u = list(inputs)
        if self.parameters["input_disturbance"]:
            u[0] += 0.01 * float(self.rng.standard_normal())
        n = self.parameters["substeps"]
        dt = h / n
        x = self.x
        for _ in range(n):
            d = self._f(x, u)
            x = [a + dt * b for a, b in zip(x, d, strict=True)]
        if t >= self.parameters["blowup_time"]:
            x[2] += 0.05
        self.x = x


class DummyReference(Block):
    """Smooth step of V_ref and a sine of gamma_ref."""

    MODEL_NAME = "ReferenceGenerator"
    OUTPUTS = (_r("V_ref", V0), _r("gamma_ref"))
    PARAMETERS = (_r("V_start", V0), _r("dV", 10.0), _r("t_step", 0.5))

    def initialize(self, inputs):
        self._t = 0.0

    def _at(self, t):
        p = self.parameters
        s = max(0.0, t - p["t_step"])
        return [p["V_start"] + p["dV"] * (1.0 - math.exp(-s)), 0.01 * math.sin(0.5 * t)]

    def outputs(self):
        return self._at(self._t)

    def do_step(self, t, h, inputs):
        self._t = t


class DummyBaseline(Block):
    """Proportional feedback around the trim plus the augmentation increments."""

    MODEL_NAME = "BaselineController"
    INPUTS = tuple(_r(n) for n in ("V", "gamma", "theta", "q", "V_ref", "gamma_ref", "Phi_a",
                                   "delta_e_a"))
    OUTPUTS = (_r("Phi_c", PHI_TRIM), _r("delta_e_c", DE_TRIM), _r("Phi_b"), _r("delta_e_b"))
    PARAMETERS = (_r("kV", 0.002), _r("kg", 2.0), _r("kq", 0.3))

    def _law(self, u):
        V, g, th, q, Vr, gr, pa, da = u
        p = self.parameters
        pb = -p["kV"] * (V - Vr)
        db = -p["kg"] * (g - gr) - p["kq"] * q
        self._y = [PHI_TRIM + pb + pa, DE_TRIM + db + da, pb, db]

    def initialize(self, inputs):
        self._law(inputs)

    def outputs(self):
        return list(self._y)

    def do_step(self, t, h, inputs):
        self.check_inputs(inputs)
        self._law(inputs)


class _DummyL1(Block):
    """First-order estimator x_hat with a filtered 'adaptive' output (state advanced per step)."""

    TRACK = ""
    REF = ""
    OUT = ""
    PARAMETERS = (_r("A_m", -1.0), _r("k", 0.001), _r("T_s", 0.01, "s"))

    def initialize(self, inputs):
        self._xh = inputs[self._it]
        self._sig = 0.0
        self._u = 0.0

    def do_step(self, t, h, inputs):
        self.check_inputs(inputs)
        if abs(h - self.parameters["T_s"]) > 1e-12:
            raise BlockInputError(f"{self.MODEL_NAME}: step {h} != T_s")
        x = inputs[self._it]
        self._u = -self.parameters["k"] * (self._sig + (x - inputs[self._ir]))
        err = self._xh - x
        self._sig += -0.5 * err * h
        self._xh += h * (self.parameters["A_m"] * err + self._sig)

    def outputs(self):
        return [self._u, self._xh, self._sig]


class DummyL1Velocity(_DummyL1):
    MODEL_NAME = "L1Velocity"
    INPUTS = tuple(_r(n) for n in ("V", "V_ref", "alpha", "h", "Phi"))
    OUTPUTS = (_r("Phi_a"), _r("V_hat"), _r("sigma_hat"))
    _it, _ir = 0, 1


class DummyL1FlightPath(_DummyL1):
    MODEL_NAME = "L1FlightPath"
    INPUTS = tuple(_r(n) for n in ("gamma", "gamma_ref", "V", "alpha", "h", "Phi"))
    OUTPUTS = (_r("theta_c"), _r("q_c"), _r("gamma_hat"), _r("sigma_hat"))
    _it, _ir = 0, 1

    def outputs(self):
        return [self._u, 0.1 * self._u, self._xh, self._sig]


class DummyL1Pitch(_DummyL1):
    MODEL_NAME = "L1Pitch"
    INPUTS = tuple(_r(n) for n in ("q", "q_c", "V", "h"))
    OUTPUTS = (_r("delta_e_a"), _r("q_hat"), _r("sigma_hat"))
    _it, _ir = 0, 1


DUMMIES = {c.MODEL_NAME: c for c in (DummyVehicle, DummyReference, DummyBaseline, DummyL1Velocity,
                                      DummyL1FlightPath, DummyL1Pitch)}
