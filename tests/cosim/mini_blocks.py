"""A three-block chain for exact timing tests of the schedule (direct engine only).

``ReferenceGenerator`` (sampled) outputs ``u_k = sin(t_k)``; ``BaselineController`` (sampled)
passes it through, ``y_k = u``; ``HypersonicVehicle`` (continuous) integrates ``x' = y`` with one
Euler step per communication step.
"""

from __future__ import annotations

import math

from hsvl1.block import Block, Variable


class Source(Block):
    MODEL_NAME = "ReferenceGenerator"
    OUTPUTS = (Variable("u", "-", "u"),)

    def initialize(self, inputs):
        self.t = 0.0

    def do_step(self, t, h, inputs):
        self.t = t

    def outputs(self):
        return [math.sin(self.t)]


class PassThrough(Block):
    MODEL_NAME = "BaselineController"
    INPUTS = (Variable("u", "-", "u"),)
    OUTPUTS = (Variable("y", "-", "y"),)

    def initialize(self, inputs):
        self.y = inputs[0]

    def do_step(self, t, h, inputs):
        self.y = inputs[0]

    def outputs(self):
        return [self.y]


class Integrator(Block):
    MODEL_NAME = "HypersonicVehicle"
    INPUTS = (Variable("y", "-", "y"),)
    OUTPUTS = (Variable("x", "-", "x"),)

    def initialize(self, inputs):
        self.x = 1.0

    def do_step(self, t, h, inputs):
        self.x = self.x + h * inputs[0]

    def outputs(self):
        return [self.x]


BLOCKS = {"ReferenceGenerator": f"{__file__}:Source",
          "BaselineController": f"{__file__}:PassThrough",
          "HypersonicVehicle": f"{__file__}:Integrator"}
