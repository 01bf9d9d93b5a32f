"""A unit that is not part of the project (bring-your-own-FMU test).

``CommandRelay`` scales two commands by ``gain`` (``y = gain * u``; ``gain = 1`` passes them
through bit for bit). Its FMU is built from :mod:`cosimtest_fmu_CommandRelay` with the tests'
generic adapter; it carries no vendor annotation, so the master takes it as sampled.
"""

from __future__ import annotations

from hsvl1.block import Block, Variable


class CommandRelay(Block):
    MODEL_NAME = "CommandRelay"
    INPUTS = (Variable("u_Phi", "-", "fuel-to-air ratio command in"),
              Variable("u_de", "rad", "elevator command in"))
    OUTPUTS = (Variable("y_Phi", "-", "gain * u_Phi", depends_on=("u_Phi",)),
               Variable("y_de", "rad", "gain * u_de", depends_on=("u_de",)))
    PARAMETERS = (Variable("gain", "-", "scale of both commands", 1.0),)

    def initialize(self, inputs):
        self._law(inputs)

    def _law(self, inputs):
        g = self.parameters["gain"]
        self._y = [g * float(inputs[0]), g * float(inputs[1])]

    def do_step(self, t, h, inputs):
        self.check_inputs(inputs)
        self._law(inputs)

    def outputs(self):
        return list(self._y)

    def get_state(self):
        return {"y": list(self._y)}

    def set_state(self, state):
        self._y = list(state["y"])
