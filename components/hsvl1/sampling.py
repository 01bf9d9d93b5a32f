"""Sample-and-hold of a sampled block at communication steps that divide its sample period.

A *sampled* block (:mod:`hsvl1.block`) is discretized for its sample period ``T_s`` (the L1
augmenters' parameter ``T_s``; :data:`hsvl1.design.T_S` = 0.01 s for the reference generator,
the baseline and the transport delay; docs/spec.md, section 3). A master may step it by any
``h`` with ``T_s / h = n`` an integer ``>= 1`` (within the relative tolerance :data:`STEP_TOL`):
at the sample instants ``t_start + j T_s`` the block's ``do_step(t, T_s, inputs)`` samples the
inputs and computes the outputs it holds until the next sample instant; over the ``n - 1``
communication steps in between nothing is computed and the outputs stay as they are (a zero-order
hold, which is what the block's equations assume between samples). So a system stepped by
``h = T_s / n`` in Gauss-Seidel order reproduces the ``h = T_s`` run at the sample instants up
to the continuous units' own integration error (docs/architecture.md, "Timing").

Any other step (``h > T_s``, ``T_s / h`` not an integer, a step that would carry past the next
sample instant) is refused with one message naming ``T_s`` and ``h``. A master with a variable
step (the baseline declares ``canHandleVariableCommunicationStepSize``) may change ``h`` between
steps as long as every step divides ``T_s`` and ends at or before the next sample instant.

:class:`SampleClock` is plain Python, used by the FMU adapter (:mod:`hsvl1.fmi_adapter`) and
testable without FMI; :func:`sample_index` is the same grid for the vehicle's per-sample random
input disturbance (:meth:`hsvl1.vehicle.Vehicle.do_step`).
"""

from __future__ import annotations

import math

__all__ = ["STEP_TOL", "SampleClock", "event_onset", "sample_index", "step_refusal"]

#: Relative tolerance of "``T_s / h`` is an integer" and of "at a sample instant": ``|n h - T_s|
#: <= STEP_TOL T_s``. Far above the round-off of ``T_s / h`` in doubles (about 1e-16) and of the
#: time a host accumulates step by step (OMSimulator adds ``h`` to its time and shortens the last
#: step to end on the stop time: measured ``h = 0.0009999999985410568`` for 0.001 at 20 s, 1.5e-10
#: of ``T_s``; 1e-9 refused it), and far below any step a master means (``n`` would have to exceed
#: 10^7 for two admissible steps to be this close).
STEP_TOL = 1e-7


def step_refusal(model: str, period: float, h: float) -> str | None:
    """Why the communication step ``h`` is refused by a unit sampled at ``period`` (None: it is
    accepted: ``period / h`` is an integer ``n >= 1`` within :data:`STEP_TOL`)."""
    if math.isfinite(h) and h > 0.0:
        ratio = period / h
        n = round(ratio)
        if n >= 1 and abs(n * h - period) <= STEP_TOL * period:
            return None
        what = f"T_s/h = {ratio:.6g} is not an integer >= 1"
    else:
        what = "h must be finite and > 0"
    return (f"{model}: communication step h={h!r} s does not divide the sample period "
            f"T_s={period!r} s ({what}); the unit updates at the sample instants and holds its "
            f"outputs between them, so it accepts h = T_s/n for an integer n >= 1 only (relative "
            f"tolerance {STEP_TOL:g}); step refused")


class SampleClock:
    """Where a sampled unit stands within its sample period, from one communication step to the
    next.

    Parameters
    ----------
    period : float
        The sample period ``T_s`` [s], finite and > 0.

    Attributes
    ----------
    elapsed : float or None
        Time since the last sample instant at the end of the last accepted step; ``None`` before
        the first step (whose start is a sample instant).
    """

    def __init__(self, period: float) -> None:
        if not (math.isfinite(period) and period > 0.0):
            raise ValueError(f"sample period must be finite and > 0, got {period!r}")
        self.period = float(period)
        self.elapsed: float | None = None
        self._tol = STEP_TOL * self.period
        #: :meth:`due` once :attr:`elapsed` reaches this (``T_s`` less the tolerance)
        self.due_after = self.period - self._tol

    def refusal(self, model: str, h: float) -> str | None:
        """Why a step ``h`` from here is refused (None: accepted; nothing changes)."""
        why = step_refusal(model, self.period, h)
        if why is not None:
            return why
        since = 0.0 if self.due() else self.elapsed
        assert since is not None
        if since + h > self.period + self._tol:
            return (f"{model}: communication step h={h!r} s would carry past the next sample "
                    f"instant ({self.period - since!r} s away; T_s={self.period!r} s); the unit "
                    "must be stepped onto every sample instant, step refused")
        return None

    def due(self) -> bool:
        """Whether the current time is a sample instant (the next step must sample)."""
        e = self.elapsed
        return e is None or e >= self.due_after

    def advance(self, h: float) -> None:
        """Account for an accepted step ``h`` (sampling at its start if :meth:`due`)."""
        since = 0.0 if self.due() or self.elapsed is None else self.elapsed
        self.elapsed = since + h

    def get_state(self) -> float | None:
        """:attr:`elapsed` (JSON-serializable)."""
        return self.elapsed

    def set_state(self, elapsed: float | None) -> None:
        """Restore :meth:`get_state`."""
        self.elapsed = None if elapsed is None else float(elapsed)


def sample_index(t: float, period: float) -> int:
    """Index ``j`` of the sample period ``[j T, (j + 1) T)`` holding ``t >= 0`` (``T`` =
    ``period``), a time within :data:`STEP_TOL` of a sample instant counting as that instant.

    For ``t = k T`` this is ``round(t / T)`` exactly (so a step equal to the period indexes by
    the step number, as before), for the times between the instants the period they fall in.
    The compiled vehicle kernel (``_processes_kernel.pyx``) computes the same with C doubles.
    """
    q = t / period
    r = round(q)
    if abs(q - r) <= STEP_TOL * max(1.0, abs(r)):
        return int(r)
    return math.floor(q)


def event_onset(t_event: float) -> float:
    """The earliest host time at which an event at ``t_event`` (a fault of scenario V) is in
    force: ``t_event`` less :data:`STEP_TOL` of ``max(1, |t_event|)``.

    A host that accumulates its time step by step (OMSimulator: ``t += h``) reaches 200 s as
    199.99999999997; without the tolerance the fault would start one step late there, while the
    project's master (``t_k = k h``, exactly 120.0 and 200.0 at the fault steps) is unaffected:
    its grid times before an event are a whole step below it. The same tolerance as the reference
    generator's steps (``hsvl1/reference.py``, ``_TIME_TOL``).
    """
    return t_event - STEP_TOL * max(1.0, abs(t_event))
