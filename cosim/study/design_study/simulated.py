"""Stage 2: what the co-simulation says of a candidate, on the execution layer.

* :func:`metric_specs`: the Tables 4-5 runs (scenarios I-VI, seed 1, the experiment file's
  horizon), reduced to their metrics (eq. 28) and verdict (docs/judgment.md);
* :func:`delay_margins`: the simulated delay margin on both commands of each candidate in each
  scenario, by the k-ary search of :mod:`cosim.study.envelope.delay_margin` on the system with
  the transport delay, lost by the loss-of-control criterion (the judgment issue's criterion,
  the same as ``results/envelope/delay_margin.csv``);
* :func:`loss_specs`: the scenario-VI runs over evaluation seeds (those a configuration was tuned
  on left out, ``tuned_on``), and :func:`loss_rate`: how many do not hold, with the Wilson
  interval of :func:`cosim.study.montecarlo.wilson_interval`.

Every run goes through :func:`cosim.runner.execution.execute` (``--workers`` local processes or
a ``--scheduler`` dask cluster, with a progress bar), on the direct engine by default (the same
core blocks as the FMUs; ``tests/cosim`` checks the two engines agree).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Hashable, Mapping, Sequence
from pathlib import Path
from typing import Any

from cosim.common.types import RunResult, RunSpec
from cosim.study import api
from cosim.study.design_study.config import Candidate
from cosim.study.envelope.delay_margin import Bracket, run_predicate, search
from cosim.study.montecarlo import seeds, wilson_interval
from cosim.study.reducers import METRICS_ONLY
from cosim.study.run_judgment import holds
from cosim.study.scenarios import load_scenarios

#: The metrics of Tables 4-5 (eq. 28), as ``info["metrics"]`` names them.
METRICS = ("V_Linf", "V_L2", "gamma_Linf", "gamma_L2")


def spec_of(cand: Candidate, scenario: str, *, ssp: str | Path | None = None,
            engine: str = "direct", t_end: float | None = None, seed: int | None = None
            ) -> RunSpec:
    """The run of ``cand`` in ``scenario`` (metrics and verdict only)."""
    specs, _ = api.plan([scenario], [cand.variant], overrides=cand.overrides, ssp=ssp,
                        engine=engine, t_end=t_end, seed=seed)
    label = f"{scenario}_{cand.name}" + ("" if seed is None else f"_seed{seed}")
    return dataclasses.replace(specs[0], reduce=METRICS_ONLY, label=label)


def metric_specs(cands: Sequence[Candidate], scenarios: Sequence[str], **kw: Any
                 ) -> list[tuple[Candidate, RunSpec]]:
    """``(candidate, spec)`` of every candidate in every scenario."""
    return [(c, spec_of(c, s, **kw)) for c in cands for s in scenarios]


def metric_row(res: RunResult) -> dict[str, Any]:
    """A run's verdict and its Tables 4-5 metrics."""
    m = res.info.get("metrics") or {}
    j = res.info.get("judgment") or {}
    return {"status": res.status, "verdict": j.get("verdict") or res.status,
            "holds": holds(res), **{k: float(m.get(k, float("nan"))) for k in METRICS}}


def delay_margins(cands: Sequence[Candidate], scenarios: Sequence[str], limit_steps: int, *,
                  ssp: str | Path, target: str, workers: int | None = None,
                  scheduler: str | None = None, progress: bool = True, arity: int = 1,
                  engine: str = "direct", t_end: float | None = None,
                  record: list[RunResult] | None = None) -> dict[Hashable, Bracket]:
    """The delay margin search of every ``(candidate name, scenario)`` cell at once (one
    :func:`cosim.runner.execution.execute` per search level).

    ``target`` is the ``Component.delay`` start value of ``ssp``
    (:func:`cosim.study.envelope.command.delay_target`).
    """
    bases: dict[Hashable, RunSpec] = {
        (c.name, s): spec_of(c, s, ssp=ssp, engine=engine, t_end=t_end)
        for c in cands for s in scenarios}
    lost = run_predicate(bases, target, workers=workers, scheduler=scheduler,
                         progress=progress, record=record)
    return search(list(bases), limit_steps, lost, arity=arity)


def evaluation_seeds(cand: Candidate, scenario: str, n: int, base: int) -> list[int]:
    """``n`` seeds from ``base`` without those the candidate's configuration was tuned on."""
    cfg = load_scenarios().controller(cand.variant)
    return seeds(n, base, cfg.tuned_on.get(scenario, ()))


def loss_specs(cands: Sequence[Candidate], scenario: str, seed_list: Sequence[int],
               **kw: Any) -> list[tuple[Candidate, RunSpec]]:
    """``(candidate, spec)`` of every candidate on every seed (seed-major)."""
    return [(c, spec_of(c, scenario, seed=s, **kw)) for s in seed_list for c in cands]


def loss_rate(results: Sequence[RunResult]) -> dict[str, Any]:
    """How many runs do not hold: ``n``, ``lost``, ``rate`` and its 95 % Wilson interval."""
    n = len(results)
    lost = sum(not holds(r) for r in results)
    lo, hi = wilson_interval(lost, n)
    return {"n": n, "lost": lost, "rate": lost / n if n else float("nan"), "lo": lo, "hi": hi}


def group(pairs: Sequence[tuple[Candidate, RunSpec]], results: Sequence[RunResult],
          key: Callable[[Candidate, RunSpec], Hashable]) -> Mapping[Hashable, list[RunResult]]:
    """Results grouped by ``key(candidate, spec)``."""
    out: dict[Hashable, list[RunResult]] = {}
    for (c, s), r in zip(pairs, results, strict=True):
        out.setdefault(key(c, s), []).append(r)
    return out
