"""What a worker does with one run: the spec's engine, every failure as a result, then the
spec's reducer.

:func:`run_one` is what the forked child of :func:`cosim.runner.isolation.run_isolated` executes
(and what a dask worker calls); the runners schedule those calls and are not imported here.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from functools import cache

from cosim.common.types import ConfigError, RunResult, RunSpec
from cosim.engine import direct, fmi
from cosim.engine.schedule import simulate

Reducer = Callable[[RunResult], RunResult]


@cache
def reducer(target: str) -> Reducer:
    """The function named ``"package.module:function"`` (``RunSpec.reduce``), imported once.

    Raises
    ------
    ConfigError
        If ``target`` is not of that form or cannot be imported.
    """
    module, sep, name = target.partition(":")
    if not sep or not module or not name:
        raise ConfigError(f"reducer {target!r}: expected 'package.module:function'")
    try:
        fn = getattr(importlib.import_module(module), name)
    except (ImportError, AttributeError) as exc:
        raise ConfigError(f"reducer {target!r} cannot be imported: {exc}") from None
    if not callable(fn):
        raise ConfigError(f"reducer {target!r} is not callable")
    return fn


def run_one(spec: RunSpec, progress: Callable[[int], None] | None = None) -> RunResult:
    """Run one spec with its engine, then its reducer; never raises (failures become
    ``status="error"``). The engine sets the run up and returns, the loop is called from here
    (cosim/README.md, "One run's path").

    ``spec.reduce`` names the function applied to the result here, in the worker, before it
    travels back (e.g. the study's metrics-only reduction of campaign runs, which drops the time
    series); an empty name keeps the result whole. A reducer that fails makes the run an error.
    """
    try:
        res = simulate(spec, (direct if spec.engine == "direct" else fmi).setup(spec), progress)
    except Exception as exc:  # a failing run must not lose the others
        res = RunResult(spec, "error", message=f"{type(exc).__name__}: {exc}")
    if spec.reduce:
        try:
            res = reducer(spec.reduce)(res)
        except Exception as exc:  # the run's data are gone with it; say why
            res = RunResult(spec, "error", message=f"reducer {spec.reduce}: "
                            f"{type(exc).__name__}: {exc}", info=dict(res.info))
    return res
