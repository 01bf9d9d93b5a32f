"""What the study keeps of a campaign run, computed in the worker (``RunSpec.reduce``).

The engine layer applies the function a spec names (:func:`cosim.engine.dispatch.run_one`); these
are the study's: both judge the run while its time series is still there (the loss-of-control
verdict, the control activity and the verdicts at half and double each threshold,
:func:`cosim.study.run_judgment.judgment_record`, under ``info["judgment"]``), then drop the time
series and keep the four metrics (eq. 28 of the paper, :func:`cosim.study.metrics.reduce_result`);
the second first classifies a lost run along its own trajectory
(:func:`cosim.study.authority.authority_record`). :func:`classified` keeps the whole outcome of
that classification and the metrics, for the envelope's re-run of a campaign's losses (which then
holds one small record per run, not 300 s of time series: a 1,600-loss campaign held 11 GB).
"""

from __future__ import annotations

import dataclasses

from cosim.common.types import ConfigError, RunResult
from cosim.study.metrics import reduce_result
from cosim.study.run_judgment import judgment_record
from cosim.study.scenarios import load_scenarios

#: ``RunSpec.reduce`` of a run whose metrics and verdict alone are kept.
METRICS_ONLY = "cosim.study.reducers:metrics_only"
#: ``RunSpec.reduce`` of a run whose metrics and verdict are kept and whose loss, if lost, is
#: classified.
AUTHORITY_AND_METRICS = "cosim.study.reducers:authority_and_metrics"
#: ``RunSpec.reduce`` of a lost run re-run to be classified: ``info["classified"]`` holds the
#: fields of :class:`cosim.study.authority.Authority` (or ``info["classify_error"]`` why not).
CLASSIFIED = "cosim.study.reducers:classified"


def _judged(result: RunResult) -> RunResult:
    if result.status in ("ok", "unstable"):
        result.info["judgment"] = judgment_record(result, load_scenarios().criterion,
                                                  with_sensitivity=True)
    return result


def metrics_only(result: RunResult) -> RunResult:
    """The result reduced to its metrics (``info["metrics"]``) and its verdict
    (``info["judgment"]``), no time series."""
    return reduce_result(_judged(result))


def authority_and_metrics(result: RunResult) -> RunResult:
    """:func:`metrics_only`, after the authority test of a run that left the envelope
    (``info["authority"]``)."""
    if result.status == "unstable":
        from cosim.study.authority import authority_record  # lazy: only lost runs pay

        result.info["authority"] = authority_record(result)
    return reduce_result(_judged(result))


def classified(result: RunResult) -> RunResult:
    """The metrics (:func:`cosim.study.metrics.reduce_result`) and, for a lost run, the fields of
    :func:`cosim.study.authority.classify` under ``info["classified"]``; a run it cannot be
    made on gets the reason under ``info["classify_error"]`` instead."""
    if result.status == "unstable":
        from cosim.study.authority import classify  # lazy: only lost runs pay

        try:
            result.info["classified"] = dataclasses.asdict(classify(result))
        except (ConfigError, ValueError, ArithmeticError) as exc:
            result.info["classify_error"] = " ".join(str(exc).split())
    return reduce_result(result)
