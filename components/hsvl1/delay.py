"""Pure transport delay of the actuator commands (used for time-delay margins: cosim/README.md,
"Robustness envelope").

A sampled block (see :mod:`hsvl1.block`) at the system's sample period ``T_s`` = 0.01 s
(:data:`hsvl1.design.T_S`; docs/spec.md, section 6) between the baseline controller and the
vehicle::

    Phi_c_delayed(t_k)     = Phi_c(t_k - delay)
    delta_e_c_delayed(t_k) = delta_e_c(t_k - delay)          delay = n T_s, n = 0, 1, 2, ...

held over ``[t_k, t_{k+1})`` like every sampled output. Before ``t = delay`` the outputs hold the
inputs at ``t_0`` (the system is taken to sit at its initial condition, the trim, for ``t < 0``).
With ``delay = 0`` the block passes its inputs through unchanged, so a system with the block
inserted reproduces the system without it bit for bit (Gauss-Seidel: the block runs after its
source).
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Mapping, Sequence
from typing import Any

from . import kernels
from .block import Block, BlockInputError, BlockParameterError, Variable
from .design import T_S

#: Largest accepted delay [s]: far beyond any delay margin of interest; bounds the buffer.
MAX_DELAY = 100.0
#: Relative tolerance of "a multiple of T_s" and of the step size check.
_TOL = 1e-9
#: The compiled twin of :meth:`TransportDelay.do_step` (None: not built; :mod:`hsvl1.kernels`).
_KERNEL = kernels.load("_delay_kernel")


def delay_steps(delay: float, t_s: float = T_S) -> int:
    """The number of samples ``n = delay / T_s``.

    Raises
    ------
    BlockParameterError
        If ``delay`` is not finite, negative, above :data:`MAX_DELAY` or not a multiple of ``t_s``.
    """
    name = TransportDelay.MODEL_NAME
    if not math.isfinite(delay):
        raise BlockParameterError(f"{name}: parameter delay must be finite, got {delay!r}")
    if delay < 0:
        raise BlockParameterError(f"{name}: parameter delay must be >= 0, got {delay!r}")
    if delay > MAX_DELAY:
        raise BlockParameterError(f"{name}: parameter delay must be <= {MAX_DELAY} s, "
                                  f"got {delay!r}")
    n = round(delay / t_s)
    if abs(n * t_s - delay) > _TOL * max(t_s, delay):
        raise BlockParameterError(f"{name}: parameter delay = {delay!r} s is not a multiple of "
                                  f"the sample period T_s = {t_s} s")
    return int(n)


class TransportDelay(Block):
    """Delays ``Phi_c`` and ``delta_e_c`` by ``delay`` seconds (module docstring).

    Refuses communication steps other than ``T_s`` (the delay is counted in samples) with
    :class:`~hsvl1.block.BlockInputError`, like the other sampled units.
    """

    MODEL_NAME = "TransportDelay"
    sample_period = T_S
    KERNELS = ("_delay_kernel",)
    DESCRIPTION = "Pure transport delay of the actuator commands (multiple of T_s = 0.01 s)"
    INPUTS = (
        Variable("Phi_c", "-", "fuel-to-air ratio command to delay"),
        Variable("delta_e_c", "rad", "elevator deflection command to delay"),
    )
    OUTPUTS = (
        Variable("Phi_c_delayed", "-", "Phi_c(t - delay)", depends_on=("Phi_c",)),
        Variable("delta_e_c_delayed", "rad", "delta_e_c(t - delay)", depends_on=("delta_e_c",)),
    )
    PARAMETERS = (
        Variable("delay", "s", "transport delay, a multiple of T_s = 0.01 s", 0.0, min=0.0,
                 max=MAX_DELAY),
    )

    def __init__(self, parameters: Mapping[str, float] | None = None) -> None:
        super().__init__(parameters)
        self.n = delay_steps(self.parameters["delay"])
        self._buffer: deque[tuple[float, ...]] = deque()
        self._y: list[float] = [v.start for v in self.INPUTS]
        module = kernels.active(_KERNEL)
        #: The compiled twin of :meth:`do_step` (the samples stay in ``_buffer``).
        self._kernel = None if module is None else module.DelayKernel(self, T_S, _TOL)

    def initialize(self, inputs: Sequence[float]) -> None:
        """Outputs at ``t_0`` = inputs at ``t_0``; the history before ``t_0`` holds them too."""
        self.check_inputs(inputs)
        u = tuple(float(x) for x in inputs)
        self._buffer = deque([u] * self.n)
        self._y = list(u)

    def do_step(self, t: float, h: float, inputs: Sequence[float]) -> None:
        """Output ``u(t_k - delay)``, held over ``[t_k, t_{k+1})``; store ``u(t_k)``.

        Raises
        ------
        BlockInputError
            If ``h`` differs from ``T_s`` or an input is not finite (state unchanged).
        """
        kernel = self._kernel
        if kernel is not None and kernel.step(h, inputs):   # the compiled twin (hsvl1.kernels)
            return
        if not (math.isfinite(h) and abs(h - T_S) <= _TOL * T_S):
            raise BlockInputError(f"{self.MODEL_NAME}: communication step h={h!r} s differs from "
                                  f"the sample period T_s={T_S!r} s; the delay is counted in "
                                  "samples, so another step is refused")
        self.check_inputs(inputs)
        u = tuple(float(x) for x in inputs)
        if self.n == 0:
            self._y = list(u)
            return
        self._buffer.append(u)
        self._y = list(self._buffer.popleft())

    def outputs(self) -> list[float]:
        """``[Phi_c_delayed, delta_e_c_delayed]``."""
        return list(self._y)

    def get_state(self) -> dict[str, Any]:
        """The stored samples and the held outputs."""
        return {"buffer": [list(u) for u in self._buffer], "y": list(self._y)}

    def set_state(self, state: Mapping[str, Any]) -> None:
        """Restore :meth:`get_state`; refuses a buffer whose length is not ``delay / T_s``."""
        buffer = [tuple(float(x) for x in u) for u in state["buffer"]]
        if len(buffer) != self.n:
            raise BlockInputError(f"{self.MODEL_NAME}: state holds {len(buffer)} samples, the "
                                  f"delay needs {self.n}")
        self._buffer = deque(buffer)
        self._y = [float(x) for x in state["y"]]
