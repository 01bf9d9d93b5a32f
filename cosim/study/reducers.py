"""What the study keeps of a campaign run, computed in the worker (``RunSpec.reduce``).

The engine layer applies the function a spec names (:func:`cosim.engine.dispatch.run_one`); these
are the study's: both drop the time series and keep the four metrics (eq. 28 of the paper,
:func:`cosim.study.metrics.reduce_result`), the second first classifies a lost run along its own
trajectory (:func:`cosim.study.authority.authority_record`).
"""

from __future__ import annotations

from cosim.common.types import RunResult
from cosim.study.metrics import reduce_result

#: ``RunSpec.reduce`` of a run whose metrics alone are kept.
METRICS_ONLY = "cosim.study.reducers:metrics_only"
#: ``RunSpec.reduce`` of a run whose metrics are kept and whose loss, if lost, is classified.
AUTHORITY_AND_METRICS = "cosim.study.reducers:authority_and_metrics"


def metrics_only(result: RunResult) -> RunResult:
    """The result reduced to its metrics (``info["metrics"]``), no time series."""
    return reduce_result(result)


def authority_and_metrics(result: RunResult) -> RunResult:
    """:func:`metrics_only`, after the authority test of a run that left the envelope
    (``info["authority"]``)."""
    if result.status == "unstable":
        from cosim.study.authority import authority_record  # lazy: only lost runs pay

        result.info["authority"] = authority_record(result)
    return reduce_result(result)
