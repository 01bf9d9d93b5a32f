"""Rewrite ``components/hsvl1/data/solver_cache.toml`` (:mod:`hsvl1.solver_cache`).

Every committed run's initialization (the six scenarios x every controller configuration of
``scenarios.toml``, default seed, both systems: ``HypersonicL1.ssp`` and ``HypersonicL1Delay.ssp``)
is made once through the direct engine, which builds the same core blocks as the FMUs, while
:func:`hsvl1.solver_cache.recording` collects every solver result; the file is then written with
exactly those entries (stale ones dropped). Run it after a change of the design data, the model, a
solver call, or of scipy or numpy::

    python -m cosim.study.solver_cache_update

The solvers run for real here (a ``fresh`` recording ignores the stored values), so what is
written is computed, never copied from the old file.
"""

from __future__ import annotations

import sys
from dataclasses import replace
from pathlib import Path

import numpy as np

from cosim.engine import direct
from cosim.study import api
from cosim.study.scenarios import load_scenarios
from hsvl1 import solver_cache
from unitdecl.checkout import checkout_root


def systems() -> list[Path]:
    """The built systems whose initializations are recorded."""
    build = checkout_root() / "build"
    return [p for p in (build / "HypersonicL1.ssp", build / "HypersonicL1Delay.ssp") if p.exists()]


def record_all() -> dict[str, dict[str, np.ndarray]]:
    """Solver results of every committed run's initialization, computed afresh."""
    from hsvl1 import baseline

    table = load_scenarios()
    with solver_cache.recording(fresh=True) as record:
        baseline.design_baseline.__wrapped__()  # made once at import: made again, recorded
        for ssp in systems():
            specs, _ = api.plan(None, list(table.controllers), ssp=ssp, engine="direct")
            for spec in specs:
                direct.run(replace(spec, t_end=spec.step))
    return record


def main() -> int:
    """Record afresh, then write :data:`hsvl1.solver_cache.CACHE_FILE`."""
    record = record_all()
    path = solver_cache.write(record)
    counts = ", ".join(f"{len(record[k])} {k}" for k in solver_cache.KINDS)
    print(f"{path}: {counts}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
