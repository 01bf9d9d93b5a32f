"""What a worker does with one run: the spec's engine, every failure as a result.

:func:`run_one` is what the forked child of :func:`cosim.isolation.run_isolated` executes;
:mod:`cosim.execution` schedules those children. Neither of them is imported here.
"""

from __future__ import annotations

import sys
from typing import Any, Callable

from cosim import direct, master
from cosim.metrics import reduce_result
from cosim.runtypes import RunResult, RunSpec


def run_one(spec: RunSpec, progress: Callable[[int], None] | None = None) -> RunResult:
    """Run one spec with its engine; never raises (failures become ``status="error"``).

    With ``spec.keep_data`` false the result is reduced to its metrics here, in the worker
    (:func:`cosim.montecarlo.reduce_result`), so no time series travels back. With
    ``spec.authority_test`` a lost run is first classified along its own trajectory
    (``info["authority"]``, :func:`cosim.envelope.authority.authority_record`).
    """
    try:
        res = (direct if spec.engine == "direct" else master).run(spec, progress)
    except Exception as exc:  # a failing run must not lose the others
        res = RunResult(spec, "error", message=f"{type(exc).__name__}: {exc}")
    if spec.authority_test and res.status == "unstable":
        from cosim.envelope.authority import authority_record  # lazy: only lost runs pay

        res.info["authority"] = authority_record(res)
    if not spec.keep_data:
        res = reduce_result(res)
    return res


def progress_bar(enabled: bool, **kw: Any) -> Any:
    """A tqdm bar on stderr (``enabled`` false: a disabled one)."""
    from tqdm import tqdm  # lazy: only a run with a progress bar pays for tqdm's import

    return tqdm(disable=not enabled, file=sys.stderr, dynamic_ncols=True, **kw)
