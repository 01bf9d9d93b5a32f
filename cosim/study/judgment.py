"""Whether a run holds: the loss-of-control criterion and the control-activity metrics.

A run that leaves the departure envelope (``status == "unstable"``, the engine's hard stop:
``[[envelope]]`` of ``scenarios.toml``) is lost by *departure*. A run that stays inside it still
does not hold (docs/judgment.md) when, for at least a sustained time,

* **oscillation**: the oscillation amplitude of one of the watched signals (pitch rate, elevator
  command, fuel-ratio command) stays above its floor. The amplitude at ``t`` is half the
  peak-to-peak value, over the window ``[t - window, t]``, of the signal minus its centred moving
  mean over ``detrend`` seconds (which removes the slow manoeuvre and keeps what oscillates
  faster than it). A decaying oscillation falls below the floor within the sustain time; a
  sustained one (a limit cycle) does not;
* **wind-up**: a command stays beyond its actuator's position limit (``|delta_e_c| > de_max``,
  ``Phi_c`` outside ``[Phi_min, Phi_max]``; the limits of the run's own vehicle parameters);
* **tracking**: a tracking error ``|V - V_ref|``, ``|gamma - gamma_ref|`` stays beyond its bound.

Every threshold is data: ``[judgment]`` of ``scenarios.toml``, each with its reason
(:class:`Criterion`). The verdict (:class:`Verdict`) names the first reason in time and the time
it was decided (the end of the first sustained interval), so that it can be checked against the
time series.

The control-activity metrics (:func:`control_activity`) describe how the controller used the
actuators, whether or not the run holds: the time fraction each command is at or beyond its
limit, its peak excess over the limit, the RMS of the elevator rate and an oscillation index of
the pitch rate over the last part of the run.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Hashable, Mapping, Sequence
from dataclasses import dataclass, replace
from functools import partial
from typing import Any

import numpy as np

#: Verdict reasons, in the order they are reported.
HOLDS = "holds"
DEPARTURE = "departure"
OSCILLATION = "oscillation"
WINDUP = "wind-up"
TRACKING = "tracking"
REASONS = (HOLDS, DEPARTURE, OSCILLATION, WINDUP, TRACKING)


def row_verdict(row: Mapping[str, str]) -> str:
    """The verdict of a ``runs.csv`` row: as recorded, or, for a file written before the
    criterion, its status (``ok`` holds; any other status stands as it is)."""
    return row.get("verdict") or (HOLDS if row["status"] == "ok" else row["status"])


@dataclass(frozen=True)
class Floor:
    """A watched signal and the amplitude (or error) it must not sustain.

    Attributes
    ----------
    signal : str
        Logged signal name (``q``, ``delta_e_c``, ...).
    limit : float
        Amplitude floor (oscillation) or error bound (tracking) in ``unit``.
    unit : str
        ``"deg"``, ``"deg/s"``: the signal is in rad (rad/s) and converted; else as logged.
    reference : str
        Tracking only: the reference signal subtracted (``V_ref``, ``gamma_ref``).
    """

    signal: str
    limit: float
    unit: str = ""
    reference: str = ""

    def values(self, columns: Mapping[str, np.ndarray]) -> np.ndarray:
        """The signal (minus its reference) in :attr:`unit`."""
        x = np.asarray(columns[self.signal], dtype=float)
        if self.reference:
            x = x - np.asarray(columns[self.reference], dtype=float)
        return np.degrees(x) if self.unit.startswith("deg") else x


@dataclass(frozen=True)
class Criterion:
    """The thresholds of the loss-of-control criterion (``[judgment]`` of ``scenarios.toml``).

    Attributes
    ----------
    window : float
        Amplitude window [s].
    detrend : float
        Length of the centred moving mean removed before the amplitude is taken [s].
    sustain : float
        Time an oscillation must stay above its floor to be sustained [s].
    oscillation : tuple of Floor
        Watched signals and their amplitude floors.
    windup_time : float
        Time a command must stay beyond its limit to be wound up [s].
    tracking_time : float
        Time a tracking error must stay beyond its bound [s].
    tracking : tuple of Floor
        Tracking errors (``signal`` minus ``reference``) and their bounds.
    """

    window: float = 5.0
    detrend: float = 2.0
    sustain: float = 20.0
    oscillation: tuple[Floor, ...] = ()
    windup_time: float = 5.0
    tracking_time: float = 10.0
    tracking: tuple[Floor, ...] = ()

    def scaled(self, name: str, factor: float) -> Criterion:
        """This criterion with one threshold (:meth:`threshold_names`) times ``factor``."""
        kind, _, signal = name.partition(":")

        def scale(floors: tuple[Floor, ...]) -> tuple[Floor, ...]:
            return tuple(replace(f, limit=f.limit * factor) if f.signal == signal else f
                         for f in floors)

        if kind == "oscillation":
            return replace(self, oscillation=scale(self.oscillation))
        if kind == "tracking":
            return replace(self, tracking=scale(self.tracking))
        times = {"window": self.window, "detrend": self.detrend, "sustain": self.sustain,
                 "windup_time": self.windup_time, "tracking_time": self.tracking_time}
        if name not in times:
            raise ValueError(f"unknown threshold {name!r}")
        return replace(self, **{name: times[name] * factor})  # type: ignore[arg-type]

    def threshold_names(self) -> tuple[str, ...]:
        """Names of the thresholds :meth:`scaled` varies (the sensitivity study)."""
        return (("sustain",) + tuple(f"oscillation:{f.signal}" for f in self.oscillation)
                + ("windup_time", "tracking_time")
                + tuple(f"tracking:{f.signal}" for f in self.tracking))


@dataclass(frozen=True)
class Limits:
    """Actuator position limits the commands are judged against [rad], [-]."""

    de_max: float
    Phi_min: float
    Phi_max: float


@dataclass(frozen=True)
class Verdict:
    """Whether a run holds, why not, and when that was decided.

    Attributes
    ----------
    reason : str
        One of :data:`REASONS`.
    t_decided : float or None
        Time the reason was established [s] (the loss for a departure, the end of the first
        sustained interval otherwise); None for a run that holds.
    t_onset : float or None
        Start of that interval [s] (the loss for a departure).
    signal : str
        The signal that decided it ('' for holds and departure).
    """

    reason: str
    t_decided: float | None = None
    t_onset: float | None = None
    signal: str = ""

    @property
    def holds(self) -> bool:
        """True if the run holds."""
        return self.reason == HOLDS

    def describe(self) -> str:
        """One line, e.g. ``oscillation of q from 41.20 s, decided at 61.20 s``."""
        if self.reason == HOLDS:
            return HOLDS
        if self.reason == DEPARTURE:
            return f"departure at {self.t_decided:.2f} s"
        return (f"{self.reason} of {self.signal} from {self.t_onset:.2f} s, decided at "
                f"{self.t_decided:.2f} s")


def oscillation_amplitude(x: np.ndarray, step: float, window: float, detrend: float
                          ) -> np.ndarray:
    """Half the peak-to-peak value of ``x`` minus its centred ``detrend``-s moving mean, over the
    trailing window ``[t - window, t]`` (module docstring); same length as ``x``."""
    # imported here, not with the module: the scenario book imports this module at every start,
    # and scipy.ndimage costs a third of a second there (docs/benchmarks.md, "Start-up")
    from scipy.ndimage import maximum_filter1d, minimum_filter1d, uniform_filter1d

    x = np.asarray(x, dtype=float)
    n_mean = max(1, int(round(detrend / step)))
    n_win = max(1, int(round(window / step)))
    hp = x - uniform_filter1d(x, n_mean, mode="nearest")
    # origin shifts the window so that sample k covers k - n_win + 1 .. k (trailing)
    origin = (n_win - 1) // 2
    return 0.5 * (maximum_filter1d(hp, n_win, origin=origin, mode="nearest")
                  - minimum_filter1d(hp, n_win, origin=origin, mode="nearest"))


def first_sustained(mask: np.ndarray, time: np.ndarray, duration: float
                    ) -> tuple[float, float] | None:
    """``(onset, decided)`` of the first interval where ``mask`` holds for ``duration`` seconds.

    ``decided = onset + duration`` is the first sample at which the interval had lasted that
    long; None if no interval does.
    """
    mask = np.asarray(mask, dtype=bool)
    if mask.size == 0:
        return None
    step = float(time[1] - time[0]) if time.size > 1 else 0.0
    need = int(math.ceil(duration / step - 1e-9)) if step > 0 else 0
    edges = np.diff(np.concatenate(([0], mask.astype(np.int8), [0])))
    starts, ends = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)
    for a, b in zip(starts, ends, strict=True):
        if b - a > need:
            return float(time[a]), float(time[a + need])
    return None


def _beyond(columns: Mapping[str, np.ndarray], limits: Limits) -> dict[str, np.ndarray]:
    """Per command, where it is beyond its position limit."""
    out = {}
    if "delta_e_c" in columns:
        out["delta_e_c"] = np.abs(np.asarray(columns["delta_e_c"])) > limits.de_max
    if "Phi_c" in columns:
        phi = np.asarray(columns["Phi_c"])
        out["Phi_c"] = (phi > limits.Phi_max) | (phi < limits.Phi_min)
    return out


class Memo:
    """What :func:`judge` derives from one run's series (amplitudes, masks, first sustained
    intervals), kept for the next judgment of the same run with other thresholds
    (:func:`sensitivity`): each is computed once, from the same arrays by the same functions, so
    the verdicts are those computed afresh. Valid for one run's ``time`` and ``columns`` only."""

    def __init__(self) -> None:
        self._values: dict[Hashable, Any] = {}

    def get(self, key: Hashable, make: Callable[[], Any]) -> Any:
        """The value under ``key``, made by ``make()`` the first time."""
        try:
            return self._values[key]
        except KeyError:
            value = self._values[key] = make()
            return value


def _amplitude(memo: Memo, f: Floor, columns: Mapping[str, np.ndarray], step: float,
               criterion: Criterion) -> np.ndarray:
    key = ("amplitude", f.signal, f.unit, f.reference, criterion.window, criterion.detrend)
    return memo.get(key, lambda: oscillation_amplitude(f.values(columns), step, criterion.window,
                                                       criterion.detrend))


def _sustained(memo: Memo, key: Hashable, time: np.ndarray, duration: float,
               mask: Callable[..., np.ndarray], *args: Any) -> tuple[float, float] | None:
    """:func:`first_sustained` of the mask ``mask(*args)`` (both kept in ``memo`` under
    ``key``)."""
    return memo.get(("sustained", key, duration),
                    lambda: first_sustained(memo.get(("mask", key), lambda: mask(*args)), time,
                                            duration))


def _tracking_mask(f: Floor, columns: Mapping[str, np.ndarray]) -> np.ndarray:
    return np.abs(f.values(columns)) > f.limit


def judge(time: np.ndarray, columns: Mapping[str, np.ndarray], limits: Limits,
          criterion: Criterion, t_departure: float | None = None,
          memo: Memo | None = None) -> Verdict:
    """The verdict of one run (module docstring).

    Parameters
    ----------
    time : array
        Sample times ``t_k = k h`` [s].
    columns : mapping of str to array
        Logged signals (at least those the criterion watches; a missing one is skipped).
    limits : Limits
        The run's actuator limits.
    criterion : Criterion
    t_departure : float, optional
        Time the run left the envelope (its ``t_unstable``); the verdict is then a departure
        unless another reason was decided before it.
    memo : Memo, optional
        What earlier judgments of the same run derived (:func:`sensitivity`).
    """
    time = np.asarray(time, dtype=float)
    memo = Memo() if memo is None else memo
    found: list[Verdict] = []
    if time.size > 1:
        step = float(time[1] - time[0])
        for f in criterion.oscillation:
            if f.signal in columns:
                amp = _amplitude(memo, f, columns, step, criterion)
                hit = _sustained(memo, ("oscillation", f, criterion.window, criterion.detrend),
                                 time, criterion.sustain, np.greater, amp, f.limit)
                if hit:
                    found.append(Verdict(OSCILLATION, hit[1], hit[0], f.signal))
        beyond = memo.get(("beyond", limits), lambda: _beyond(columns, limits))
        for name, mask in beyond.items():
            hit = _sustained(memo, ("beyond", limits, name), time, criterion.windup_time,
                             np.asarray, mask)
            if hit:
                found.append(Verdict(WINDUP, hit[1], hit[0], name))
        for f in criterion.tracking:
            if f.signal in columns and f.reference in columns:
                hit = _sustained(memo, ("tracking", f), time, criterion.tracking_time,
                                 _tracking_mask, f, columns)
                if hit:
                    found.append(Verdict(TRACKING, hit[1], hit[0], f.signal))
    if t_departure is not None:
        found.append(Verdict(DEPARTURE, float(t_departure), float(t_departure)))
    if not found:
        return Verdict(HOLDS)
    order = {r: i for i, r in enumerate(REASONS)}
    return min(found, key=lambda v: (v.t_decided, order[v.reason]))


# -- control activity ------------------------------------------------------------------------------

#: Keys of :func:`control_activity`, with their units.
ACTIVITY_KEYS: tuple[tuple[str, str], ...] = (
    ("delta_e_limit_fraction", "-"), ("Phi_limit_fraction", "-"),
    ("delta_e_c_peak_over_deg", "deg"), ("Phi_c_peak_over", "-"),
    ("delta_e_rate_rms_deg_s", "deg/s"), ("q_oscillation_deg_s", "deg/s"))


def control_activity(time: np.ndarray, columns: Mapping[str, np.ndarray], limits: Limits,
                     criterion: Criterion, last: float = 60.0,
                     memo: Memo | None = None) -> dict[str, float]:
    """How the run used its actuators (module docstring); NaN where a signal is not logged.

    * ``delta_e_limit_fraction``, ``Phi_limit_fraction``: fraction of the samples at which the
      command is at or beyond its position limit (the position is then at its effective limit:
      the limit times the effectiveness, docs/spec.md, section 4);
    * ``delta_e_c_peak_over_deg``, ``Phi_c_peak_over``: largest excess of the command over its
      limit (0 if it never passes it);
    * ``delta_e_rate_rms_deg_s``: RMS of the elevator position's rate (finite differences);
    * ``q_oscillation_deg_s``: RMS of the pitch rate's oscillation amplitude
      (:func:`oscillation_amplitude`, the criterion's window and detrend) over the last ``last``
      seconds of the run (before the loss for a lost run).

    ``memo``: what :func:`judge` derived from the same ``time`` and ``columns`` (:class:`Memo`).
    """
    out = {k: math.nan for k, _u in ACTIVITY_KEYS}
    time = np.asarray(time, dtype=float)
    if time.size < 2:
        return out
    step = float(time[1] - time[0])
    if "delta_e_c" in columns:
        de = np.abs(np.asarray(columns["delta_e_c"], dtype=float))
        out["delta_e_limit_fraction"] = float(np.mean(de >= limits.de_max))
        out["delta_e_c_peak_over_deg"] = math.degrees(max(0.0, float(de.max()) - limits.de_max))
    if "Phi_c" in columns:
        phi = np.asarray(columns["Phi_c"], dtype=float)
        out["Phi_limit_fraction"] = float(np.mean((phi >= limits.Phi_max)
                                                  | (phi <= limits.Phi_min)))
        out["Phi_c_peak_over"] = max(0.0, float(phi.max()) - limits.Phi_max,
                                     limits.Phi_min - float(phi.min()))
    if "delta_e" in columns:
        rate = np.diff(np.degrees(np.asarray(columns["delta_e"], dtype=float))) / step
        out["delta_e_rate_rms_deg_s"] = float(np.sqrt(np.mean(rate * rate)))
    if "q" in columns:
        amp = _amplitude(Memo() if memo is None else memo, Floor("q", 0.0, "deg/s"), columns,
                         step, criterion)
        tail = amp[time >= time[-1] - last]
        out["q_oscillation_deg_s"] = float(np.sqrt(np.mean(tail * tail)))
    return out


def longest(mask: np.ndarray, step: float) -> float:
    """Duration of the longest run of ``True`` in ``mask`` [s] (samples times ``step``)."""
    mask = np.asarray(mask, dtype=bool)
    if not mask.any():
        return 0.0
    edges = np.diff(np.concatenate(([0], mask.astype(np.int8), [0])))
    return float(np.max(np.flatnonzero(edges == -1) - np.flatnonzero(edges == 1))) * step


def exposure(time: np.ndarray, columns: Mapping[str, np.ndarray], limits: Limits,
             criterion: Criterion, memo: Memo | None = None) -> dict[str, float]:
    """For every rule of the criterion, the longest time the run spent beyond its threshold
    [s]: how close a run that holds came to a verdict, and how far past it one that does not
    went. Keys: ``oscillation:<signal>``, ``wind-up:<command>``, ``tracking:<signal>``.
    ``memo``: what :func:`judge` derived from the same ``time`` and ``columns``."""
    time = np.asarray(time, dtype=float)
    if time.size < 2:
        return {}
    memo = Memo() if memo is None else memo
    step = float(time[1] - time[0])
    out = {}
    for f in criterion.oscillation:
        if f.signal in columns:
            amp = _amplitude(memo, f, columns, step, criterion)
            mask = memo.get(("mask", ("oscillation", f, criterion.window, criterion.detrend)),
                            partial(np.greater, amp, f.limit))
            out[f"oscillation:{f.signal}"] = longest(mask, step)
    beyond = memo.get(("beyond", limits), lambda: _beyond(columns, limits))
    for name, mask in beyond.items():
        out[f"wind-up:{name}"] = longest(mask, step)
    for f in criterion.tracking:
        if f.signal in columns and f.reference in columns:
            mask = memo.get(("mask", ("tracking", f)), partial(_tracking_mask, f, columns))
            out[f"tracking:{f.signal}"] = longest(mask, step)
    return out


def sensitivity(time: np.ndarray, columns: Mapping[str, np.ndarray], limits: Limits,
                criterion: Criterion, t_departure: float | None = None,
                factors: Sequence[float] = (0.5, 2.0), memo: Memo | None = None
                ) -> dict[str, str]:
    """The verdict's reason with each threshold scaled by each factor:
    ``{"<threshold>*<factor>": reason}`` (e.g. ``"sustain*0.5": "oscillation"``); the
    amplitudes and masks the thresholds do not change are derived once (:class:`Memo`, shared
    with the caller's own :func:`judge` of the run if given)."""
    memo = Memo() if memo is None else memo
    return {f"{name}*{k:g}": judge(time, columns, limits, criterion.scaled(name, k),
                                   t_departure, memo).reason
            for name in criterion.threshold_names() for k in factors}
