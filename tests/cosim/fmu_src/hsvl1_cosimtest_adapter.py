"""Generic PythonFMU adapter around a core block, for the master's tests only.

Initialization-mode protocol expected by the master (:mod:`cosim.engine.schedule`): while in
initialization mode, reading outputs gives ``block.initialize(current inputs)`` outputs; leaving
initialization mode initializes once more with the final inputs. ``do_step`` refusing the step
(``BlockInputError``) logs an error and returns False (fmi2Discard).
"""

from __future__ import annotations

from pythonfmu import Boolean, Fmi2Causality, Fmi2Slave, Fmi2Variability, Integer, Real
from pythonfmu.enums import Fmi2Initial, Fmi2Status

from hsvl1.block import BlockInputError
from hsvl1.fmi_exit import register_clean_exit


class BlockSlave(Fmi2Slave):
    """Subclasses set ``BLOCK`` to a core block class."""

    BLOCK: type = None  # type: ignore[assignment]

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        register_clean_exit(self.resources, type(self).__name__)  # as the real units do
        B = self.BLOCK
        self._in = [float(v.start) for v in B.INPUTS]
        self._out = [float(v.start) for v in B.OUTPUTS]
        self._calc = [float(v.start) for v in getattr(B, "CALCULATED", ())]
        self._par = {p.name: p.start for p in B.PARAMETERS}
        self._block = None
        self._init_mode = False
        for i, v in enumerate(B.INPUTS):
            self.register_variable(Real(
                v.name, causality=Fmi2Causality.input, variability=Fmi2Variability.continuous,
                start=float(v.start), getter=lambda i=i: self._in[i],
                setter=lambda x, i=i: self._in.__setitem__(i, x)))
        for i, v in enumerate(B.OUTPUTS):
            self.register_variable(Real(
                v.name, causality=Fmi2Causality.output, variability=Fmi2Variability.continuous,
                initial=Fmi2Initial.exact, start=float(v.start),
                getter=lambda i=i: self._out[i]))
        for i, v in enumerate(getattr(B, "CALCULATED", ())):
            self.register_variable(Real(
                v.name, causality=Fmi2Causality.calculatedParameter,
                variability=Fmi2Variability.fixed, getter=lambda i=i: self._calc[i]))
        kinds = {"real": (Real, float), "integer": (Integer, int), "boolean": (Boolean, bool)}
        for p in B.PARAMETERS:
            cls, conv = kinds[p.kind]
            self.register_variable(cls(
                p.name, causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed,
                start=conv(p.start), getter=lambda n=p.name: self._par[n],
                setter=lambda x, n=p.name, conv=conv: self._par.__setitem__(n, conv(x))))

    def enter_initialization_mode(self):
        self._init_mode = True

    def _initialize(self):
        if self._block is None:
            self._block = self.BLOCK(self._par)
        self._block.initialize(list(self._in))
        self._out[:] = self._block.outputs()
        self._calc[:] = self._block.calculated()

    def get_real(self, vrs):
        if self._init_mode:
            self._initialize()
        return super().get_real(vrs)

    def exit_initialization_mode(self):
        self._initialize()
        self._init_mode = False

    def do_step(self, current_time, step_size):
        try:
            self._block.do_step(current_time, step_size, self._in)
        except BlockInputError as exc:
            self.log(str(exc), Fmi2Status.error)
            return False
        self._out[:] = self._block.outputs()
        return True
