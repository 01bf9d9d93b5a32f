"""Time-delay margin by simulation.

The delay margin of one (scenario, controller) cell is the smallest transport delay
``d = n T_s`` (``n`` integer, ``T_s`` the communication step) of the actuator commands at which
the run no longer holds by the loss-of-control criterion (:mod:`cosim.study.judgment`: a
departure from the envelope, or a sustained oscillation, a wound-up command or a lost track
inside it; docs/judgment.md) within its horizon: the onset of sustained oscillation, not the
delay at which the oscillation finally leaves the envelope. It is found by a k-ary search on
``n`` in ``[0, N]`` (``N T_s`` = the searched limit), assuming that a run lost at ``n`` is lost at
every larger delay:

* the bracket ``(lo, hi)`` holds ``lo`` = largest ``n`` seen to stay (``-1``: none yet) and
  ``hi`` = smallest ``n`` seen lost (``N + 1``: none yet);
* each level evaluates ``arity`` delays evenly spaced strictly inside the bracket, for every
  open cell at once (:func:`search`), so one call of the predicate holds the runs of a level
  of all cells and keeps the workers busy;
* the search of a cell ends when ``hi - lo == 1``: the margin is ``hi`` steps, and both
  ``hi`` (lost) and ``hi - 1`` (stays) were run, unless ``hi == 0`` (lost without delay) or
  ``hi == N + 1`` (no delay up to the limit loses the run, reported as ``> N T_s``).

A level whose results contradict the assumption (a run that stays above one that is lost) is
resolved towards the smallest lost delay and flagged (:attr:`Bracket.monotone`).

The pure search (:func:`search`) takes any predicate; :func:`run_predicate` builds the one that
runs the co-simulation through :func:`cosim.runner.execution.execute`.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Hashable, Mapping, Sequence
from dataclasses import dataclass, field

from cosim.common.types import ConfigError, RunResult, RunSpec
from cosim.runner.execution import execute
from cosim.study.reducers import METRICS_ONLY
from cosim.study.run_judgment import holds

#: A batch predicate: ``[(cell, n), ...] -> [lost?, ...]`` (one entry per pair, same order).
BatchPredicate = Callable[[list[tuple[Hashable, int]]], list[bool]]


class SearchError(RuntimeError):
    """A run of the search failed (status ``error``); one line naming the run."""


@dataclass
class Bracket:
    """The search state of one cell (module docstring).

    Attributes
    ----------
    limit : int
        ``N``: the largest delay searched [steps].
    lo, hi : int
        Largest delay seen to stay, smallest seen lost [steps] (``-1`` / ``N + 1``: none).
    runs : int
        Runs evaluated for this cell.
    monotone : bool
        False if some run stayed at a larger delay than a lost one.
    seen : dict of int to bool
        Every evaluated delay [steps] and whether it was lost.
    """

    limit: int
    lo: int = -1
    hi: int = -1
    runs: int = 0
    monotone: bool = True
    seen: dict[int, bool] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.limit < 0:
            raise ConfigError(f"delay search limit must be >= 0 steps, got {self.limit}")
        if self.hi < 0:
            self.hi = self.limit + 1

    @property
    def done(self) -> bool:
        """True when the bracket is closed (``hi - lo == 1``)."""
        return self.hi - self.lo <= 1

    @property
    def margin(self) -> int | None:
        """The margin [steps] once :attr:`done`; None when nothing up to :attr:`limit` is lost."""
        return None if self.hi > self.limit else self.hi

    def candidates(self, arity: int) -> list[int]:
        """Up to ``arity`` delays [steps] evenly spaced strictly inside ``(lo, hi)``."""
        width = self.hi - self.lo
        picks = {self.lo + max(1, min(width - 1, round(i * width / (arity + 1))))
                 for i in range(1, arity + 1)}
        return sorted(p for p in picks if self.lo < p < self.hi)

    def update(self, outcomes: Mapping[int, bool]) -> None:
        """Narrow the bracket with ``{n: lost}`` (flags a non-monotone answer)."""
        self.seen.update(outcomes)
        self.runs += len(outcomes)
        lost = [n for n, x in self.seen.items() if x]
        stays = [n for n, x in self.seen.items() if not x]
        self.hi = min(lost, default=self.limit + 1)
        if any(n > self.hi for n in stays):
            self.monotone = False
        self.lo = max((n for n in stays if n < self.hi), default=-1)


def search(cells: Sequence[Hashable], limit: int, lost: BatchPredicate, *,
           arity: int = 1) -> dict[Hashable, Bracket]:
    """Delay margin of every cell by k-ary search, all open cells one level at a time.

    Parameters
    ----------
    cells : sequence of hashable
        Cell keys (e.g. ``(scenario, controller)``), unique.
    limit : int
        Largest delay searched [steps] (``N``), >= 0.
    lost : callable
        ``[(cell, n), ...] -> [bool, ...]``: whether the run of ``cell`` with delay ``n`` steps
        does not hold; called once per level with the candidates of every open cell.
    arity : int
        Delays per cell and level (1: bisection).

    Returns
    -------
    dict of cell to Bracket
        Closed brackets; :attr:`Bracket.margin` is the answer.

    Raises
    ------
    ConfigError
        Bad ``limit`` / ``arity`` / duplicate cells, or a predicate answering the wrong length.
    """
    if arity < 1:
        raise ConfigError(f"delay search arity must be >= 1, got {arity}")
    if len(set(cells)) != len(cells):
        raise ConfigError("delay search: duplicate cells")
    brackets = {c: Bracket(limit) for c in cells}
    while True:
        batch = [(c, n) for c, b in brackets.items() if not b.done for n in b.candidates(arity)]
        if not batch:
            return brackets
        answers = list(lost(batch))
        if len(answers) != len(batch):
            raise ConfigError(f"delay search: predicate gave {len(answers)} answers for "
                              f"{len(batch)} runs")
        per_cell: dict[Hashable, dict[int, bool]] = {}
        for (c, n), x in zip(batch, answers, strict=True):
            per_cell.setdefault(c, {})[n] = bool(x)
        for c, outcomes in per_cell.items():
            brackets[c].update(outcomes)


def delay_spec(base: RunSpec, target: str, n: int) -> RunSpec:
    """``base`` with the start value ``target`` (``Component.delay``) = ``n`` steps, reduced to its
    metrics and verdict.

    The delay is rounded to 12 decimals so that ``n T_s`` is the multiple the unit accepts.
    """
    value = round(n * base.step, 12)
    return dataclasses.replace(base, start_values={**base.start_values, target: value},
                               reduce=METRICS_ONLY, label=f"{base.name}_delay{n}")


def run_predicate(bases: Mapping[Hashable, RunSpec], target: str, *, workers: int | None = None,
                  scheduler: str | None = None, progress: bool = True,
                  on_result: Callable[[RunResult], object] | None = None,
                  record: list[RunResult] | None = None,
                  lost_if: Callable[[RunResult], bool] | None = None,
                  cache: dict[tuple[Hashable, int], RunResult] | None = None) -> BatchPredicate:
    """The predicate of :func:`search` that co-simulates each candidate.

    Parameters
    ----------
    bases : mapping of cell to RunSpec
        The run of each cell without delay.
    target : str
        ``Component.delay`` start value set to ``n T_s``.
    workers, scheduler, progress, on_result
        As :func:`cosim.runner.execution.execute` (one call per level).
    record : list, optional
        Every result run is appended here (for the run count and the engine).
    lost_if : callable, optional
        Whether a result counts as lost (default: it does not hold by the loss-of-control
        criterion, :func:`cosim.study.run_judgment.holds`; ``lambda r: r.status == "unstable"``
        gives the margin by departure alone).
    cache : dict, optional
        ``{(cell, n): result}`` shared by several searches: a delay already run is not run
        again.

    Raises
    ------
    SearchError
        (When called) a run ended with status ``error``.
    """
    is_lost = lost_if or (lambda r: not holds(r))
    seen = cache if cache is not None else {}

    def lost(batch: list[tuple[Hashable, int]]) -> list[bool]:
        todo = [(c, n) for c, n in batch if (c, n) not in seen]
        specs = [delay_spec(bases[c], target, n) for c, n in todo]
        results = execute(specs, workers=workers, scheduler=scheduler, progress=progress,
                          on_result=on_result) if specs else []
        if record is not None:
            record.extend(results)
        for key, r in zip(todo, results, strict=True):
            if r.status == "error":
                raise SearchError(f"run {r.spec.name} failed: {r.message}")
            seen[key] = r
        return [is_lost(seen[key]) for key in batch]

    return lost
